"""Per-curve comparison of inversion methods, for studies of ODE against table inversion."""

from __future__ import annotations

import torch

from .._validation import check_positive_int
from ..arclength.pieces import piece_edges
from ..arclength.quadrature import adaptive_intervals
from ..entry import invert

Tensor = torch.Tensor


def _exact_s(curve, t: Tensor) -> tuple[Tensor, Tensor]:
    """``s(t)`` and ``L`` by adaptive quadrature at rounding-level tolerance (the reference)."""
    iv = adaptive_intervals(curve, piece_edges(curve))
    return iv.s_at(curve, t), iv.length.sum(-1)


@torch.no_grad()
def compare_inversions(curve, n: int = 1001, methods=("table", "ode"), **options) -> dict:
    """How far inversion methods diverge from each other and from the exact ``s(t)``, per curve.

    Every method inverts the same ``n`` uniform fractions ``u``; the reference ``s(t)`` is
    adaptive quadrature at rounding-level tolerance.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        n: number of targets ``u = k/(n-1)``.
        methods: names (or config objects) to compare; per-method options may be passed as
            ``options[name] = {...}``.

    Returns:
        dict with ``"t"`` (method -> ``(*batch, n)``), ``"spacing_error"`` (method ->
            ``max |s(t(s*)) - s*| / L`` per curve, ``(*batch,)``) and ``"divergence"``
            ((a, b) -> ``max |t_a - t_b|`` per curve, ``(*batch,)``).
    """
    n = check_positive_int("n", n, minimum=2)
    u = torch.linspace(0.0, 1.0, n, dtype=curve.dtype, device=curve.device)
    ts, errors = {}, {}
    for m in methods:
        name = m if isinstance(m, str) else type(m).__name__.lower()
        ts[name] = invert(curve, u, method=m, normalized=True, **options.get(name, {}))
    for name, t in ts.items():
        s, L = _exact_s(curve, t)
        scale = torch.where(L > 0, L, torch.ones_like(L)).unsqueeze(-1)
        errors[name] = ((s - u * L.unsqueeze(-1)).abs() / scale).amax(-1)
    names = list(ts)
    divergence = {(a, b): (ts[a] - ts[b]).abs().amax(-1)
                  for i, a in enumerate(names) for b in names[i + 1:]}
    return {"t": ts, "spacing_error": errors, "divergence": divergence}
