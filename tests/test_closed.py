"""Closed composite paths: the last segment ends at the first point, distances wrap."""

from __future__ import annotations

import math

import pytest
import torch

import torcharc

F64 = torch.float64


def _loop_points(batch=(), n=6, degree=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*batch, degree * n, 2, generator=g, dtype=F64)


@pytest.mark.parametrize("degree", [1, 2, 3, 5])
def test_closed_bezier_spline_equals_the_open_path_back_to_its_start(degree):
    pts = _loop_points((3,), n=4, degree=degree)
    closed = torcharc.BezierSpline(pts, degree=degree, closed=True)
    opened = torcharc.BezierSpline(torch.cat([pts, pts[..., :1, :]], -2), degree=degree)
    assert closed.closed and not opened.closed and closed.num_segments == 4
    t = torch.linspace(0, 1, 41, dtype=F64)
    for a, b in zip(closed.derivatives(t, 3), opened.derivatives(t, 3), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-13)
    torch.testing.assert_close(closed(1.0), closed(0.0), rtol=0, atol=1e-15)


def test_closed_square_wraps_distances():
    square = torcharc.BezierSpline(torch.tensor([[0., 0.], [1., 0.], [1., 1.], [0., 1.]],
                                                dtype=F64), degree=1, closed=True)
    assert abs(float(torcharc.arc_length(square)) - 4.0) < 1e-14
    s = torch.tensor([0.5, 4.5, -0.5, 9.0], dtype=F64)
    for method in ("table", "newton", "ode"):
        t = torcharc.invert(square, s, wrap=True, method=method)
        expected = torch.tensor([[0.5, 0.0], [0.5, 0.0], [0.0, 0.5], [1.0, 0.0]], dtype=F64)
        torch.testing.assert_close(square(t), expected, rtol=0, atol=1e-9)
        clamped = torcharc.invert(square, s, method=method)        # open use clamps
        torch.testing.assert_close(clamped[1:], torch.tensor([1.0, 0.0, 1.0], dtype=F64))


def test_closed_hermite_circle():
    n = 8
    angle = torch.arange(n, dtype=F64) * (2 * math.pi / n)
    pts = torch.stack([angle.cos(), angle.sin()], -1)
    # dP/du = 3·(4/3)·tan(θ/4): the standard cubic arc, handles 4/3·tan(θ/4) long.
    tangents = torch.stack([-angle.sin(), angle.cos()], -1) * (4 * math.tan(math.pi / (2 * n)))
    curve = torcharc.Hermite(pts, tangents, closed=True)
    assert curve.num_segments == n and curve.closed
    torch.testing.assert_close(curve(1.0), curve(0.0), rtol=0, atol=1e-15)
    # For 45° arcs that cubic is within 5e-6 of the unit circle (its radial error peaks at
    # 4.2e-6 mid-segment), so the length is within 2π·5e-6.
    radius = curve(torch.linspace(0, 1, 401, dtype=F64)).norm(dim=-1)
    assert float((radius - 1).abs().max()) < 5e-6
    assert abs(float(torcharc.arc_length(curve)) - 2 * math.pi) < 2 * math.pi * 5e-6
    opened = torcharc.Hermite(torch.cat([pts, pts[:1]]), torch.cat([tangents, tangents[:1]]))
    torch.testing.assert_close(torcharc.arc_length(curve), torcharc.arc_length(opened))


def test_closed_point_count_errors():
    with pytest.raises(ValueError, match=r"must number degree·m \(e.g. 3, 6, ...\) for a closed"):
        torcharc.BezierSpline(torch.zeros(7, 2), degree=3, closed=True)
    with pytest.raises(ValueError, match=r"must number degree·m \+ 1"):
        torcharc.BezierSpline(torch.zeros(6, 2), degree=3)
    with pytest.raises(TypeError, match="closed must be a bool, got str"):
        torcharc.BezierSpline(torch.zeros(6, 2), closed="yes")
    with pytest.raises(TypeError, match="closed must be a bool, got int"):
        torcharc.Hermite(torch.zeros(3, 2), torch.zeros(3, 2), closed=1)
    with pytest.raises(ValueError, match="at least 2"):
        torcharc.BezierSpline(torch.zeros(1, 2), degree=1, closed=True)


def test_constant_speed_samples_around_a_closed_path_are_evenly_spaced():
    curve = torcharc.BezierSpline(_loop_points(n=5), closed=True)
    points, t = torcharc.sample_constant_speed(curve, 101, method="newton")
    s = torcharc.arc_length(curve, t)
    steps = s.diff()
    L = torcharc.arc_length(curve)
    assert float((steps * 100 / L - 1).abs().max()) < 1e-10
    torch.testing.assert_close(points[-1], points[0], rtol=0, atol=1e-12)
