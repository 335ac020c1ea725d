"""Bezier and BezierSpline against explicit Bernstein sums and autograd derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torcharc import Bezier, BezierSpline

F64 = torch.float64


def bernstein_sum(ctrl: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``Σ_i C(d, i) t^i (1 - t)^(d - i) P_i`` written out term by term, ``(N, D)``."""
    d = ctrl.shape[0] - 1
    t = t[:, None]
    return sum(math.comb(d, i) * t**i * (1 - t) ** (d - i) * ctrl[i] for i in range(d + 1))


def bernstein_sum_torch(ctrl: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    d = ctrl.shape[0] - 1
    t = t[:, None]
    return sum(math.comb(d, i) * t**i * (1 - t) ** (d - i) * ctrl[i] for i in range(d + 1))


def autograd_derivatives(ctrl: torch.Tensor, t: torch.Tensor, order: int) -> list[torch.Tensor]:
    """Derivatives of the explicit sum by reverse-mode autograd (each P(t_j) depends on t_j)."""
    t = t.clone().requires_grad_(True)
    out = [bernstein_sum_torch(ctrl, t)]
    for _ in range(order):
        prev = out[-1]
        if not prev.requires_grad:          # a constant: every further derivative is 0
            out.append(torch.zeros_like(prev))
            continue
        cols = [torch.autograd.grad(prev[:, j].sum(), t, create_graph=True)[0]
                for j in range(prev.shape[1])]
        out.append(torch.stack(cols, dim=-1))
    return [o.detach() for o in out]


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-300))


def random_ctrl(n: int, dim: int = 3, *, seed: int = 0, batch=()) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*batch, n, dim, generator=g, dtype=F64)


# ---------------------------------------------------------------------------- single Bezier
@pytest.mark.parametrize("degree", range(1, 10))
def test_position_matches_bernstein_sum(degree):
    ctrl = random_ctrl(degree + 1, seed=degree)
    t = np.linspace(0.0, 1.0, 33)
    got = Bezier(ctrl)(torch.from_numpy(t))
    want = bernstein_sum(ctrl.numpy(), t)
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("degree", [1, 2, 3, 5, 9])
def test_position_float32(degree, tolerances):
    ctrl = random_ctrl(degree + 1, seed=degree)
    t = np.linspace(0.0, 1.0, 17)
    got = Bezier(ctrl.float())(torch.from_numpy(t).float())
    assert got.dtype == torch.float32
    want = torch.from_numpy(bernstein_sum(ctrl.numpy(), t))
    torch.testing.assert_close(got.double(), want, rtol=0, atol=1e-5 * want.abs().max().item())


@pytest.mark.parametrize("degree", range(1, 10))
def test_derivatives_match_autograd(degree):
    ctrl = random_ctrl(degree + 1, seed=10 + degree)
    t = torch.linspace(0.0, 1.0, 21, dtype=F64)
    got = Bezier(ctrl).derivatives(t, 3)
    want = autograd_derivatives(ctrl, t, 3)
    for k in range(4):
        if k > degree:
            assert torch.count_nonzero(got[k]) == 0
        else:
            assert rel_err(got[k], want[k]) <= 1e-9, (degree, k)


def test_velocity_acceleration_match_finite_differences():
    ctrl = random_ctrl(6, seed=3)
    curve = Bezier(ctrl)
    t = torch.linspace(0.1, 0.9, 9, dtype=F64)
    h = 1e-5
    p = lambda s: bernstein_sum_torch(ctrl, s)  # noqa: E731
    fd_v = (p(t + h) - p(t - h)) / (2 * h)
    fd_a = (p(t + h) - 2 * p(t) + p(t - h)) / h**2
    assert rel_err(curve.velocity(t), fd_v) <= 1e-8
    assert rel_err(curve.acceleration(t), fd_a) <= 1e-5


def test_end_derivatives_are_forward_differences():
    ctrl = random_ctrl(5, seed=4)
    d = 4
    out = Bezier(ctrl).derivatives(torch.tensor([0.0, 1.0], dtype=F64), 3)
    torch.testing.assert_close(out[0][0], ctrl[0])
    torch.testing.assert_close(out[0][1], ctrl[-1])
    torch.testing.assert_close(out[1][0], d * (ctrl[1] - ctrl[0]))
    torch.testing.assert_close(out[1][1], d * (ctrl[-1] - ctrl[-2]))
    torch.testing.assert_close(out[2][0], d * (d - 1) * (ctrl[2] - 2 * ctrl[1] + ctrl[0]))
    torch.testing.assert_close(out[3][0], d * (d - 1) * (d - 2)
                               * (ctrl[3] - 3 * ctrl[2] + 3 * ctrl[1] - ctrl[0]))


