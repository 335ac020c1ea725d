"""RationalBezierSpline against closed forms (circles, ellipses) and autograd derivatives."""

from __future__ import annotations

import math

import mpmath
import pytest
import torch

import torcharc
from torcharc import BezierSpline, RationalBezierSpline

F64 = torch.float64
C45 = math.sqrt(0.5)


def quarter_circle(r: float = 1.0, dtype=F64) -> RationalBezierSpline:
    pts = torch.tensor([[r, 0.0], [r, r], [0.0, r]], dtype=dtype)
    return RationalBezierSpline(pts, torch.tensor([1.0, C45, 1.0], dtype=dtype), degree=2)


def circle_points(r: float, pieces: int, dtype=F64) -> tuple[torch.Tensor, torch.Tensor]:
    """A full circle as ``pieces`` rational quadratics, closed form: ``(2·pieces, 2)``."""
    half = math.pi / pieces
    angles = torch.arange(2 * pieces, dtype=dtype) * half
    odd = torch.arange(2 * pieces) % 2 == 1
    radius = torch.where(odd, torch.tensor(r / math.cos(half), dtype=dtype),
                         torch.tensor(r, dtype=dtype))
    pts = torch.stack([radius * torch.cos(angles), radius * torch.sin(angles)], -1)
    w = torch.where(odd, torch.tensor(math.cos(half), dtype=dtype), torch.tensor(1.0, dtype=dtype))
    return pts, w


def explicit(ctrl: torch.Tensor, w: torch.Tensor, degree: int, t: torch.Tensor) -> torch.Tensor:
    """``Σ B_i w_i C_i / Σ B_i w_i`` written out segment by segment (open path), ``(N, D)``."""
    m = (ctrl.shape[0] - 1) // degree
    seg = (t.detach() * m).floor().clamp(0, m - 1)
    u = t * m - seg
    k = seg.long()
    num = torch.zeros(t.shape[0], ctrl.shape[1], dtype=ctrl.dtype)
    den = torch.zeros(t.shape[0], dtype=ctrl.dtype)
    for i in range(degree + 1):
        b = math.comb(degree, i) * u**i * (1 - u) ** (degree - i)
        idx = degree * k + i
        num = num + (b * w[idx])[:, None] * ctrl[idx]
        den = den + b * w[idx]
    return num / den[:, None]


def autograd_derivatives(f, t: torch.Tensor, order: int) -> list[torch.Tensor]:
    """Derivatives of ``f(t)`` ``(N, D)`` by reverse-mode autograd (row j depends on t_j)."""
    t = t.clone().requires_grad_(True)
    out = [f(t)]
    for _ in range(order):
        prev = out[-1]
        cols = [torch.autograd.grad(prev[:, j].sum(), t, create_graph=True)[0]
                for j in range(prev.shape[1])]
        out.append(torch.stack(cols, -1))
    return [o.detach() for o in out]


# ---------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("r", [1.0, 2.5])
def test_quarter_circle(r, dtype, tolerances):
    curve = quarter_circle(r, dtype)
    t = torch.linspace(0, 1, 101, dtype=dtype)
    tol = tolerances[dtype]
    torch.testing.assert_close(curve(t).norm(dim=-1), torch.full_like(t, r), **tol)
    want = torch.tensor(math.pi / 2 * r, dtype=dtype)
    for method in ("quadrature", "table"):
        torch.testing.assert_close(torcharc.arc_length(curve, method=method), want, **tol)
    # The ODE solve is as exact as its tolerance (rtol 1e-10 in float64).
    ode_tol = tol if dtype == torch.float32 else {"rtol": 1e-9, "atol": 0.0}
    torch.testing.assert_close(torcharc.arc_length(curve, method="ode"), want, **ode_tol)
    assert curve.num_segments == 1 and not curve.closed


