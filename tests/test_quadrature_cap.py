"""The quadrature's cap on intervals grows with the number of pieces: a long spline is
measured to the same tolerance as a short one, without a warning.

The reference is independent of torcharc: each cubic segment of the spline is integrated on
its own in NumPy, split at the real roots of ``d‖P'‖²/dx`` (from the eigenvalues of each
segment's companion matrix) so that no sub-interval holds a speed minimum inside it, by
Gauss–Legendre rules of 48 and 64 points; where the two disagree (a slow point whose
complex branch points lie close to the real axis), by ``scipy.integrate.quad`` at a tight
tolerance instead.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from scipy import integrate

import torcharc
from torcharc import methods
from torcharc.arclength.quadrature import default_max_intervals

F64 = torch.float64


def _random_walk(segments: int, seed: int = 0) -> np.ndarray:
    """Control points ``(3·segments + 1, 2)`` of a cubic spline whose points random-walk."""
    rng = np.random.default_rng(seed)
    steps = rng.standard_normal((3 * segments, 2))
    return np.concatenate([np.zeros((1, 2)), np.cumsum(steps, 0)])


def _segment_lengths(ctrl: np.ndarray) -> np.ndarray:
    """Length of every cubic segment of the planar spline ``ctrl`` ``(3m + 1, 2)``, ``(m,)``."""
    m = (ctrl.shape[0] - 1) // 3
    seg = np.stack([ctrl[3 * k: 3 * k + 4] for k in range(m)])          # (m, 4, D)
    h = 3 * np.diff(seg, axis=1)                                        # hodograph (m, 3, D)
    # P'(x) = a + b x + c x² in the power basis.
    a, b, c = h[:, 0], 2 * (h[:, 1] - h[:, 0]), h[:, 0] - 2 * h[:, 1] + h[:, 2]
    dot = lambda u, v: (u * v).sum(-1)                                   # noqa: E731
    # d‖P'‖²/dx = 2a·b + 2(‖b‖² + 2a·c) x + 6 b·c x² + 4‖c‖² x³: its roots by the
    # eigenvalues of the companion matrix of the monic cubic.
    lead = 4 * dot(c, c)
    coef = np.stack([2 * dot(a, b), 2 * (dot(b, b) + 2 * dot(a, c)), 6 * dot(b, c)], -1)
    coef = coef / lead[:, None]
    companion = np.zeros((m, 3, 3))
    companion[:, 1, 0] = companion[:, 2, 1] = 1.0
    companion[:, :, 2] = -coef
    roots = np.linalg.eigvals(companion)
    real = (np.abs(roots.imag) <= 1e-12) & (roots.real > 0) & (roots.real < 1)
    cuts = np.where(real, roots.real, 1.0)
    knots = np.sort(np.concatenate([np.zeros((m, 1)), cuts, np.ones((m, 1))], -1), -1)
    lo, hi = knots[:, :-1], knots[:, 1:]                                # (m, 4)

    def speed(k, x):
        v = a[k] + b[k] * x[..., None] + c[k] * x[..., None] ** 2
        return np.linalg.norm(v, axis=-1)

    def gauss(nodes):
        y, w = np.polynomial.legendre.leggauss(nodes)
        x = lo[..., None] + (hi - lo)[..., None] * (0.5 * (y + 1))      # (m, 4, n)
        every = np.arange(m)[:, None, None]
        return (0.5 * (hi - lo) * (speed(every, x) * w).sum(-1)).sum(-1)

    fine, coarse = gauss(64), gauss(48)
    for k in np.nonzero(np.abs(fine - coarse) > 1e-15 * fine)[0]:
        (ax, ay), (bx, by), (cx, cy) = a[k].tolist(), b[k].tolist(), c[k].tolist()

        def scalar_speed(x, ax=ax, ay=ay, bx=bx, by=by, cx=cx, cy=cy):
            return math.hypot(ax + x * (bx + x * cx), ay + x * (by + x * cy))

        parts = [integrate.quad(scalar_speed, p, q, epsabs=0.0, epsrel=1e-13, limit=200)
                 for p, q in zip(lo[k].tolist(), hi[k].tolist(), strict=True) if q > p]
        fine[k] = sum(p[0] for p in parts)
        assert sum(p[1] for p in parts) <= 1e-12 * fine[k]
    return fine


def test_default_cap_grows_with_pieces():
    assert default_max_intervals(1) == (1 << 14) + 64
    assert default_max_intervals(100_000) == (1 << 14) + 6_400_000


def test_long_random_walk_meets_tolerance_without_warning():
    """20,000 cubic segments (once more than the old cap of 16,384 intervals per curve,
    which stopped at an estimated relative error of 4e-4 with a warning)."""
    ctrl = _random_walk(20_000)
    reference = float(np.sum(_segment_lengths(ctrl)))
    curve = torcharc.BezierSpline(torch.tensor(ctrl, dtype=F64), degree=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        L = float(torcharc.arc_length(curve, method="quadrature"))
    assert abs(L - reference) <= 1e-12 * reference


def test_explicit_cap_still_warns():
    """A cap the caller sets is kept, per curve, whatever the number of pieces."""
    curve = torcharc.BezierSpline(torch.tensor(_random_walk(300, seed=1), dtype=F64), degree=3)
    with pytest.warns(RuntimeWarning, match="stopped at .* intervals per curve"):
        torcharc.arc_length(curve, method=methods.Quadrature(max_intervals=320))


def test_max_intervals_validated():
    with pytest.raises(ValueError, match="max_intervals"):
        methods.Quadrature(max_intervals=0)
    assert methods.Quadrature().max_intervals is None
