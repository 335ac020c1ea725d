"""``arc_length``: total length ``L`` or ``s(t)`` by quadrature, ODE or table."""

from __future__ import annotations

import torch

from .. import methods as M
from .._queries import check_curve, expand_shared, is_empty, queries
from .ode import ode_arc_length
from .pieces import piece_edges
from .quadrature import adaptive_intervals
from .table import ArcLengthTable

Tensor = torch.Tensor

METHODS = ("quadrature", "ode", "table")


def arc_length(curve, t=None, *, method="quadrature", table: ArcLengthTable | None = None,
               **options) -> Tensor:
    """Arc length ``s(t) = ∫_0^t ‖P'(u)‖ du``, or the total length ``L = s(1)``.

    Args:
        curve: a :class:`~torcharc.Curve`.
        t: parameters ``(N,)`` (shared) or ``(*batch, N)``, or ``None`` for ``L``.
        method: ``"quadrature"`` (adaptive Gauss–Legendre, default), ``"ode"``
            (torchdiffeq on ``ds/dt = ‖P'‖``), ``"table"`` (an :class:`ArcLengthTable`;
            ``s(t)`` from its Hermite interpolant), or a config object from
            :mod:`torcharc.methods`.
        table: a prebuilt table for ``method="table"`` (else one is built from ``options``).
        **options: fields of the method's config (e.g. ``tol=1e-10``, ``rtol=1e-8``).

    Returns:
        ``L`` of shape ``(*batch,)`` when ``t`` is None, else ``s`` of shape ``(*batch, N)``.

    Raises:
        TypeError: ``curve`` is not a Curve, an unknown option.
        ValueError: an unknown method, ``t`` of a shape that does not fit the batch.

    Example:
        >>> import math, torch, torcharc
        >>> L = torcharc.arc_length(torcharc.Circle(torch.tensor(2.0, dtype=torch.float64)))
        >>> abs(float(L) - 4 * math.pi) < 1e-12
        True
    """
    check_curve(curve)
    config = M.resolve(method, METHODS, options)
    if t is not None:
        t, shared, scalar = queries("t", t, curve)
        if is_empty(curve, t):
            return torch.zeros(*curve.batch_shape, t.shape[-1], dtype=curve.dtype,
                               device=curve.device)
        t = t.clamp(0.0, 1.0)
    else:
        scalar = False
        if any(d == 0 for d in curve.batch_shape):
            return torch.zeros(curve.batch_shape, dtype=curve.dtype, device=curve.device)
    if isinstance(config, M.Table):
        table = table if table is not None else ArcLengthTable(curve, **config.table_kwargs())
        out = table.length if t is None else table.s_of_t(t)
    elif isinstance(config, M.ODE):
        edges = piece_edges(curve)
        out = ode_arc_length(curve, edges, None if t is None else expand_shared(t, curve),
                             config.ode_options())
    else:
        out = _quadrature(curve, None if t is None else expand_shared(t, curve), config)
    return out.squeeze(-1) if scalar else out


def _quadrature(curve, t: Tensor | None, config: M.Quadrature) -> Tensor:
    iv = adaptive_intervals(curve, piece_edges(curve), tol=config.tol, nodes=config.nodes,
                            max_intervals=config.max_intervals)
    return iv.length.sum(-1) if t is None else iv.s_at(curve, t)
