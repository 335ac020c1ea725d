"""Exact Bezier pieces of outlines, and their assembly into one path per subpath or contour.

A piece is a (rational) Bezier segment held as homogeneous points ``(w·C, w)``, an array
``(k + 1, D + 1)`` of degree ``k``, in float64 while a file is read. Lines, quadratics and
cubics have unit weights; an elliptical arc becomes rational quadratics in standard form
(end weights 1). A subpath's pieces are raised exactly to their common degree (raising a
rational piece raises its homogeneous points) and joined into one
[`CurveData`][torcharc.io.CurveData].
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from ._batch import CurveData

#: Pieces whose control points all lie within this fraction of the outline's size of their
#: start point are dropped (zero-length segments: a repeated point, an ``L`` to the current
#: point, a ``Z`` at the start point); they add no length.
DEGENERATE = 1e-12


def polynomial(*points) -> np.ndarray:
    """A polynomial Bezier piece through control points ``(x, y)``: homogeneous, weights 1."""
    pts = np.asarray(points, dtype=np.float64)
    return np.concatenate([pts, np.ones((pts.shape[0], 1))], axis=1)


def conic_arc(start, end, center, u, v, sweep: float) -> list[np.ndarray]:
    """An elliptical arc ``c + u·cos θ + v·sin θ`` as exact rational quadratic pieces.

    ``u`` and ``v`` are conjugate semi-diameters (the points at ``θ = 0`` and ``θ = π/2``
    minus the centre), so any affine image of an ellipse is written the same way. The arc
    runs from ``start`` through an angle ``sweep`` (radians, signed) to ``end``; it is cut
    into ``ceil(|sweep|/(π/2))`` pieces of angle ``δ``, each the standard conic
    ``(A, (c + u·cos μ + v·sin μ - c)/cos(δ/2) + c, B)`` with weights ``(1, cos(δ/2), 1)``
    (``μ`` the mid angle). The end points are copied, not recomputed, so neighbouring
    segments join exactly.
    """
    start, end, c = (np.asarray(p, dtype=np.float64) for p in (start, end, center))
    u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    frame = np.column_stack([u, v])
    if sweep == 0.0 or abs(np.linalg.det(frame)) <= 1e-300 * max(1.0, float(np.abs(frame).max())):
        # A zero radius makes the arc a straight line (SVG 1.1, F.6.2).
        return [polynomial(start, end)]
    cos0, sin0 = np.linalg.solve(frame, start - c)
    theta0 = math.atan2(sin0, cos0)
    count = max(1, math.ceil(abs(sweep) / (math.pi / 2) - 1e-9))
    delta = sweep / count
    half = math.cos(delta / 2)
    pieces = []
    a = start
    for i in range(count):
        mid = theta0 + (i + 0.5) * delta
        b = end if i == count - 1 else c + u * math.cos(theta0 + (i + 1) * delta) \
            + v * math.sin(theta0 + (i + 1) * delta)
        m = c + u * math.cos(mid) + v * math.sin(mid)
        apex = c + (m - c) / half
        pieces.append(np.array([[a[0], a[1], 1.0],
                                [apex[0] * half, apex[1] * half, half],
                                [b[0], b[1], 1.0]]))
        a = b
    return pieces


def elevate(piece: np.ndarray, degree: int) -> np.ndarray:
    """Raise a homogeneous piece to ``degree`` exactly (the same curve, the same ``t``)."""
    while piece.shape[0] - 1 < degree:
        k = piece.shape[0] - 1
        i = np.arange(1, k + 1, dtype=np.float64)[:, None] / (k + 1)
        inner = i * piece[:-1] + (1.0 - i) * piece[1:]
        piece = np.concatenate([piece[:1], inner, piece[-1:]], axis=0)
    return piece


def assemble(pieces: Sequence[np.ndarray], closed: bool, *, degree: int = 1,
             scale: float | None = None, matrix: np.ndarray | None = None,
             dtype: torch.dtype | None = None, device=None) -> CurveData | None:
    """Join the pieces of one subpath (or contour) into a [`CurveData`][torcharc.io.CurveData].

    Zero-length pieces are dropped; the rest are raised to their highest degree (at least
    ``degree``) and joined end to start (each piece's weights are scaled so that a joint
    has one weight). A closed path leaves out its final point, which is its first: its
    last segment ends at the first control point. ``matrix`` (2 × 3, ``x' = A x + b``) is
    applied to the control points at the end (rational Bezier curves are affinely
    invariant with their weights).
    Returns ``None`` when nothing of positive length is left.
    """
    if not pieces:
        return None
    if scale is None:
        scale = max(1.0, max(float(np.abs(_cartesian(p)).max()) for p in pieces))
    tol = DEGENERATE * scale
    kept = [p for p in pieces if float(np.abs(_cartesian(p) - _cartesian(p)[:1]).max()) > tol]
    if not kept:
        return None
    degree = max(degree, *(p.shape[0] - 1 for p in kept))
    rows = [elevate(kept[0], degree)]
    for piece in kept[1:]:
        piece = elevate(piece, degree)
        piece = piece * (rows[-1][-1, -1] / piece[0, -1])
        rows.append(piece[1:])
    hom = np.concatenate(rows, axis=0)
    if closed:
        if hom[0, -1] != hom[-1, -1]:          # pieces in standard form end with weight 1
            raise RuntimeError("a closed outline must start and end with the same weight")
        hom = hom[:-1]
        if hom.shape[0] < max(2, degree):
            return None
    rational = any(bool(np.any(p[:, -1] != 1.0)) for p in kept)
    weights = hom[:, -1]
    points = hom[:, :-1] / weights[:, None] if rational else hom[:, :-1]
    if matrix is not None:
        points = points @ matrix[:, :2].T + matrix[:, 2]
        if not np.ptp(points, axis=0).any():
            return None
    dtype = dtype or torch.get_default_dtype()
    ctrl = torch.as_tensor(points, dtype=dtype, device=device)
    w = torch.as_tensor(weights, dtype=dtype, device=device) if rational else None
    return CurveData(ctrl, w, degree, closed)


def _cartesian(piece: np.ndarray) -> np.ndarray:
    return piece[:, :-1] / piece[:, -1:]
