"""Small numerical kernels shared by the curve families and the arc-length code."""

from __future__ import annotations

import math

import torch

Tensor = torch.Tensor


def safe_norm(v: Tensor, dim: int = -1) -> Tensor:
    """Euclidean norm along ``dim`` whose gradient is 0 (not NaN) where ``v`` is 0.

    ``torch.linalg.vector_norm`` has gradient ``v / |v|``, which is 0/0 at a cusp; every
    speed in torcharc goes through this function so cusps and zero-length pieces stay finite.
    """
    sq = (v * v).sum(dim)
    positive = sq > 0
    return torch.where(positive, torch.sqrt(torch.where(positive, sq, torch.ones_like(sq))),
                       torch.zeros_like(sq))


def bernstein_basis(t: Tensor, degree: int) -> Tensor:
    """Bernstein basis ``B_{i,degree}(t)`` for ``i = 0..degree``, shape ``(*t.shape, degree+1)``.

    Built with the triangular (de Casteljau) recursion
    ``B_{i,k} = (1 - t) B_{i,k-1} + t B_{i-1,k-1}``: every step is a convex combination of
    non-negative numbers, so it is as stable as de Casteljau's algorithm for any degree, yet
    the O(degree^2) work is done once per parameter value, not once per coordinate and curve.
    """
    if degree < 0:
        return torch.zeros(*t.shape, 0, dtype=t.dtype, device=t.device)
    s = 1.0 - t
    basis = [torch.ones_like(t)]
    for _ in range(degree):
        nxt = [s * basis[0]]
        for i in range(1, len(basis)):
            nxt.append(s * basis[i] + t * basis[i - 1])
        nxt.append(t * basis[-1])
        basis = nxt
    return torch.stack(basis, dim=-1)


def forward_differences(points: Tensor, order: int, dim: int = -2) -> Tensor:
    """``order``-th forward difference of ``points`` along ``dim`` (``torch.diff`` repeated)."""
    return torch.diff(points, n=order, dim=dim) if order > 0 else points


def falling_factorial(n: int, k: int) -> float:
    """``n (n-1) ... (n-k+1)``: the constant in the k-th derivative of a degree-n Bezier."""
    return float(math.perm(n, k)) if k <= n else 0.0
