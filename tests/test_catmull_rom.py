"""Catmull-Rom splines against hand-computed controls and Barry-Goldman's recursion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torcharc import CatmullRom

F64 = torch.float64
ALPHAS = [0.0, 0.5, 1.0]

WAYPOINTS = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 2.5], [4.0, 0.5], [6.0, 1.0],
                          [6.5, 3.0]], dtype=F64)


def barry_goldman(p0, p1, p2, p3, alpha: float, u: np.ndarray) -> np.ndarray:
    """Barry-Goldman's pyramid for the segment ``p1 -> p2``, at knot ``t1 + u (t2 - t1)``."""
    t0 = 0.0
    t1 = t0 + np.linalg.norm(p1 - p0) ** alpha
    t2 = t1 + np.linalg.norm(p2 - p1) ** alpha
    t3 = t2 + np.linalg.norm(p3 - p2) ** alpha
    t = (t1 + u * (t2 - t1))[:, None]
    a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
    a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
    a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
    b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
    b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
    return (t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2


def chord_intervals(p: np.ndarray, alpha: float, closed: bool) -> np.ndarray:
    q = np.concatenate([p, p[:1]]) if closed else p
    return np.linalg.norm(np.diff(q, axis=0), axis=1) ** alpha


def self_intersects(path: np.ndarray) -> bool:
    """Whether two non-adjacent edges of a 2-D polyline cross (vectorised orientation test)."""
    a, b = path[:-1], path[1:]

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    A, B, C, D = a[:, None], b[:, None], a[None], b[None]
    hit = (orient(A, B, C) * orient(A, B, D) < 0) & (orient(C, D, A) * orient(C, D, B) < 0)
    i, j = np.triu_indices(len(a), 2)
    return bool(hit[i, j].any())


# ---------------------------------------------------------------------------- exact values
def test_uniform_segment_controls_by_hand():
    p = WAYPOINTS
    segs = CatmullRom(p, alpha=0.0).segment_control_points()
    # Interior segment 2 (P2 -> P3): B1 = P2 + (P3 - P1)/6, B2 = P3 - (P4 - P2)/6.
    want = torch.stack([p[2], p[2] + (p[3] - p[1]) / 6, p[3] - (p[4] - p[2]) / 6, p[3]])
    torch.testing.assert_close(segs[2], want)
    # First segment with the phantom point 2 P0 - P1: B1 = P0 + (P1 - (2 P0 - P1))/6.
    phantom = 2 * p[0] - p[1]
    torch.testing.assert_close(segs[0, 1], p[0] + (p[1] - phantom) / 6)
    # Positions of segment 2 against the cubic Bezier of those controls, written out.
    m = 5
    u = torch.linspace(0, 1, 11, dtype=F64)
    got = CatmullRom(p, alpha=0.0)((2 + u) / m)
    b = want
    ref = ((1 - u) ** 3)[:, None] * b[0] + (3 * u * (1 - u) ** 2)[:, None] * b[1] \
        + (3 * u**2 * (1 - u))[:, None] * b[2] + (u**3)[:, None] * b[3]
    torch.testing.assert_close(got, ref)


@pytest.mark.parametrize("alpha", [0.0, 0.25, 0.5, 1.0])
@pytest.mark.parametrize("closed", [False, True])
def test_positions_match_barry_goldman(alpha, closed):
    p = WAYPOINTS.numpy()
    n = len(p)
    curve = CatmullRom(WAYPOINTS, alpha=alpha, closed=closed)
    if closed:
        ext = np.concatenate([p[-1:], p, p[:2]])
    else:
        ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    m = n if closed else n - 1
    u = np.linspace(0.0, 1.0, 9)
    for i in range(m):
        want = barry_goldman(*ext[i:i + 4], alpha, u)
        got = curve(torch.from_numpy((i + u) / m)).numpy()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"segment {i}")


def test_derivatives_match_finite_differences():
    curve = CatmullRom(WAYPOINTS, alpha=0.5)
    t = torch.linspace(0.03, 0.97, 15, dtype=F64)       # away from the joints k/5
    h = 1e-6
    fd = (curve(t + h) - curve(t - h)) / (2 * h)
    torch.testing.assert_close(curve.velocity(t), fd, rtol=1e-7, atol=1e-7)
    fd2 = (curve.velocity(t + h) - curve.velocity(t - h)) / (2 * h)
    torch.testing.assert_close(curve.acceleration(t), fd2, rtol=1e-6, atol=1e-6)


