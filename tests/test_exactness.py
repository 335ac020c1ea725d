"""Exactness where rounding used to decide: joints, tolerances, convergence, degenerate curves.

Each section holds the regression tests of one defect found on real geometry (font outlines)
and in training (collapsing curves), with references that do not use torcharc's arc-length
code: the segments' own Bezier derivatives in NumPy, `scipy.interpolate.BSpline`, and
`scipy.integrate.quad_vec` references from ``tests/reference.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import interpolate

from torcharc import BezierSpline, BSpline, CatmullRom, Hermite, Polyline

F64, F32 = torch.float64, torch.float32


# ---------------------------------------------------------------------------- joints
def _right_derivatives(segments: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """First and second ``t``-derivatives at every joint ``k/m``, ``k = 0 .. m``, on the
    segment to the joint's right (the last segment's end at ``t = 1``), from the segments'
    Bezier control points ``(m, d + 1, D)``."""
    d = segments.shape[1] - 1
    start = np.concatenate([segments[:, :3], segments[-1:, ::-1][:, :3]], 0)   # (m + 1, 3, D)
    sign = np.ones((m + 1, 1))
    sign[-1] = -1.0                                  # the end, read backwards
    first = sign * m * d * (start[:, 1] - start[:, 0])
    second = m * m * d * (d - 1) * (start[:, 2] - 2 * start[:, 1] + start[:, 0]) if d > 1 \
        else np.zeros_like(first)
    return first, second


def _family(name: str, m: int, g: torch.Generator, dtype: torch.dtype):
    """A curve of ``m`` segments whose pieces differ at every joint."""
    def pts(n):
        return torch.randn(n, 2, generator=g, dtype=F64)

    if name == "polyline":
        p = torch.cumsum(pts(m + 1), 0)
        return Polyline(p.to(dtype))
    if name == "polyline_closed":
        return Polyline(pts(max(m, 2)).to(dtype), closed=True)
    if name == "quadratic_on_start":
        # Straight quadratics whose control point sits on their start: speed 0 there.
        ends = torch.cumsum(pts(m + 1), 0)
        c = torch.empty(2 * m + 1, 2, dtype=F64)
        c[0::2], c[1::2] = ends, ends[:-1]
        return BezierSpline(c.to(dtype), degree=2)
    if name == "cubic":
        return BezierSpline(pts(3 * m + 1).to(dtype), degree=3)
    if name == "hermite":
        return Hermite(pts(m + 1).to(dtype), pts(m + 1).to(dtype))
    if name == "catmull_rom":
        return CatmullRom(torch.cumsum(pts(m + 1), 0).to(dtype), alpha=0.5)
    raise AssertionError(name)


JOINT_FAMILIES = ["polyline", "polyline_closed", "quadratic_on_start", "cubic", "hermite",
                  "catmull_rom"]


@pytest.mark.parametrize("dtype", [F64, F32], ids=["float64", "float32"])
@pytest.mark.parametrize("family", JOINT_FAMILIES)
def test_every_joint_evaluates_on_the_piece_to_its_right(family, dtype):
    """For m = 1..200 and every k, the derivatives at ``breakpoints[k]`` are those of segment
    ``k`` at its start (of the last segment at ``t = 1``), whatever ``breakpoints[k]·m``
    rounds to."""
    g = torch.Generator().manual_seed(JOINT_FAMILIES.index(family))
    # At a joint u = 0 exactly: the first power coefficient, exact to rounding. At t = 1 the
    # float32 sum of the coefficients carries a few units in the last place more.
    rtol = torch.full((201,), 1e-12 if dtype == F64 else 1e-6, dtype=F64)
    mismatched = 0
    for m in range(1, 201):
        curve = _family(family, m, g, dtype)
        m = curve.num_segments
        b = curve.breakpoints
        assert b.dtype == dtype and b.shape == (m + 1,)
        # The joints are the correctly rounded quotients k/m.
        assert b.tolist() == (torch.arange(m + 1, dtype=dtype) / m).tolist()
        seg = curve.segment_control_points().detach().to(F64).numpy()
        want1, want2 = _right_derivatives(seg, m)
        _, got1, got2 = (x.to(F64).numpy() for x in curve.derivatives(b, 2))
        d = seg.shape[1] - 1
        scale1 = m * d * np.abs(seg).max()                   # the size of each derivative
        scale2 = m * scale1 * d
        tol = rtol[: m + 1].numpy().copy()
        tol[-1] *= 1 if dtype == F64 else 100
        bad = (np.abs(got1 - want1).max(-1) > tol * scale1) | (
            np.abs(got2 - want2).max(-1) > tol * scale2 * 10)
        mismatched += int(bad.sum())
    assert mismatched == 0


def test_reproduction_47_unit_quadratics():
    """A straight line of 47 unit quadratics, segment 12's control point on its start:
    ``breakpoints[12]·47`` rounds to 11.999999999999998, the speed there is still 0."""
    m = 47
    c = torch.zeros(2 * m + 1, 2, dtype=F64)
    c[:, 0] = torch.arange(2 * m + 1, dtype=F64) / 2
    c[25] = c[24]
    curve = BezierSpline(c, degree=2)
    b = curve.breakpoints
    assert float(b[12] * 47) < 12.0                       # the rounding that used to decide
    assert curve.speed(b[12:13]).tolist() == [0.0]
    assert curve.speed(b[11:14]).tolist() == [47.0, 0.0, 47.0]
    # Just left of the joint: segment 11, speed 47.
    left = torch.nextafter(b[12:13], torch.zeros(1, dtype=F64))
    assert curve.speed(left).tolist() == [47.0]


@pytest.mark.parametrize("dtype", [F64, F32], ids=["float64", "float32"])
def test_font_like_contours_joints(dtype):
    """The font check: random closed contours of quadratics in which straight lines are
    written as quadratics with their control point on the start or on the end point. At
    every joint the speed is the right piece's: 0 where its control point sits on its start,
    ``2m·|P_end - P_start|`` where it sits on its end."""
    g = np.random.default_rng(7)
    joints = wrong = 0
    for _ in range(300):
        m = int(g.integers(1, 120))
        ends = np.round(g.uniform(0, 1000, size=(m + 1, 2)))
        ends[-1] = ends[0]                                   # closed contour
        ctrl = np.empty((2 * m + 1, 2))
        ctrl[0::2] = ends
        kind = g.integers(0, 3, size=m)                      # 0 start, 1 end, 2 curved
        mids = np.round(g.uniform(0, 1000, size=(m, 2)))
        ctrl[1::2] = np.where(kind[:, None] == 0, ends[:-1],
                              np.where(kind[:, None] == 1, ends[1:], mids))
        curve = BezierSpline(torch.tensor(ctrl, dtype=dtype), degree=2)
        v = curve.speed(curve.breakpoints[:-1]).to(F64).numpy()
        want = 2 * m * np.linalg.norm(ctrl[1::2] - ctrl[0:-1:2], axis=-1)
        tol = 1e-9 if dtype == F64 else 1e-3
        joints += m
        wrong += int((np.abs(v - want) > tol * (1 + want)).sum())
    assert joints > 10_000
    assert wrong == 0


def _bspline_case(g: np.random.Generator, p: int):
    """A clamped B-spline on random knots in [lo, hi] (lo != 0), interior knots of
    multiplicity p (C0 joints: the speed jumps)."""
    inner = np.sort(g.uniform(0.3, 7.3, size=int(g.integers(1, 12))))
    lo, hi = 0.3 - g.uniform(0, 1), 7.3 + g.uniform(0, 1)
    knots = np.concatenate([[lo] * (p + 1), np.repeat(inner, p), [hi] * (p + 1)])
    n = len(knots) - p - 1
    ctrl = g.normal(size=(n, 2))
    return knots, ctrl, inner, lo, hi


@pytest.mark.parametrize("p", [1, 2, 3])
def test_bspline_joints_on_the_right_span(p):
    """Against SciPy (which evaluates a knot on the span to its right): the velocity at every
    breakpoint is the right span's, on knot vectors whose mapping to ``t`` rounds."""
    g = np.random.default_rng(p)
    for _ in range(60):
        knots, ctrl, inner, lo, hi = _bspline_case(g, p)
        curve = BSpline(torch.tensor(ctrl), degree=p, knots=torch.tensor(knots))
        b = curve.breakpoints
        assert b.shape == (len(inner) + 2,)
        ref = interpolate.BSpline(knots, ctrl, p).derivative()
        want = ref(np.concatenate([[lo], inner, [hi]])) * (hi - lo)
        got = curve.velocity(b).numpy()                      # t = 1: the last span's end
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
        # Just left of each interior joint: the span to its left.
        left = torch.nextafter(b[1:-1], torch.zeros_like(b[1:-1]))
        want_left = np.stack([
            ref(np.nextafter(k, -np.inf)) for k in inner]) * (hi - lo)
        np.testing.assert_allclose(curve.velocity(left).numpy(), want_left, rtol=1e-6,
                                   atol=1e-6)


def test_joint_gradient_in_t_is_kept():
    """Moving ``u`` onto ``[0, 1]`` at a joint keeps ``dP/dt`` for autograd."""
    c = torch.tensor([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0], [3.0, 1.0], [4.0, 0.0]], dtype=F64)
    curve = BezierSpline(c, degree=2)
    t = curve.breakpoints.clone().requires_grad_(True)
    p = curve(t)
    (gx,) = torch.autograd.grad(p[:, 0].sum(), t)
    np.testing.assert_allclose(gx.numpy(), curve.velocity(t.detach())[:, 0].numpy(),
                               rtol=1e-12)
    assert math.isfinite(float(gx.sum()))
