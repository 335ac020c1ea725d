"""Rotations as matrices and unit quaternions ``(x, y, z, w)``.

Quaternions are scalar last (the glTF, three.js, Unity and SciPy order); sequences of them
are made continuous (no sign flips between neighbours) for interpolation.
"""

from __future__ import annotations

import torch

from .._math import safe_norm

Tensor = torch.Tensor

__all__ = ["matrix_to_quaternion", "quaternion_continuity", "quaternion_to_matrix"]


def matrix_to_quaternion(matrix: Tensor) -> Tensor:
    """Unit quaternions ``(x, y, z, w)`` of rotation matrices (Shepperd's method).

    The largest of ``|w|, |x|, |y|, |z|`` is computed from the diagonal and the others from
    the off-diagonal sums, so the result is accurate for every rotation.

    Args:
        matrix: ``(..., 3, 3)`` rotation matrices.

    Returns:
        ``(..., 4)`` unit quaternions, scalar last.

    Raises:
        ValueError: a last two dimensions that are not ``(3, 3)``.
    """
    if matrix.ndim < 2 or matrix.shape[-2:] != (3, 3):
        raise ValueError(f"matrix must have shape (..., 3, 3), got {tuple(matrix.shape)}")
    m = matrix
    r00, r01, r02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    r10, r11, r12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    r20, r21, r22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    diag = torch.stack([1 + r00 + r11 + r22, 1 + r00 - r11 - r22,
                        1 - r00 + r11 - r22, 1 - r00 - r11 + r22], dim=-1)
    root = torch.sqrt(diag.clamp(min=torch.finfo(m.dtype).tiny))       # 2|w|, 2|x|, 2|y|, 2|z|
    a, b, c, d = root.unbind(-1)
    # Each row is (x, y, z, w) scaled by 4·(its largest component), for one choice of it.
    cand = torch.stack([
        torch.stack([r21 - r12, r02 - r20, r10 - r01, a * a], dim=-1) / (2 * a)[..., None],
        torch.stack([b * b, r01 + r10, r02 + r20, r21 - r12], dim=-1) / (2 * b)[..., None],
        torch.stack([r01 + r10, c * c, r12 + r21, r02 - r20], dim=-1) / (2 * c)[..., None],
        torch.stack([r02 + r20, r12 + r21, d * d, r10 - r01], dim=-1) / (2 * d)[..., None],
    ], dim=-2)                                                          # (..., 4, 4)
    best = diag.detach().argmax(-1)
    q = cand.gather(-2, best[..., None, None].expand(*best.shape, 1, 4))[..., 0, :]
    return q / safe_norm(q)[..., None]


def quaternion_to_matrix(quaternion: Tensor) -> Tensor:
    """Rotation matrices of quaternions ``(x, y, z, w)`` (normalised first).

    Args:
        quaternion: ``(..., 4)``, scalar last.

    Returns:
        ``(..., 3, 3)`` rotation matrices.

    Raises:
        ValueError: a last dimension that is not 4.
    """
    if quaternion.ndim < 1 or quaternion.shape[-1] != 4:
        raise ValueError(f"quaternion must have shape (..., 4) (x, y, z, w), got "
                         f"{tuple(quaternion.shape)}")
    x, y, z, w = (quaternion / safe_norm(quaternion)[..., None]).unbind(-1)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def quaternion_continuity(quaternion: Tensor, dim: int = -2) -> Tensor:
    """Flip signs so that consecutive quaternions along ``dim`` have a non-negative dot product.

    ``q`` and ``-q`` are the same rotation; interpolating between neighbours of opposite sign
    takes the long way round. The sign of each quaternion is the running product of the signs
    of the neighbour dot products (a cumulative product, no loop).

    Args:
        quaternion: ``(..., N, 4)`` (``dim`` indexes the sequence).
        dim: the sequence dimension (default ``-2``).

    Returns:
        quaternions of the same shape, each equal to ``±`` the input.
    """
    q = quaternion.movedim(dim, -2)
    dots = (q[..., 1:, :] * q[..., :-1, :]).sum(-1).detach()
    signs = torch.where(dots < 0, -1.0, 1.0).to(q.dtype)
    signs = torch.cat([torch.ones_like(signs[..., :1]), signs], dim=-1).cumprod(-1)
    return (q * signs[..., None]).movedim(-2, dim)
