"""``invert``: the curve parameter ``t`` at given arc lengths, three ways."""

from __future__ import annotations

import torch

from .. import methods as M
from .._precision import guarded
from .._queries import check_curve, is_empty, queries

Tensor = torch.Tensor


def invert(curve, s, *, method="table", normalized: bool = False, table=None,
           wrap: bool = False, **options) -> Tensor:
    """Curve parameters ``t`` with ``s(t) = s``: the inverse of the arc-length function.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        s: target distances ``(N,)`` shared by the batch or ``(*batch, N)``, or a scalar;
            with ``normalized=True`` fractions ``u = s / L`` of each curve's length.
        method: ``"table"`` (binary search + interpolation in an
            [`ArcLengthTable`][torcharc.ArcLengthTable], default), ``"ode"`` (solve
            ``dt/ds = 1/‖P'(t)‖`` with torchdiffeq), ``"newton"`` (safeguarded Newton from
            the table's estimate), or a config object from [`torcharc.methods`][torcharc.methods].
        normalized: interpret ``s`` as ``u ∈ [0, 1]``.
        table: a prebuilt table of this very curve, reused by ``"table"`` and ``"newton"``
            (build it once per batch of curves and keep it while their parameters are
            unchanged).
        wrap: for closed curves, take distances modulo ``L`` (loops); otherwise distances
            are clamped to ``[0, L]``.
        **options: fields of the method's config (e.g. ``max_iterations=8``, ``rtol=1e-9``,
            ``size=512``).

    Returns:
        ``t`` of shape ``(*batch, N)`` (``(*batch,)`` for a scalar ``s``), in ``[0, 1]``;
            ``t = 0`` at ``s = 0`` and ``t = 1`` at ``s = L``. For a zero-length curve
            ``t = u``. Gradients reach ``s`` and the curve's parameters (implicit-function
            theorem for ``"newton"``, the table's interpolant for ``"table"``, the solver for
            ``"ode"``).

    A float16 or bfloat16 curve is inverted in float32, with the float32 defaults (autocast
    disabled inside), and ``t`` is rounded to its dtype.

    Raises:
        TypeError: ``curve`` is not a Curve, ``s`` not floating, an unknown option.
        ValueError: an unknown method, ``s`` of a shape that does not fit the batch, a
            ``table`` built for another curve, ``table`` with ``"ode"``, or table options
            (``size=``, ``tol=``…) next to a prebuilt ``table``.
    """
    check_curve(curve)
    if guarded(curve):            # float16/bfloat16, or autocast: computed in float32
        from ..curves.float32 import in_float32

        return in_float32(invert, curve, s, method=method, normalized=normalized, table=table,
                          wrap=wrap, **options)
    config = M.resolve(method, M.INVERSION_METHODS, options, table)
    x, shared, scalar = queries("u" if normalized else "s", s, curve)
    if is_empty(curve, x):
        config.table_for(curve, table)          # options are still checked
        return torch.zeros(*curve.batch_shape, x.shape[-1], dtype=curve.dtype,
                           device=curve.device)
    t = config.invert(curve, x, shared=shared, normalized=normalized, wrap=wrap, table=table)
    return t.squeeze(-1) if scalar else t