@settings(max_examples=15, deadline=None)
@given(degree=st.integers(1, 7), dim=st.integers(1, 4), batch=st.integers(1, 3),
       seed=st.integers(0, 2**31 - 1))
def test_batched_bezier_matches_explicit_sum(degree, dim, batch, seed):
    ctrl = random_ctrl(degree + 1, dim, seed=seed, batch=(batch,))
    g = torch.Generator().manual_seed(seed + 1)
    t = torch.rand(batch, 7, generator=g, dtype=F64)
    out = Bezier(ctrl).derivatives(t, 2)
    for b in range(batch):
        want = autograd_derivatives(ctrl[b], t[b], 2)
        for k in range(3):
            assert rel_err(out[k][b], want[k]) <= 1e-9


def test_degree_property_and_too_few_points():
    assert Bezier(torch.zeros(4, 2)).degree == 3
    with pytest.raises(ValueError, match=r"at least 2 points.*\(n = 1\)"):
        Bezier(torch.zeros(1, 2))


# ---------------------------------------------------------------------------- BezierSpline
def spline_reference(ctrl: np.ndarray, degree: int, t: np.ndarray) -> np.ndarray:
    """Evaluate segment ``min(floor(t·m), m - 1)`` at ``u = t·m - k`` with an explicit sum."""
    m = (ctrl.shape[0] - 1) // degree
    out = []
    for tj in t:
        k = min(int(math.floor(tj * m)), m - 1)
        u = tj * m - k
        out.append(bernstein_sum(ctrl[degree * k: degree * (k + 1) + 1], np.array([u]))[0])
    return np.stack(out)


@pytest.mark.parametrize("degree", [1, 2, 3, 5])
def test_spline_segment_mapping(degree):
    m = 4
    ctrl = random_ctrl(degree * m + 1, 2, seed=degree)
    curve = BezierSpline(ctrl, degree=degree)
    assert curve.num_segments == m and curve.degree == degree
    t = np.concatenate([np.linspace(0.0, 1.0, 41), np.arange(m + 1) / m])
    got = curve(torch.from_numpy(t)).numpy()
    np.testing.assert_allclose(got, spline_reference(ctrl.numpy(), degree, t), rtol=0,
                               atol=1e-12)
    # t = 1 belongs to the last segment and lands on the last control point.
    torch.testing.assert_close(curve(1.0), ctrl[-1])
    # Joints k/m land on the shared control points.
    joints = curve(torch.arange(m + 1, dtype=F64) / m)
    torch.testing.assert_close(joints, ctrl[::degree])
    torch.testing.assert_close(curve.breakpoints, torch.linspace(0, 1, m + 1, dtype=F64))


@pytest.mark.parametrize("dtype", [torch.float32, F64])
@pytest.mark.parametrize("m", [1, 3, 7, 12, 47])
def test_segment_location_is_the_same_searched_or_floored(m, dtype):
    """A few queries find their segment by a search among the joints, many by the rounding-
    corrected floor: the same segment and local parameter, bitwise, at the joints, one unit
    in the last place past them and between (a curve's points do not depend on how many
    points a call asks for). Segment k holds k/m <= t < (k+1)/m, t = 1 the last."""
    from torcharc.curves.bezier import locate_segments

    joints = torch.arange(m + 1, dtype=dtype) / m
    g = torch.Generator().manual_seed(m)
    t = torch.cat([joints, torch.nextafter(joints, torch.full_like(joints, 2.0)),
                   torch.nextafter(joints, torch.full_like(joints, -1.0)),
                   torch.rand(2000, generator=g, dtype=dtype)]).clamp(0, 1)
    few = locate_segments(t, m)
    many = locate_segments(t.repeat(4), m)                  # over the search's query count
    assert torch.equal(few[0], many[0][: t.numel()]) and torch.equal(few[1], many[1][: t.numel()])
    index, u = few
    want = torch.searchsorted(joints.double(), t.double(), right=True).clamp_max(m) - 1
    assert torch.equal(index, want.clamp_max(m - 1))
    assert bool(((u >= 0) & (u <= 1)).all())
    assert bool((u[: m + 1][:-1] == 0).all())                # a joint starts its segment


