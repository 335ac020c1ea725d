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


# ---------------------------------------------------------------------------- modules
def _profiles(dtype=F64) -> dict:
    """One profile of each kind, built from tensors of ``dtype``."""
    t = lambda *x: torch.tensor(x if len(x) > 1 else x[0], dtype=dtype)  # noqa: E731
    rates = t(1.0, 2.0)
    return {
        "constant": ConstantSpeed(t(2.0, 4.0), length=t(10.0)),
        "fixed": FixedDuration(t(4.0), length=t(8.0, 2.0)),
        "ease": Ease(t(3.0), t(7.0), kind="sine", ease="in"),
        "trapezoid": Trapezoid(t(10.0), a_max=t(1.0), v_max=t(2.0)),
        "speed-keys": PiecewiseLinearSpeed(t(0.0, 1.0, 2.5), t(0.0, 3.0, 1.0)),
        "checkpoints": Checkpoints(t(0.0, 4.0, 12.0), t(0.0, 10.0, 40.0), ends="rest"),
        "function": SpeedFunction(lambda tau: rates[:, None] * (1.0 + tau), t(2.0),
                                  rtol=1e-6),
    }


def test_speed_profile_is_an_abstract_module():
    from torcharc import SpeedProfile
    from torcharc.motion.profiles.base import DurationProfile, LengthProfile

    with pytest.raises(TypeError, match="abstract"):
        SpeedProfile()
    with pytest.raises(TypeError, match="abstract"):
        LengthProfile()
    with pytest.raises(TypeError, match="abstract"):
        DurationProfile(1.0, None)

    class NoSpeed(SpeedProfile):
        duration = torch.tensor(1.0)

        def _distance(self, tau):
            return tau

    with pytest.raises(TypeError, match="abstract.*_speed"):
        NoSpeed()
    assert all(isinstance(p, torch.nn.Module) for p in _profiles().values())


@pytest.mark.parametrize("name", list(_profiles()))
def test_to_float32_moves_buffers_and_results_keep_the_dtype(name):
    p = _profiles()[name]
    tau64 = torch.tensor([0.5, 1.5, 2.0], dtype=F64)
    before = p.distance(tau64)
    assert p.to(torch.float32) is p                          # torch's in-place .to()
    assert p.dtype == torch.float32 and not p.dtype_free
    assert {b.dtype for b in p.buffers()} == {torch.float32}
    for tau in ([0.5, 1.5, 2.0], torch.tensor([0.5, 1.5, 2.0]), 1.5):
        assert p.distance(tau).dtype == torch.float32
        assert p.speed(tau).dtype == torch.float32
        assert p(tau).dtype == torch.float32
    assert p.duration.dtype == torch.float32
    assert Timeline(p, fps=10).frame_times(4).dtype == torch.float32
    torch.testing.assert_close(p.distance(tau64.float()), before.float(), rtol=1e-5, atol=1e-5)
    # a float64 tau promotes the result, as torch's own type promotion would
    assert p.distance(tau64).dtype == F64
    assert p.double().dtype == F64 and p.distance([1.0]).dtype == F64


@pytest.mark.parametrize("name", list(_profiles()))
def test_state_dict_round_trips(name):
    source = _profiles()[name]
    state = source.state_dict()
    assert set(state) == {n for n, b in source.named_buffers()}
    target = _profiles()[name]
    with torch.no_grad():                                   # a different profile of the kind
        next(target.buffers()).mul_(1.5)
    tau = torch.tensor([0.3, 1.0, 2.2], dtype=F64)
    assert not torch.allclose(target.distance(tau), source.distance(tau))
    target.load_state_dict(state)
    torch.testing.assert_close(target.distance(tau), source.distance(tau))
    torch.testing.assert_close(target.speed(tau), source.speed(tau))
    assert set(ConstantSpeed(2.0).state_dict()) == {"v"}     # no length yet: no entry


