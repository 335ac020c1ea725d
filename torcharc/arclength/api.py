"""``arc_length``: total length ``L`` or ``s(t)`` by quadrature, ODE or table."""

from __future__ import annotations

import torch

from .._precision import guarded
from .._queries import check_curve, expand_shared, is_empty, queries

Tensor = torch.Tensor

def arc_length(curve, t=None, *, method="quadrature", table=None, **options) -> Tensor:
    """Arc length ``s(t) = ∫_0^t ‖P'(u)‖ du``, or the total length ``L = s(1)``.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        t: parameters ``(N,)`` (shared) or ``(*batch, N)``, or ``None`` for ``L``.
        method: ``"quadrature"`` (adaptive Gauss–Legendre, default), ``"ode"``
            (torchdiffeq on ``ds/dt = ‖P'‖``), ``"table"`` (an
            [`ArcLengthTable`][torcharc.ArcLengthTable]; ``s(t)`` from its Hermite interpolant), or
            a config object from [`torcharc.methods`][torcharc.methods].
        table: a prebuilt table for ``method="table"`` (else one is built from ``options``).
        **options: fields of the method's config (e.g. ``tol=1e-10``, ``rtol=1e-8``).

    Returns:
        ``L`` of shape ``(*batch,)`` when ``t`` is None, else ``s`` of shape ``(*batch, N)``.

    A float16 or bfloat16 curve is measured in float32, with the float32 defaults (autocast
    disabled inside), and the result is rounded to its dtype.

    Raises:
        TypeError: ``curve`` is not a Curve, an unknown option.
        ValueError: an unknown method, ``t`` of a shape that does not fit the batch.

    Example:
        >>> import math, torch, torcharc
        >>> L = torcharc.arc_length(torcharc.Circle(torch.tensor(2.0, dtype=torch.float64)))
        >>> abs(float(L) - 4 * math.pi) < 1e-12
        True
    """
    from .. import methods as M

    check_curve(curve)
    if guarded(curve):            # float16/bfloat16, or autocast: computed in float32
        from ..curves.float32 import in_float32

        return in_float32(arc_length, curve, t, method=method, table=table, **options)
    config = M.resolve(method, M.LENGTH_METHODS, options, table)
    if t is not None:
        t, shared, scalar = queries("t", t, curve)
        if is_empty(curve, t):
            config.table_for(curve, table)       # options are still checked
            return torch.zeros(*curve.batch_shape, t.shape[-1], dtype=curve.dtype,
                               device=curve.device)
        t = expand_shared(t.clamp(0.0, 1.0), curve)
    else:
        scalar = False
        if any(d == 0 for d in curve.batch_shape):
            config.table_for(curve, table)
            return torch.zeros(curve.batch_shape, dtype=curve.dtype, device=curve.device)
    out = config.arc_length(curve, t, table=table)
    return out.squeeze(-1) if scalar else out