def test_two_points_give_a_straight_segment():
    p = torch.tensor([[1.0, -1.0, 2.0], [3.0, 0.0, 0.0]], dtype=F64)
    t = torch.linspace(0, 1, 7, dtype=F64)
    for alpha in ALPHAS:
        curve = CatmullRom(p, alpha=alpha)
        torch.testing.assert_close(curve(t), p[0] + t[:, None] * (p[1] - p[0]))
        torch.testing.assert_close(curve.velocity(t), (p[1] - p[0]).expand(7, 3))


# ---------------------------------------------------------------------------- properties
@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("closed", [False, True])
def test_interpolates_every_waypoint(alpha, closed, dtype, tol):
    p = WAYPOINTS.to(dtype)
    curve = CatmullRom(p, alpha=alpha, closed=closed)
    n = p.shape[0]
    m = n if closed else n - 1
    assert curve.num_segments == m and curve.closed is closed
    knots = torch.arange(m + 1, dtype=dtype) / m
    want = torch.cat([p, p[:1]]) if closed else p
    torch.testing.assert_close(curve(knots), want, **tol)
    torch.testing.assert_close(curve.breakpoints, knots)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("closed", [False, True])
def test_continuity_at_joints(alpha, closed):
    """G1 for every alpha; C1 in the knot parameter; C1 in t for alpha = 0."""
    p = WAYPOINTS
    n = p.shape[0]
    curve = CatmullRom(p, alpha=alpha, closed=closed)
    m = curve.num_segments
    delta = torch.from_numpy(chord_intervals(p.numpy(), alpha, closed))   # per segment
    # One-sided velocities at the interior joints (and across the wrap when closed).
    segs = curve.segment_control_points()
    v_end = 3 * m * (segs[:, 3] - segs[:, 2])          # left limit at the end of segment i
    v_start = 3 * m * (segs[:, 1] - segs[:, 0])        # right limit at the start of segment i
    nxt = torch.arange(1, m + 1) % m if closed else torch.arange(1, m)
    cur = torch.arange(m) if closed else torch.arange(m - 1)
    left, right = v_end[cur], v_start[nxt]
    # Velocities from the public API agree with those one-sided values.
    h = 1e-9
    knots = (cur + 1).to(F64) / m
    torch.testing.assert_close(curve.velocity(knots - h), left, rtol=0, atol=1e-5)
    if not closed:
        torch.testing.assert_close(curve.velocity(knots), right, rtol=0, atol=1e-12)
    # C1 with respect to the knot parameter: dP/du / Δ is the same on both sides.
    torch.testing.assert_close(left / delta[cur, None], right / delta[nxt, None])
    # G1: the unit tangents agree.
    unit = lambda v: v / v.norm(dim=-1, keepdim=True)  # noqa: E731
    torch.testing.assert_close(unit(left), unit(right))
    if alpha == 0.0:
        torch.testing.assert_close(left, right)
    if closed:
        torch.testing.assert_close(curve(1.0), curve(0.0))
        assert n == m


def test_closed_wrap_from_public_api():
    curve = CatmullRom(WAYPOINTS, alpha=0.0, closed=True)
    torch.testing.assert_close(curve(1.0), WAYPOINTS[0])
    torch.testing.assert_close(curve.velocity(1.0), curve.velocity(0.0))
    torch.testing.assert_close(curve.acceleration(1.0 - 1e-12), curve.acceleration(1.0))


def test_centripetal_has_no_loop_where_uniform_does():
    # A short middle segment between far neighbours: the uniform segment loops.
    p = torch.tensor([[0.0, 0.0], [1.0, 1.0], [1.1, 1.0], [2.1, 0.0]], dtype=F64)
    t = torch.linspace(1 / 3, 2 / 3, 400, dtype=F64)
    assert self_intersects(CatmullRom(p, alpha=0.0)(t).numpy())
    centripetal = CatmullRom(p, alpha=0.5)
    assert not self_intersects(centripetal(t).numpy())
    assert centripetal.speed(t).min() > 0.1                 # no cusp either


# ---------------------------------------------------------------------------- duplicates
DUPLICATES = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0],
                           [2.0, 1.0], [3.0, 0.0], [3.0, 0.0]], dtype=F64)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("closed", [False, True])
def test_coincident_points_stay_finite(alpha, closed, dtype):
    pts = DUPLICATES.to(dtype)
    curve = CatmullRom(pts, alpha=alpha, closed=closed, learnable=True)
    t = torch.linspace(0, 1, 101, dtype=dtype)
    out = curve.derivatives(t, 3)
    for d in out:
        assert torch.isfinite(d).all()
    loss = sum(d.square().sum() for d in out) + curve.speed(t).sum()
    loss.backward()
    assert torch.isfinite(curve.points.grad).all()
    m = curve.num_segments
    knots = torch.arange(m + 1, dtype=dtype) / m
    want = torch.cat([pts, pts[:1]]) if closed else pts
    torch.testing.assert_close(curve(knots).detach(), want)
    if alpha > 0:
        # A segment between coincident points is that point.
        u = torch.linspace(0, 1, 5, dtype=dtype)
        torch.testing.assert_close(curve((2 + u) / m).detach(), pts[2].expand(5, 2))