def test_numbers_stay_exact_until_a_dtype_is_chosen():
    p = ConstantSpeed(0.1, length=1.0)
    assert p.dtype_free and p.dtype == torch.get_default_dtype()
    tau = torch.tensor([1.0, 3.0], dtype=F64)
    assert torch.equal(p.distance(tau), torch.tensor(0.1, dtype=F64) * tau)     # exact 0.1
    assert p.distance(tau.float()).dtype == torch.float32
    assert p.distance([1.0]).dtype == torch.get_default_dtype()
    assert p.dtype_free                                      # evaluation leaves it as it is
    exact = ConstantSpeed(0.1, length=1.0).double()
    assert float(exact.v) == 0.1 and exact.distance([1.0]).dtype == F64
    assert ConstantSpeed(0.1).float().dtype == torch.float32
    moved = ConstantSpeed(0.1).to("cpu")                     # a device alone: the default dtype
    assert moved.dtype == torch.get_default_dtype() and not moved.dtype_free
    mixed = ConstantSpeed(0.1, length=torch.tensor(2.0, dtype=torch.float32))
    assert mixed.v.dtype == torch.float32 and not mixed.dtype_free
    arrays = PiecewiseLinearSpeed(np.array([0.0, 1.0]), np.array([1.0, 3.0]))  # like numbers
    assert arrays.dtype_free and arrays.distance(torch.tensor([1.0])).dtype == torch.float32


def test_bind_returns_a_new_profile_and_leaves_self_alone():
    p = FixedDuration(4.0)
    bound = p.bind(torch.tensor([8.0, 2.0], dtype=F64))
    assert bound is not p and p.length is None and p.dtype_free
    assert bound.length.dtype == F64 and bound.T.dtype == F64
    keys = Checkpoints(torch.tensor([0.0, 2.0]), torch.tensor([0.0, 1.0]))   # float32
    cast = keys.bind(torch.tensor(5.0, dtype=F64))
    assert cast.dtype == F64 and keys.dtype == torch.float32
    assert keys.bind(5.0) is keys
    with pytest.raises(TypeError, match="length must be a floating-point tensor"):
        FixedDuration(1.0).bind(torch.tensor(3))


def test_animate_leaves_the_profile_as_it_is():
    from torcharc import CatmullRom, animate

    curve = CatmullRom(torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]], dtype=F64))
    profile = Ease(2.0)
    anim = animate(curve, profile, fps=5, size=64)
    assert profile.length is None and profile.dtype_free
    assert anim.s.dtype == F64
    keys = Checkpoints(torch.tensor([0.0, 2.0]), torch.tensor([0.0, 1.0]))
    animate(curve, keys, fps=5, size=64)
    assert keys.dtype == torch.float32


def test_gradients_flow_through_to():
    v = torch.tensor(2.0, dtype=F64, requires_grad=True)
    p = ConstantSpeed(v, length=10.0).to(torch.float32)
    p.distance(torch.tensor([1.5])).sum().backward()
    assert math.isclose(float(v.grad), 1.5, rel_tol=1e-6)


def test_repr_names_the_kind():
    assert "Ease(kind='smoothstep', ease='in-out', length=None)" == repr(Ease(1.0))
    assert "batch_shape=(2,)" in repr(_profiles()["constant"])


# ---------------------------------------------------------------------------- ODE config
@pytest.mark.parametrize("dtype", [F64, torch.float32])
def test_speed_function_closed_form_through_the_ode_method(dtype):
    from torcharc import methods

    # many times: each is the end of a solve, not a point of the dense output between steps
    tau = torch.cat([torch.tensor([0.0, 0.25, 1.0, 1.7, 3.0], dtype=dtype),
                     torch.linspace(0.0, 3.0, 201, dtype=dtype)])
    exact = lambda x: x + 0.5 * x * x                                  # noqa: E731  v = 1 + τ
    default = SpeedFunction(lambda t: 1.0 + t, torch.tensor(3.0, dtype=dtype))
    tol = 1e-10 if dtype == F64 else 1e-6
    torch.testing.assert_close(default.distance(tau), exact(tau), rtol=tol, atol=tol)
    config = SpeedFunction(lambda t: 1.0 + t, 3.0, method=methods.ODE(solver="dopri5",
                                                                     rtol=1e-9, atol=1e-12))
    assert config.method.solver == "dopri5"
    torch.testing.assert_close(config.distance(tau), exact(tau), rtol=tol, atol=tol)
    assert config.distance(tau).dtype == dtype
    fixed = SpeedFunction(lambda t: 1.0 + t, 3.0, solver="rk4",
                          solver_options={"step_size": 0.25})     # exact on its steps
    on_steps = torch.tensor([0.25, 1.0, 1.75, 3.0], dtype=dtype)
    torch.testing.assert_close(fixed.distance(on_steps), exact(on_steps), rtol=tol, atol=tol)