@pytest.mark.parametrize("dtype", [torch.float32, F64])
@pytest.mark.parametrize("degree", [0, 1, 4, 7, 12, 20])
def test_bernstein_basis_against_exact_values(degree, dtype):
    """The Bernstein basis (products of powers) against 40-digit values: within a few
    roundings of each basis function's own size (and of 1 in all), at the ends, next to
    them and between, with a gradient that gradcheck accepts."""
    import mpmath

    from torcharc._math import bernstein_basis

    mpmath.mp.dps = 40
    g = torch.Generator().manual_seed(degree)
    t = torch.cat([torch.tensor([0.0, 1.0, 0.5, 1e-7, 1 - 2.0 ** -20], dtype=dtype),
                   torch.rand(40, generator=g, dtype=dtype)])
    got = bernstein_basis(t, degree).double()
    want = torch.tensor([[float(mpmath.binomial(degree, i) * mpmath.mpf(x) ** i
                                * (1 - mpmath.mpf(x)) ** (degree - i))
                          for i in range(degree + 1)] for x in t.tolist()], dtype=F64)
    eps = torch.finfo(dtype).eps
    bound = (degree + 3) * eps * want.abs() + torch.finfo(dtype).tiny / eps
    assert bool(((got - want).abs() <= bound).all())
    np.testing.assert_allclose(got.sum(-1).numpy(), 1.0, rtol=0, atol=(degree + 3) * eps)
    if dtype == F64 and degree:
        x = t[:8].clone().requires_grad_(True)
        assert torch.autograd.gradcheck(lambda y: bernstein_basis(y, degree), (x,))


def test_spline_segment_control_points():
    ctrl = random_ctrl(7, 3, seed=1, batch=(2,)).requires_grad_(True)
    segs = BezierSpline(ctrl).segment_control_points()
    assert segs.shape == (2, 2, 4, 3)
    torch.testing.assert_close(segs[:, 0], ctrl[:, 0:4])
    torch.testing.assert_close(segs[:, 1], ctrl[:, 3:7])
    segs.sum().backward()
    # The shared joint point appears in both segments.
    torch.testing.assert_close(ctrl.grad[:, 3], torch.full((2, 3), 2.0, dtype=F64))


def test_spline_is_c0_at_joints():
    m = 5
    curve = BezierSpline(random_ctrl(3 * m + 1, 2, seed=7))
    knots = torch.arange(1, m, dtype=F64) / m
    h = 1e-10
    left, right = curve(knots - h), curve(knots + h)
    torch.testing.assert_close(left, right, rtol=0, atol=1e-8)


def test_spline_collinear_symmetric_controls_are_c1():
    m = 4
    ctrl = random_ctrl(3 * m + 1, 2, seed=8)
    # Mirror the handle before each joint through the joint: C_{3k+1} = 2 C_{3k} - C_{3k-1}.
    for k in range(1, m):
        ctrl[3 * k + 1] = 2 * ctrl[3 * k] - ctrl[3 * k - 1]
    knots = torch.arange(1, m, dtype=F64) / m
    h = 1e-9
    curve = BezierSpline(ctrl)
    v_left, v_right = curve.velocity(knots - h), curve.velocity(knots)
    scale = v_right.abs().max()
    torch.testing.assert_close(v_left, v_right, rtol=0, atol=1e-6 * scale)
    # Exact one-sided values: 3m (C_3k - C_3k-1) on both sides.
    torch.testing.assert_close(v_right, 3 * m * (ctrl[3:-1:3] - ctrl[2:-2:3]))
    # Without the mirroring the velocity jumps: the check above is sensitive.
    rough = BezierSpline(random_ctrl(3 * m + 1, 2, seed=8))
    assert (rough.velocity(knots - h) - rough.velocity(knots)).abs().max() > 1e-2


def test_spline_batched_t():
    ctrl = random_ctrl(10, 2, seed=2, batch=(3,))
    curve = BezierSpline(ctrl)
    t = torch.rand(4, 3, 6, dtype=F64, generator=torch.Generator().manual_seed(0))
    out = curve.derivatives(t, 3)
    for b in range(3):
        single = BezierSpline(ctrl[b])
        for k, ref in enumerate(single.derivatives(t[:, b], 3)):
            torch.testing.assert_close(out[k][:, b], ref)


def test_spline_errors():
    with pytest.raises(ValueError, match=r"degree·m \+ 1.*n = 6"):
        BezierSpline(torch.zeros(6, 2))
    with pytest.raises(ValueError, match=r"at least 4 points"):
        BezierSpline(torch.zeros(3, 2))
    with pytest.raises(TypeError, match="degree must be an int"):
        BezierSpline(torch.zeros(4, 2), degree=3.0)
    with pytest.raises(ValueError, match="degree must be >= 1"):
        BezierSpline(torch.zeros(4, 2), degree=0)


def test_gradcheck_control_points_and_t():
    ctrl = random_ctrl(5, 2, seed=6).requires_grad_(True)
    t = torch.tensor([0.05, 0.2, 0.7, 0.95], dtype=F64, requires_grad=True)  # inside (0, 1)
    assert torch.autograd.gradcheck(lambda c, s: Bezier(c).derivatives(s, 2), (ctrl, t))
    spline = random_ctrl(7, 2, seed=7).requires_grad_(True)
    s = torch.tensor([0.1, 0.4, 0.6, 0.9], dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda c, u: BezierSpline(c).derivatives(u, 2), (spline, s))
