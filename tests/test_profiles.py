"""Speed profiles and timelines against closed forms, SciPy and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import quad
from scipy.interpolate import PchipInterpolator

from torcharc import (
    Checkpoints,
    ConstantSpeed,
    Ease,
    FixedDuration,
    PiecewiseLinearSpeed,
    SpeedFunction,
    Timeline,
    Trapezoid,
)
from torcharc.motion import wrap_distance

F64 = torch.float64


def grid(T: float, n: int = 401) -> torch.Tensor:
    return torch.linspace(0.0, T, n, dtype=F64)


def assert_speed_is_derivative(profile, T: float, rtol: float = 1e-6) -> None:
    """Central differences of ``distance`` match ``speed`` (independent of its formula)."""
    tau = torch.linspace(0.01 * T, 0.99 * T, 97, dtype=F64)
    h = 1e-6 * T
    fd = (profile.distance(tau + h) - profile.distance(tau - h)) / (2 * h)
    v = profile.speed(tau)
    scale = v.abs().max().clamp(min=1.0)
    assert torch.allclose(fd, v, atol=rtol * scale * 10, rtol=1e-4)


# ---------------------------------------------------------------------------- constant
def test_constant_speed_closed_form():
    p = ConstantSpeed(torch.tensor([2.0, 4.0], dtype=F64), length=torch.tensor([10.0, 10.0],
                                                                              dtype=F64))
    assert torch.allclose(p.duration, torch.tensor([5.0, 2.5], dtype=F64))
    tau = torch.tensor([0.0, 1.0, 2.5, 7.0], dtype=F64)
    expected = torch.tensor([[0.0, 2.0, 5.0, 10.0], [0.0, 4.0, 10.0, 10.0]], dtype=F64)
    assert torch.allclose(p.distance(tau), expected)
    assert torch.allclose(p.speed(tau), torch.tensor([[2.0, 2, 2, 0], [4, 4, 4, 0]], dtype=F64))
    assert torch.allclose(p.total_distance, torch.tensor([10.0, 10.0], dtype=F64))


def test_fixed_duration_and_bind():
    p = FixedDuration(4.0)
    with pytest.raises(ValueError, match="has no length yet"):
        p.distance(torch.tensor([1.0]))
    bound = p.bind(torch.tensor([8.0, 2.0], dtype=F64))
    assert bound.dtype == F64
    assert torch.allclose(bound.duration, torch.tensor([4.0, 4.0], dtype=F64))
    assert torch.allclose(bound.speed(torch.tensor([1.0], dtype=F64)),
                          torch.tensor([[2.0], [0.5]], dtype=F64))
    assert bound.bind(100.0) is bound                        # a set length is kept


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_constant_speed_rejects_non_positive(bad):
    with pytest.raises(ValueError, match="speed must be > 0"):
        ConstantSpeed(bad)
    with pytest.raises(ValueError, match="duration must be > 0"):
        FixedDuration(bad)


def test_profile_rejects_nan_and_int_tensor():
    with pytest.raises(ValueError, match="must be finite"):
        ConstantSpeed(float("nan"))
    with pytest.raises(TypeError, match="floating-point"):
        ConstantSpeed(torch.tensor([1, 2]))
    with pytest.raises(ValueError, match="length must be >= 0"):
        ConstantSpeed(1.0, length=-1.0)


# ---------------------------------------------------------------------------- easing
EASE_FORMULAS = {
    ("smoothstep", "in-out"): lambda x: 3 * x**2 - 2 * x**3,
    ("smoothstep", "in"): lambda x: 2 * (3 * (x / 2) ** 2 - 2 * (x / 2) ** 3),
    ("smoothstep", "out"): lambda x: 2 * (3 * ((1 + x) / 2) ** 2 - 2 * ((1 + x) / 2) ** 3) - 1,
    ("cubic", "in-out"): lambda x: np.where(x < 0.5, 4 * x**3, 1 - (-2 * x + 2) ** 3 / 2),
    ("cubic", "in"): lambda x: x**3,
    ("cubic", "out"): lambda x: 1 - (1 - x) ** 3,
    ("sine", "in-out"): lambda x: -(np.cos(np.pi * x) - 1) / 2,
    ("sine", "in"): lambda x: 1 - np.cos(np.pi * x / 2),
    ("sine", "out"): lambda x: np.sin(np.pi * x / 2),
}


@pytest.mark.parametrize("kind,ease", sorted(EASE_FORMULAS))
def test_ease_matches_standard_formulas(kind, ease):
    T, L = 3.0, 7.0
    p = Ease(T, L, kind=kind, ease=ease)
    tau = grid(T, 61)
    expected = L * EASE_FORMULAS[(kind, ease)](tau.numpy() / T)
    assert np.allclose(p.distance(tau).numpy(), expected, atol=1e-12)
    assert float(p.distance(torch.tensor(0.0, dtype=F64))) == 0.0
    assert math.isclose(float(p.total_distance), L, rel_tol=1e-12)
    assert bool((torch.diff(p.distance(tau)) >= 0).all())
    assert_speed_is_derivative(p, T)


def test_ease_in_out_rests_at_both_ends():
    p = Ease(2.0, 5.0, kind="sine")
    v = p.speed(torch.tensor([0.0, 2.0], dtype=torch.float64))
    assert torch.allclose(v, torch.zeros(2, dtype=F64), atol=1e-12)


def test_ease_unknown_kind():
    with pytest.raises(ValueError, match="unknown kind 'bounce'"):
        Ease(1.0, kind="bounce")
    with pytest.raises(ValueError, match="unknown ease"):
        Ease(1.0, ease="sideways")


# ---------------------------------------------------------------------------- trapezoid
def test_trapezoid_accel_and_speed_closed_form():
    L, a, v = 10.0, 1.0, 2.0
    p = Trapezoid(L, a_max=a, v_max=v)
    assert math.isclose(float(p.duration), L / v + v / a, rel_tol=1e-12)   # 7
    tau = torch.tensor([1.0, 2.0, 4.0, 6.5], dtype=F64)
    # ramp 0..2 (s = τ²/2), cruise 2..5 at 2, ramp down 5..7 (s = L - (7-τ)²/2)
    expected = torch.tensor([0.5, 2.0, 6.0, 10.0 - 0.125], dtype=F64)
    assert torch.allclose(p.distance(tau), expected)
    assert math.isclose(float(p.total_distance), L, rel_tol=1e-12)
    assert_speed_is_derivative(p, float(p.duration))


def test_trapezoid_triangular_case():
    L, a = 1.0, 1.0                                        # v_max = 5 is never reached
    p = Trapezoid(L, a_max=a, v_max=5.0)
    assert math.isclose(float(p.peak_speed), math.sqrt(a * L), rel_tol=1e-12)
    assert math.isclose(float(p.duration), 2 * math.sqrt(L / a), rel_tol=1e-12)
    assert math.isclose(float(p.total_distance), L, rel_tol=1e-12)


def test_trapezoid_fit_speed_to_duration():
    L, a, T = 10.0, 1.0, 8.0
    p = Trapezoid(L, a_max=a, duration=T)
    v = float(p.peak_speed)
    # independent check: a profile with this cruise speed covers L = v (T - v/a)
    assert math.isclose(v * (T - v / a), L, rel_tol=1e-12)
    assert math.isclose(float(p.total_distance), L, rel_tol=1e-12)
    ft = Trapezoid(4.0, a_max=1.0, duration=4.0)           # a T² = 4L: triangular exactly
    assert math.isclose(float(ft.peak_speed), 2.0, rel_tol=1e-6)


def test_trapezoid_fit_acceleration():
    p = Trapezoid(10.0, v_max=2.0, duration=8.0)
    assert math.isclose(float(p.ramp_time), 8.0 - 10.0 / 2.0)
    assert math.isclose(float(p.acceleration), 2.0 / 3.0)
    assert math.isclose(float(p.total_distance), 10.0, rel_tol=1e-12)
    tri = Trapezoid(2.0, v_max=5.0, duration=2.0)           # L < vT/2: triangular
    assert math.isclose(float(tri.peak_speed), 2.0)
    assert math.isclose(float(tri.total_distance), 2.0, rel_tol=1e-6)


def test_trapezoid_batched_per_curve():
    L = torch.tensor([10.0, 1.0, 30.0], dtype=F64)
    p = Trapezoid(L, a_max=torch.tensor([1.0, 1.0, 2.0], dtype=F64), v_max=2.0)
    assert torch.allclose(p.total_distance, L)
    for i in range(3):
        single = Trapezoid(float(L[i]), a_max=float(p.a_max[i]), v_max=2.0)
        assert math.isclose(float(single.duration), float(p.duration[i]), rel_tol=1e-6)


def test_trapezoid_errors():
    with pytest.raises(ValueError, match="exactly two of a_max, v_max, duration"):
        Trapezoid(1.0, a_max=1.0)
    with pytest.raises(ValueError, match="exactly two"):
        Trapezoid(1.0, a_max=1.0, v_max=1.0, duration=1.0)
    with pytest.raises(ValueError, match="duration is too short"):
        Trapezoid(10.0, a_max=1.0, duration=2.0)
    with pytest.raises(ValueError, match="duration is too short"):
        Trapezoid(10.0, v_max=1.0, duration=5.0)
    with pytest.raises(ValueError, match="a_max must be > 0"):
        Trapezoid(1.0, a_max=0.0, v_max=1.0)


def test_trapezoid_gradcheck():
    a = torch.tensor(1.3, dtype=F64, requires_grad=True)
    v = torch.tensor(2.1, dtype=F64, requires_grad=True)
    tau = torch.tensor([0.5, 3.0, 6.0], dtype=F64)
    assert torch.autograd.gradcheck(
        lambda a, v: Trapezoid(10.0, a_max=a, v_max=v).distance(tau), (a, v))


# ---------------------------------------------------------------------------- speed keys
def test_piecewise_linear_speed_exact_integral():
    times = np.array([0.0, 1.0, 2.5, 4.0])
    speeds = np.array([0.0, 3.0, 1.0, 2.0])
    p = PiecewiseLinearSpeed(torch.tensor(times), torch.tensor(speeds))
    tau = np.array([0.3, 1.0, 2.0, 3.9, 4.0, 5.0])
    ref = [quad(lambda x: np.interp(x, times, speeds), 0, min(x, 4.0), points=times[1:-1],
                limit=200)[0] for x in tau]
    assert np.allclose(p.distance(torch.tensor(tau)).numpy(), ref, atol=1e-12)
    assert np.allclose(p.speed(torch.tensor(tau[:4])).numpy(), np.interp(tau[:4], times, speeds))
    assert math.isclose(float(p.total_distance), np.trapezoid(speeds, times), rel_tol=1e-12)
    assert float(p.duration) == 4.0


def test_piecewise_linear_speed_batched_keys():
    times = torch.tensor([[0.0, 1.0, 2.0], [0.0, 2.0, 3.0]], dtype=F64)
    speeds = torch.tensor([[1.0, 1.0, 1.0], [0.0, 2.0, 0.0]], dtype=F64)
    p = PiecewiseLinearSpeed(times, speeds)
    assert p.batch_shape == (2,)
    out = p.distance(torch.tensor([1.0, 2.0], dtype=F64))
    assert torch.allclose(out, torch.tensor([[1.0, 2.0], [0.5, 2.0]], dtype=F64))


def test_piecewise_linear_errors():
    with pytest.raises(ValueError, match="strictly increasing"):
        PiecewiseLinearSpeed([0.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="same number of keys"):
        PiecewiseLinearSpeed([0.0, 1.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="at least 2 keys"):
        PiecewiseLinearSpeed([0.0], [1.0])
    with pytest.raises(ValueError, match="speeds must be >= 0"):
        PiecewiseLinearSpeed([0.0, 1.0], [1.0, -1.0])
    with pytest.raises(ValueError, match="start at a time >= 0"):
        PiecewiseLinearSpeed([-1.0, 1.0], [1.0, 1.0])


# ---------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("times,dist", [
    ([0.0, 4.0, 12.0], [0.0, 10.0, 40.0]),
    ([0.0, 1.0, 2.0, 5.0, 6.0], [0.0, 5.0, 5.0, 9.0, 30.0]),
    ([0.0, 3.0], [0.0, 6.0]),
])
def test_checkpoints_match_scipy_pchip(times, dist):
    p = Checkpoints(torch.tensor(times, dtype=F64), torch.tensor(dist, dtype=F64))
    ref = PchipInterpolator(times, dist)
    tau = np.linspace(times[0], times[-1], 301)
    assert np.allclose(p.distance(torch.tensor(tau)).numpy(), ref(tau), atol=1e-10)
    inner = tau[1:-1]
    assert np.allclose(p.speed(torch.tensor(inner)).numpy(), ref(inner, 1), atol=1e-9)
    assert np.allclose(p.distance(torch.tensor(times, dtype=F64)).numpy(), dist)
    assert bool((torch.diff(p.distance(torch.tensor(tau))) >= -1e-12).all())


def test_checkpoints_at_rest_ends():
    p = Checkpoints([0.0, 5.0, 10.0], [0.0, 20.0, 40.0], ends="rest")
    v = p.speed(torch.tensor([0.0, 10.0]))
    assert torch.allclose(v, torch.zeros(2), atol=1e-6)
    assert torch.allclose(p.distance(torch.tensor([5.0])), torch.tensor([20.0]))
    s = p.distance(torch.linspace(0, 10, 201))
    assert bool((torch.diff(s) >= 0).all())


def test_checkpoints_errors():
    with pytest.raises(ValueError, match="non-decreasing"):
        Checkpoints([0.0, 1.0, 2.0], [0.0, 5.0, 4.0])
    with pytest.raises(ValueError, match="unknown ends"):
        Checkpoints([0.0, 1.0], [0.0, 1.0], ends="free")


# ---------------------------------------------------------------------------- speed function
def test_speed_function_ode_matches_closed_form():
    p = SpeedFunction(lambda tau: 1.0 + torch.sin(tau), torch.tensor(6.0, dtype=F64),
                      rtol=1e-10, atol=1e-12)
    tau = torch.tensor([5.0, 0.5, 2.0, 2.0, 0.0, 7.0], dtype=F64)  # unsorted, repeated, past T
    exact = lambda x: x - torch.cos(x) + 1.0                        # noqa: E731
    assert torch.allclose(p.distance(tau), exact(tau.clamp(max=6.0)), atol=1e-8)
    assert torch.allclose(p.speed(tau[:4]), 1.0 + torch.sin(tau[:4]))


def test_speed_function_batched_and_antiderivative():
    rates = torch.tensor([1.0, 2.0, 3.0], dtype=F64)
    fn = lambda tau: rates[:, None] * tau                           # noqa: E731
    S = lambda tau: 0.5 * rates[:, None] * tau**2                   # noqa: E731
    tau = torch.tensor([[0.5, 1.0], [1.0, 2.0], [0.0, 1.5]], dtype=F64)
    exact = 0.5 * rates[:, None] * tau**2
    ode = SpeedFunction(fn, 2.0, rtol=1e-10, atol=1e-12)
    closed = SpeedFunction(fn, 2.0, antiderivative=S)
    assert ode.batch_shape == (3,)
    assert torch.allclose(ode.distance(tau), exact, atol=1e-9)
    assert torch.allclose(closed.distance(tau), exact, atol=1e-14)


def test_speed_function_gradient_through_solver():
    a = torch.tensor(1.5, dtype=F64, requires_grad=True)
    p = SpeedFunction(lambda tau: a * tau, 3.0, rtol=1e-10, atol=1e-12)
    s = p.distance(torch.tensor([2.0], dtype=F64))
    s.sum().backward()
    assert math.isclose(float(a.grad), 2.0, rel_tol=1e-6)       # d/da (a τ²/2) at τ = 2


def test_speed_function_errors():
    with pytest.raises(TypeError, match="fn must be callable"):
        SpeedFunction(3.0, 1.0)
    with pytest.raises(ValueError, match="fn must return a tensor of shape"):
        SpeedFunction(lambda tau: torch.ones(5), 1.0)


# ---------------------------------------------------------------------------- timeline
def test_timeline_modes():
    p = ConstantSpeed(1.0, length=2.0)                       # T = 2
    tau = torch.tensor([0.0, 1.0, 2.0, 3.0, 4.5, 5.0])
    once = Timeline(p, mode="once")
    assert torch.allclose(once.distance(tau), torch.tensor([0.0, 1.0, 2.0, 2.0, 2.0, 2.0]))
    loop = Timeline(p, mode="loop")
    assert torch.allclose(loop.distance(tau), torch.tensor([0.0, 1.0, 0.0, 1.0, 0.5, 1.0]))
    assert torch.allclose(loop.unwrapped_distance(tau), tau)
    pong = Timeline(p, mode="ping-pong")
    assert torch.allclose(pong.distance(tau), torch.tensor([0.0, 1.0, 2.0, 1.0, 0.5, 1.0]))
    assert torch.allclose(pong.speed(tau[1:]), torch.tensor([1.0, 1.0, -1.0, 1.0, 1.0]))


def test_timeline_frame_counts():
    p = ConstantSpeed(1.0, length=2.0)
    assert Timeline(p, fps=30).frame_count() == 61              # both ends
    assert Timeline(p, mode="loop", fps=30).frame_count() == 60
    assert Timeline(p, mode="ping-pong", fps=30).frame_count() == 120
    tau = Timeline(p, fps=4).frame_times()
    assert torch.allclose(tau, torch.arange(9) / 4.0)
    assert Timeline(p, fps=4).frame_times(3).shape == (3,)


def test_timeline_errors():
    p = ConstantSpeed(1.0, length=1.0)
    with pytest.raises(ValueError, match="unknown mode 'bounce'"):
        Timeline(p, mode="bounce")
    with pytest.raises(ValueError, match="fps must be a finite number > 0"):
        Timeline(p, fps=0.0)
    with pytest.raises(TypeError, match="profile must be a SpeedProfile"):
        Timeline(lambda t: t)


def test_wrap_distance():
    s = torch.tensor([[0.0, 3.0, 10.0, 13.0, -1.0]])
    L = torch.tensor([10.0])
    assert torch.allclose(wrap_distance(s, L, True), torch.tensor([[0.0, 3.0, 10.0, 3.0, 9.0]]))
    assert torch.allclose(wrap_distance(s, L, False), torch.tensor([[0.0, 3.0, 10.0, 10.0, 0.0]]))


def test_float32_and_dtype_follow_parameters():
    p = Ease(torch.tensor(2.0), torch.tensor(3.0))
    assert p.distance(torch.tensor([1.0])).dtype == torch.float32
    p64 = p.to(torch.float64)
    assert p64.distance(torch.tensor([1.0], dtype=F64)).dtype == F64
    mixed = ConstantSpeed(1.0, length=torch.tensor(2.0, dtype=F64))
    assert mixed.dtype == F64