def test_speed_function_adjoint_with_a_module():
    class Rate(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.a = torch.nn.Parameter(torch.tensor(1.5, dtype=F64))

        def forward(self, tau):
            return self.a * (1.0 + tau)

    rate = Rate()
    p = SpeedFunction(rate, 2.0, adjoint=True, rtol=1e-10, atol=1e-12)
    s = p.distance(torch.tensor([2.0], dtype=F64))              # a (τ + τ²/2) = 4a
    assert math.isclose(float(s.detach()), 6.0, rel_tol=1e-9)
    s.sum().backward()
    assert math.isclose(float(rate.a.grad), 4.0, rel_tol=1e-6)
    assert list(p.state_dict()) == ["T"]                        # fn is not a submodule


def test_speed_function_options_that_do_not_apply():
    from torcharc import methods

    fn = lambda t: 1.0 + t                                          # noqa: E731
    with pytest.raises(ValueError, match=r"method='dopri5' is a torchdiffeq solver.*solver="):
        SpeedFunction(fn, 1.0, method="dopri5")
    with pytest.raises(ValueError, match=r"\['grid'\] of method 'ode' apply to inversion only"):
        SpeedFunction(fn, 1.0, grid="shared")
    with pytest.raises(ValueError, match=r"speed_floor.*inversion only"):
        SpeedFunction(fn, 1.0, method=methods.ODE(speed_floor=1e-3))
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['tol'\]"):
        SpeedFunction(fn, 1.0, tol=1e-3)
    with pytest.raises(ValueError, match="rtol must be a positive finite number"):
        SpeedFunction(fn, 1.0, rtol=-1.0)
    with pytest.raises(ValueError, match="unknown solver 'magic'"):
        SpeedFunction(fn, 1.0, solver="magic")
    with pytest.raises(TypeError, match="method must be one of \\['ode'\\]"):
        SpeedFunction(fn, 1.0, method=methods.Table())
    with pytest.raises(ValueError, match="unknown method 'table'"):
        SpeedFunction(fn, 1.0, method="table")
    with pytest.raises(ValueError, match=r"\['rtol'\] do not apply with antiderivative="):
        SpeedFunction(fn, 1.0, antiderivative=lambda t: t + 0.5 * t * t, rtol=1e-9)
    with pytest.raises(ValueError, match=r"\['method'\] do not apply with antiderivative="):
        SpeedFunction(fn, 1.0, antiderivative=lambda t: t, method=methods.ODE())
    with pytest.raises(ValueError, match="adjoint=True needs fn to be an nn.Module"):
        SpeedFunction(fn, 1.0, adjoint=True)
    with pytest.raises(ValueError, match="backend='torcharc' does not apply to SpeedFunction"):
        SpeedFunction(fn, 1.0, backend="torcharc")


def test_speed_function_step_budget():
    p = SpeedFunction(lambda t: 1.0 + torch.sin(40.0 * t), torch.tensor(5.0, dtype=F64),
                      max_steps=5)
    with pytest.raises(RuntimeError, match="max_steps=5"):
        p.distance(torch.tensor([4.0], dtype=F64))


def test_speed_function_is_accurate_at_every_requested_time():
    # s = τ + (1 - cos 3τ)/3; the default tolerances hold at each of many times
    p = SpeedFunction(lambda t: 1.0 + torch.sin(3.0 * t), torch.tensor(6.0, dtype=F64))
    tau = torch.linspace(0.0, 6.0, 301, dtype=F64)
    exact = tau + (1.0 - torch.cos(3.0 * tau)) / 3.0
    assert float((p.distance(tau) - exact).abs().max()) < 1e-9