def test_quarter_circle_derivatives_closed_form():
    # On a circle of radius r the speed is r·|dθ/dt|, θ = atan2(y, x) (here by autograd).
    curve = quarter_circle(2.0)
    t = torch.linspace(0, 1, 41, dtype=F64)
    angle = autograd_derivatives(
        lambda s: torch.atan2(curve(s)[:, 1], curve(s)[:, 0])[:, None], t, 1)[1][:, 0]
    torch.testing.assert_close(curve.speed(t), 2.0 * angle.abs(), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("pieces", [3, 4, 7])
def test_full_circle_closed(pieces, dtype, tolerances):
    r = 1.75
    pts, w = circle_points(r, pieces, dtype)
    curve = RationalBezierSpline(pts, w, degree=2, closed=True)
    assert curve.closed and curve.num_segments == pieces
    t = torch.linspace(0, 1, 257, dtype=dtype)
    tol = tolerances[dtype]
    torch.testing.assert_close(curve(t).norm(dim=-1), torch.full_like(t, r), **tol)
    torch.testing.assert_close(curve(torch.tensor(1.0, dtype=dtype)), pts[0], **tol)
    torch.testing.assert_close(torcharc.arc_length(curve),
                               torch.tensor(2 * math.pi * r, dtype=dtype), **tol)
    torch.testing.assert_close(curve.breakpoints, torch.linspace(0, 1, pieces + 1, dtype=dtype))
    # Equal arc-length steps are equal angles: chords between consecutive samples agree (to
    # the table's default accuracy, 1e-10 of the length in float64).
    samples = torcharc.sample_constant_speed(curve, 25)
    chords = (samples.points[1:] - samples.points[:-1]).norm(dim=-1)
    torch.testing.assert_close(chords, torch.full_like(chords, 2 * r * math.sin(math.pi / 24)),
                               rtol=0.0, atol=(1e-5 if dtype == torch.float32 else 1e-10) * 2
                               * math.pi * r)
    # Distances wrap on a closed curve.
    s = torch.tensor([0.25 * math.pi * r, 2.25 * math.pi * r], dtype=dtype)
    t_wrapped = torcharc.invert(curve, s, wrap=True)
    torch.testing.assert_close(t_wrapped[0], t_wrapped[1], **tol)


def test_ellipse_arc_against_elliptic_integral():
    # An affine image of the quarter circle (same weights) is a quarter ellipse of semi-axes
    # a, b: its length is the incomplete elliptic integral of the second kind.
    a, b = 3.0, 1.25
    pts = torch.tensor([[a, 0.0], [a, b], [0.0, b]], dtype=F64)
    curve = RationalBezierSpline(pts, torch.tensor([1.0, C45, 1.0], dtype=F64), degree=2)
    want = float(a * mpmath.ellipe(1 - (b / a) ** 2))          # a·E(e²), quarter perimeter
    assert abs(float(torcharc.arc_length(curve)) - want) <= 1e-12 * want
    x, y = curve(torch.linspace(0, 1, 50, dtype=F64)).unbind(-1)
    torch.testing.assert_close((x / a) ** 2 + (y / b) ** 2, torch.ones(50, dtype=F64))


def test_geometry_on_a_rational_circle():
    # Curvature uses the exact first and second derivatives: 1/r on a circle; the closest
    # point to q is r·q/|q|; the table inverts s -> t so that the angle is s/r.
    r = 2.0
    pts, w = circle_points(r, 4)
    curve = RationalBezierSpline(pts, w, degree=2, closed=True)
    t = torch.linspace(0, 1, 37, dtype=F64)
    torch.testing.assert_close(torcharc.geometry.curvature(curve, t), torch.full_like(t, 1 / r))
    q = torch.tensor([[3.0, 0.1], [-1.0, -4.0]], dtype=F64)
    found = torcharc.geometry.closest_point(curve, q)
    torch.testing.assert_close(found.point, r * q / q.norm(dim=-1, keepdim=True))
    table = torcharc.ArcLengthTable(curve)
    s = torch.linspace(0, 2 * math.pi * r, 50, dtype=F64)[:-1]
    p = curve(torcharc.invert(curve, s, table=table))
    angle = torch.atan2(p[:, 1], p[:, 0]) % (2 * math.pi)
    torch.testing.assert_close(angle, s / r, rtol=0, atol=1e-9)


def test_gradcheck_points_and_weights():
    g = torch.Generator().manual_seed(5)
    ctrl = torch.randn(5, 2, generator=g, dtype=F64, requires_grad=True)
    w = (0.5 + torch.rand(5, generator=g, dtype=F64)).requires_grad_(True)
    t = torch.linspace(0.03, 0.97, 6, dtype=F64)

    def f(c, weights):
        return RationalBezierSpline(c, weights, degree=2).derivatives(t, 2)

    assert torch.autograd.gradcheck(f, (ctrl, w))


# ---------------------------------------------------------------------------- derivatives
@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_derivatives_match_autograd(degree):
    g = torch.Generator().manual_seed(degree)
    m = 3
    ctrl = torch.randn(degree * m + 1, 3, generator=g, dtype=F64)
    w = 0.3 + 2 * torch.rand(degree * m + 1, generator=g, dtype=F64)
    curve = RationalBezierSpline(ctrl, w, degree=degree)
    # Interior points of the segments (derivatives jump at the joints).
    t = (torch.arange(m, dtype=F64)[:, None] + torch.linspace(0.05, 0.95, 7, dtype=F64)) / m
    t = t.reshape(-1)
    want = autograd_derivatives(lambda s: explicit(ctrl, w, degree, s), t, 3)
    got = curve.derivatives(t, 3)
    for k in range(4):
        torch.testing.assert_close(got[k], want[k], rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(curve.velocity(t), want[1], rtol=1e-10, atol=1e-10)


def test_unit_weights_equal_bezier_spline():
    g = torch.Generator().manual_seed(1)
    ctrl = torch.randn(2, 7, 2, generator=g, dtype=F64)
    rational = RationalBezierSpline(ctrl, torch.ones(2, 7, dtype=F64), degree=3)
    plain = BezierSpline(ctrl, degree=3)
    t = torch.rand(2, 13, generator=g, dtype=F64)
    for a, b in zip(rational.derivatives(t, 3), plain.derivatives(t, 3), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(torcharc.arc_length(rational), torcharc.arc_length(plain))


@pytest.mark.parametrize(("segments", "closed"), [(3, False), (7, True), (47, False)])
def test_unit_weights_same_breakpoints_and_positions_as_bezier_spline(dtype, segments,
                                                                        closed):
    """Regression: the breakpoints were ``linspace(0, 1, m + 1)``, an ulp off ``k/m`` for
    these ``m`` (the joints where segments are located): now the piecewise families' own."""
    degree = 2
    g = torch.Generator().manual_seed(segments)
    n = degree * segments + (0 if closed else 1)
    ctrl = torch.randn(n, 2, generator=g, dtype=dtype)
    rational = RationalBezierSpline(ctrl, torch.ones(n, dtype=dtype), degree=degree,
                                    closed=closed)
    plain = BezierSpline(ctrl, degree=degree, closed=closed)
    assert isinstance(rational, torcharc.PiecewiseBezier)
    assert (rational.degree, rational.closed, rational.num_segments) == (degree, closed,
                                                                          segments)
    exact = torch.tensor([k / segments for k in range(segments + 1)], dtype=dtype)
    assert torch.equal(rational.breakpoints, exact)
    assert torch.equal(rational.breakpoints, plain.breakpoints)
    assert not torch.equal(torch.linspace(0.0, 1.0, segments + 1, dtype=dtype), exact)
    # At the joints and between them, on the same segments.
    t = torch.cat([exact, torch.rand(29, generator=g, dtype=dtype)])
    tol = 1e-12 if dtype == F64 else 2e-5
    torch.testing.assert_close(rational(t), plain(t), rtol=tol, atol=tol)
    torch.testing.assert_close(rational.velocity(t), plain.velocity(t), rtol=tol,
                               atol=tol * segments)


def test_scaled_weights_same_curve():
    g = torch.Generator().manual_seed(2)
    ctrl = torch.randn(5, 2, generator=g, dtype=F64)
    w = 0.5 + torch.rand(5, generator=g, dtype=F64)
    t = torch.linspace(0, 1, 21, dtype=F64)
    a = RationalBezierSpline(ctrl, w, degree=2)(t)
    b = RationalBezierSpline(ctrl, 7.0 * w, degree=2)(t)
    torch.testing.assert_close(a, b, rtol=1e-13, atol=1e-13)


# ---------------------------------------------------------------------------- batches
def test_batch_shapes_and_per_curve_equality(dtype):
    g = torch.Generator().manual_seed(3)
    ctrl = torch.randn(2, 3, 7, 2, generator=g, dtype=dtype)
    w = 0.5 + torch.rand(2, 3, 7, generator=g, dtype=dtype)
    curve = RationalBezierSpline(ctrl, w, degree=2)
    assert curve.batch_shape == (2, 3) and curve.dim == 2 and curve.num_segments == 3
    assert curve.segment_control_points().shape == (2, 3, 3, 3, 2)
    assert curve.segment_weights().shape == (2, 3, 3, 3)
    assert curve.homogeneous_segments().shape == (2, 3, 3, 3, 3)
    shared = torch.linspace(0, 1, 11, dtype=dtype)
    assert curve(shared).shape == (2, 3, 11, 2)
    per_curve = torch.rand(2, 3, 5, generator=g, dtype=dtype)
    assert curve.derivatives(per_curve, 3)[3].shape == (2, 3, 5, 2)
    assert curve(torch.tensor(0.5, dtype=dtype)).shape == (2, 3, 2)
    L = torcharc.arc_length(curve)
    assert L.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            one = RationalBezierSpline(ctrl[i, j], w[i, j], degree=2)
            torch.testing.assert_close(one(per_curve[i, j]), curve(per_curve)[i, j])
            torch.testing.assert_close(torcharc.arc_length(one), L[i, j])


def test_gradients_reach_points_and_weights():
    pts, w = circle_points(1.0, 4)
    curve = RationalBezierSpline(pts, w, degree=2, closed=True, learnable=True)
    assert isinstance(curve.weights, torch.nn.Parameter)
    torcharc.arc_length(curve).backward()
    assert curve.control_points.grad is not None and curve.weights.grad is not None
    # Scaling the circle scales its length: dL/dC · C = L.
    L = 2 * math.pi
    assert abs(float((curve.control_points.grad * pts).sum()) - L) < 1e-9
    # Scaling all weights leaves the curve unchanged: dL/dw · w = 0.
    assert abs(float((curve.weights.grad * w).sum())) < 1e-9


def test_device_and_dtype_preserved(device, dtype):
    pts, w = circle_points(2.0, 4, dtype)
    curve = RationalBezierSpline(pts.to(device), w.to(device), degree=2, closed=True)
    t = torch.linspace(0, 1, 33, dtype=dtype, device=device)
    out = curve.derivatives(t, 3)
    assert all(o.device.type == device.type and o.dtype == dtype for o in out)
    L = torcharc.arc_length(curve)
    assert L.device.type == device.type and L.dtype == dtype
    assert abs(float(L) - 4 * math.pi) <= (1e-5 if dtype == torch.float32 else 1e-12) * 4 * math.pi


def test_moves_with_to():
    curve = quarter_circle(1.0, torch.float32).to(F64)
    assert curve.dtype == F64 and curve.weights.dtype == F64


# ---------------------------------------------------------------------------- errors
def test_errors():
    pts = torch.zeros(5, 2, dtype=F64)
    w = torch.ones(5, dtype=F64)
    with pytest.raises(ValueError, match=r"weights must be > 0"):
        RationalBezierSpline(pts, torch.tensor([1.0, 0.0, 1.0, 1.0, 1.0], dtype=F64), degree=2)
    with pytest.raises(ValueError, match=r"weights must be > 0"):
        RationalBezierSpline(pts, -w, degree=2)
    with pytest.raises(ValueError, match=r"weights must be finite"):
        RationalBezierSpline(pts, torch.tensor([1.0, math.nan, 1, 1, 1], dtype=F64), degree=2)
    with pytest.raises(ValueError, match=r"weights must have shape \(\*batch, n\) = \(5,\)"):
        RationalBezierSpline(pts, torch.ones(4, dtype=F64), degree=2)
    with pytest.raises(TypeError, match=r"weights must be a floating-point tensor"):
        RationalBezierSpline(pts, torch.ones(5, dtype=torch.int64), degree=2)
    with pytest.raises(ValueError, match=r"open degree-3 RationalBezierSpline must number "
                                         r"degree·m \+ 1.*got n = 5"):
        RationalBezierSpline(pts, w, degree=3)
    with pytest.raises(ValueError, match=r"closed degree-2 RationalBezierSpline must number "
                                         r"degree·m .*got n = 5"):
        RationalBezierSpline(pts, w, degree=2, closed=True)
    with pytest.raises(ValueError, match=r"needs at least 4 points"):
        RationalBezierSpline(pts[:2], w[:2], degree=3)
    with pytest.raises(TypeError, match=r"closed must be a bool"):
        RationalBezierSpline(pts, w, degree=2, closed=1)
    with pytest.raises(TypeError, match=r"degree"):
        RationalBezierSpline(pts, w, degree=2.0)
    with pytest.raises(ValueError, match=r"control_points must be finite"):
        RationalBezierSpline(torch.full((3, 2), math.inf, dtype=F64), w[:3], degree=2)


@pytest.mark.parametrize("family", ["rational_bezier", "nurbs"])
def test_a_circle_far_from_the_origin_keeps_the_default_accuracy(family):
    """A full circle of radius 1 centred at (2e8, -3e8), as four rational quadratics
    (`RationalBezierSpline`, and the same curve as a clamped quadratic NURBS): its length is
    2π to 1e-12 and the default table's constant-speed parameters are within its float64
    tolerance of the closed form ``s(t) = atan2`` of the local point (the quotient rule
    cancels to the coordinates' size, 2e8; about the first control point it keeps the
    curve's)."""
    from torcharc.arclength.table import default_table_tol

    local, w = circle_points(1.0, 4)
    center = torch.tensor([2e8, -3e8], dtype=F64)
    closed_local = torch.cat([local, local[:1]])
    w_closed = torch.cat([w, w[:1]])
    if family == "nurbs":
        knots = torch.tensor([0, 0, 0, .25, .25, .5, .5, .75, .75, 1, 1, 1], dtype=F64)
        curve = torcharc.BSpline(closed_local + center, degree=2, knots=knots,
                                 weights=w_closed)
    else:
        curve = RationalBezierSpline(closed_local + center, w_closed, degree=2)
    L = float(torcharc.arc_length(curve))
    assert abs(L - 2 * math.pi) <= 1e-12 * 2 * math.pi
    n = 65
    _, t = torcharc.sample_constant_speed(curve, n)
    # The point of the same curve about its centre, exactly: segment by segment.
    p = explicit(closed_local, w_closed, 2, t.detach())
    angle = torch.atan2(p[:, 1], p[:, 0])
    s = torch.remainder(angle, 2 * math.pi)
    s[-1] = 2 * math.pi if float(t[-1]) == 1.0 else s[-1]
    want = torch.linspace(0, 1, n, dtype=F64) * 2 * math.pi
    err = float((s - want).abs().max()) / (2 * math.pi)
    assert err <= default_table_tol(F64), err