@pytest.mark.parametrize("alpha", ALPHAS)
def test_all_points_coincident(alpha):
    pts = torch.ones(4, 3, dtype=F64).requires_grad_(True)
    curve = CatmullRom(pts, alpha=alpha, closed=True)
    t = torch.linspace(0, 1, 9, dtype=F64)
    pos, vel = curve.derivatives(t, 1)
    torch.testing.assert_close(pos, torch.ones(9, 3, dtype=F64))
    torch.testing.assert_close(vel, torch.zeros(9, 3, dtype=F64))
    curve.speed(t).sum().backward()
    assert torch.isfinite(pts.grad).all()


def test_near_duplicates_are_continuous():
    """Merging two points is the limit of bringing them together (alpha < 1)."""
    t = torch.linspace(0, 1, 31, dtype=F64)
    exact = CatmullRom(DUPLICATES, alpha=0.5)(t)
    nudged = DUPLICATES.clone()
    nudged[3, 1] += 1e-12
    torch.testing.assert_close(CatmullRom(nudged, alpha=0.5)(t), exact, rtol=0, atol=1e-5)


# ---------------------------------------------------------------------------- batch, grads
@settings(max_examples=12, deadline=None)
@given(n=st.integers(3, 7), alpha=st.floats(0.0, 1.0), closed=st.booleans(),
       seed=st.integers(0, 2**31 - 1))
def test_batched_equals_per_curve_and_interpolates(n, alpha, closed, seed):
    g = torch.Generator().manual_seed(seed)
    pts = torch.randn(2, n, 3, generator=g, dtype=F64)
    curve = CatmullRom(pts, alpha=alpha, closed=closed)
    t = torch.rand(2, 6, generator=g, dtype=F64)
    out = curve.derivatives(t, 2)
    for b in range(2):
        single = CatmullRom(pts[b], alpha=alpha, closed=closed).derivatives(t[b], 2)
        for k in range(3):
            torch.testing.assert_close(out[k][b], single[k])
    m = curve.num_segments
    knots = torch.arange(m, dtype=F64) / m
    torch.testing.assert_close(curve(knots), pts[:, :m])


def test_segment_control_points_gradients():
    pts = WAYPOINTS.clone().requires_grad_(True)
    curve = CatmullRom(pts, alpha=0.5)
    segs = curve.segment_control_points()
    assert segs.shape == (5, 4, 2) and curve.degree == 3 and curve.alpha == 0.5
    segs[2, 1].sum().backward()
    # B1 of segment 2 depends on P1, P2, P3 only.
    used = pts.grad.abs().sum(-1) > 0
    assert used.tolist() == [False, True, True, True, False, False]


def test_learnable_and_repr():
    curve = CatmullRom(WAYPOINTS, alpha=1.0, closed=True, learnable=True)
    assert [n for n, _ in curve.named_parameters()] == ["points"]
    assert "alpha=1.0" in repr(curve) and "closed=True" in repr(curve)


def test_errors():
    with pytest.raises(ValueError, match=r"alpha must lie in \[0, 1\].*got 1.5"):
        CatmullRom(WAYPOINTS, alpha=1.5)
    with pytest.raises(ValueError, match=r"alpha must lie in \[0, 1\]"):
        CatmullRom(WAYPOINTS, alpha=math.nan)
    with pytest.raises(TypeError, match="alpha must be a real number"):
        CatmullRom(WAYPOINTS, alpha="centripetal")
    with pytest.raises(TypeError, match="closed must be a bool"):
        CatmullRom(WAYPOINTS, closed=1)
    with pytest.raises(ValueError, match=r"at least 3 points.*closed"):
        CatmullRom(WAYPOINTS[:2], closed=True)
    with pytest.raises(ValueError, match=r"at least 2 points"):
        CatmullRom(WAYPOINTS[:1])
    with pytest.raises(TypeError, match="points must be a floating-point tensor"):
        CatmullRom(WAYPOINTS.long())


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("closed", [False, True])
def test_gradcheck_points(alpha, closed):
    t = torch.tensor([0.0, 0.13, 0.5, 0.77, 1.0], dtype=F64)

    def f(points):
        pos, vel = CatmullRom(points, alpha=alpha, closed=closed).derivatives(t, 1)
        return pos, vel

    pts = WAYPOINTS[:4].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(f, (pts,))
