"""``invert``: the curve parameter ``t`` at given arc lengths, three ways."""

from __future__ import annotations

import torch

from .. import methods as M
from .._queries import check_curve, expand_shared, is_empty, queries
from ..arclength.pieces import piece_edges
from ..arclength.table import ArcLengthTable
from .newton import newton_invert
from .ode import ode_invert_per_query, ode_invert_shared, piece_lengths

Tensor = torch.Tensor

METHODS = ("table", "ode", "newton")
# With grid="auto", shared targets use one state per curve only when they are this many or
# more: below it a state per target costs little and avoids the dense interpolant's ~1e-8.
SHARED_GRID_MIN_TARGETS = 64


def invert(curve, s, *, method="table", normalized: bool = False,
           table: ArcLengthTable | None = None, wrap: bool = False, **options) -> Tensor:
    """Curve parameters ``t`` with ``s(t) = s``: the inverse of the arc-length function.

    Args:
        curve: a :class:`~torcharc.Curve`.
        s: target distances ``(N,)`` shared by the batch or ``(*batch, N)``, or a scalar;
            with ``normalized=True`` fractions ``u = s / L`` of each curve's length.
        method: ``"table"`` (binary search + interpolation in an :class:`ArcLengthTable`,
            default), ``"ode"`` (solve ``dt/ds = 1/‖P'(t)‖`` with torchdiffeq), ``"newton"``
            (safeguarded Newton from the table's estimate), or a config object from
            :mod:`torcharc.methods`.
        normalized: interpret ``s`` as ``u ∈ [0, 1]``.
        table: a prebuilt table, reused by ``"table"`` and ``"newton"`` (build it once per
            batch of curves and keep it while their parameters are unchanged).
        wrap: for closed curves, take distances modulo ``L`` (loops); otherwise distances
            are clamped to ``[0, L]``.
        **options: fields of the method's config (e.g. ``iterations=4``, ``rtol=1e-9``,
            ``size=512``).

    Returns:
        ``t`` of shape ``(*batch, N)`` (``(*batch,)`` for a scalar ``s``), in ``[0, 1]``;
        ``t = 0`` at ``s = 0`` and ``t = 1`` at ``s = L``. For a zero-length curve
        ``t = u``. Gradients reach ``s`` and the curve's parameters (implicit-function
        theorem for ``"newton"``, the table's interpolant for ``"table"``, the solver for
        ``"ode"``).

    Raises:
        TypeError: ``curve`` is not a Curve, ``s`` not floating, an unknown option.
        ValueError: an unknown method, ``s`` of a shape that does not fit the batch.
    """
    check_curve(curve)
    config = M.resolve(method, METHODS, options)
    x, shared, scalar = queries("u" if normalized else "s", s, curve)
    if is_empty(curve, x):
        return torch.zeros(*curve.batch_shape, x.shape[-1], dtype=curve.dtype,
                           device=curve.device)
    if isinstance(config, M.ODE):
        t = _invert_ode(curve, x, shared, normalized, wrap, config)
    else:
        table_config = config if isinstance(config, M.Table) else config.table
        if table is None:
            table = ArcLengthTable(curve, **table_config.table_kwargs())
        if isinstance(config, M.Table) and shared and not (wrap and curve.closed):
            # Shared targets keep their (N,) form, which lets the table merge sorted,
            # evenly spaced ones instead of searching for each.
            t = table.t_of_s(x, normalized=normalized)
            return t.squeeze(-1) if scalar else t
        L = table.length.unsqueeze(-1)
        x = expand_shared(x, curve)
        target = x * L if normalized else x
        if wrap and curve.closed:
            target = torch.remainder(target, L)
        target = torch.minimum(target.clamp_min(0.0), L)
        if isinstance(config, M.Table):
            t = table._t_of_distance(target)
        else:
            t = newton_invert(curve, target, table, config.iterations)
        t = _zero_length(t, x, L, normalized)
    return t.squeeze(-1) if scalar else t


def _zero_length(t: Tensor, x: Tensor, L: Tensor, normalized: bool) -> Tensor:
    """A curve of length 0 is one point: return ``t = u`` (``t = 0`` for absolute ``s``)."""
    positive = L > 0
    if bool(positive.all()):
        return t
    u = x.clamp(0.0, 1.0) if normalized else torch.zeros_like(x)
    return torch.where(positive, t, u)


def _invert_ode(curve, x: Tensor, shared: bool, normalized: bool, wrap: bool,
                config: M.ODE) -> Tensor:
    edges = piece_edges(curve)
    lengths = piece_lengths(curve, edges, config)                 # (*batch, P)
    L = lengths.sum(-1, keepdim=True)
    grid = config.grid
    if grid not in ("auto", "shared", "per_query"):
        raise ValueError(f"unknown grid {grid!r}; valid choices are ['auto', 'shared', "
                         f"'per_query']")
    if grid == "auto":
        many = x.shape[-1] > SHARED_GRID_MIN_TARGETS
        grid = "shared" if shared and many and edges.shape[-1] == 2 else "per_query"
    if grid == "shared" and not shared:
        raise ValueError("grid='shared' needs targets of shape (N,) shared by the batch; got "
                         f"shape {tuple(x.shape)}; use grid='per_query'")
    if grid == "shared" and not (wrap and curve.closed):
        t = ode_invert_shared(curve, x.clamp(0.0, 1.0) if normalized else x.clamp_min(0.0),
                              L.squeeze(-1), normalized, config)
        xs = expand_shared(x, curve)
        target = xs * L if normalized else xs
    else:
        xs = expand_shared(x, curve)
        target = xs * L if normalized else xs
        if wrap and curve.closed:
            target = torch.remainder(target, L)
        target = torch.minimum(target.clamp_min(0.0), L)
        t = ode_invert_per_query(curve, target, edges, lengths, config)
    t = torch.where(target >= L, torch.ones_like(t), t)
    t = torch.where(target <= 0, torch.zeros_like(t), t)
    return _zero_length(t, xs, L, normalized)
