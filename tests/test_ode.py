"""The ODE methods: bounded solves, a step size per curve, implicit gradients.

References are independent of the ODE code: the adaptive Gauss–Legendre quadrature
(``arc_length(method="quadrature")``), Newton's inversion, closed forms and mpmath.
"""

from __future__ import annotations

import contextlib
import math
import signal

import mpmath
import numpy as np
import pytest
import torch
from conftest import examples
from hypothesis import given
from hypothesis import strategies as st
from test_properties import FAMILIES, _well_conditioned, cases, spacing_errors

import torcharc
from torcharc import methods
from torcharc._odeint import StepBudgetError, integrate

F64 = torch.float64


@contextlib.contextmanager
def time_limit(seconds: int):
    """Raise TimeoutError if the block runs longer than ``seconds`` (main thread, POSIX)."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def handler(signum, frame):
        raise TimeoutError(f"did not finish within {seconds} s")

    previous = signal.signal(signal.SIGALRM, handler)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def spacing(curve, t: torch.Tensor, u: torch.Tensor) -> float:
    """max |s(t(u)) - u L| / L with s and L from the adaptive quadrature."""
    L = torcharc.arc_length(curve).unsqueeze(-1)
    s = torcharc.arc_length(curve, t, method="quadrature")
    return float(((s - u * L).abs() / L).max())


def straight_quadratics(m: int = 47, degenerate: int = 12) -> torcharc.BezierSpline:
    """A straight line of ``m`` unit quadratics; segment ``degenerate`` has its control point
    on its start point (zero speed at the segment's start)."""
    points = []
    for k in range(m):
        p0 = torch.tensor([float(k), 0.0], dtype=F64)
        p2 = torch.tensor([k + 1.0, 0.0], dtype=F64)
        p1 = p0.clone() if k == degenerate else (p0 + p2) / 2
        points += [p0, p1] + ([p2] if k == m - 1 else [])
    return torcharc.BezierSpline(torch.stack(points), degree=2)


def random_cubics(batch: int) -> torcharc.Bezier:
    g = torch.Generator().manual_seed(3)
    return torcharc.Bezier(torch.randn(batch, 4, 3, generator=g, dtype=F64))


# ------------------------------------------------------------------ bounded solves
@pytest.mark.parametrize("grid", ["per_query", "shared"])
def test_zero_speed_at_a_joint_answers(grid):
    """The reproduction that never returned: zero speed at the start of segment 12."""
    curve = straight_quadratics()
    with time_limit(30):
        t = torcharc.invert(curve, torch.tensor([12.5 / 47], dtype=F64), normalized=True,
                            method="ode", grid=grid)
    assert abs(float(curve(t)[0, 0]) - 12.5) <= 1e-9


@pytest.mark.parametrize("grid", ["per_query", "shared"])
def test_every_piece_starts_at_zero_speed(grid):
    """A unit square of quadratics with the control point on each side's start (as fonts
    write lines): side k is ``P_k + (P_{k+1} - P_k) τ²``, so ``t(s) = (k + √(s - k)) / 4``.
    Every solve starts on a zero of the speed; a too-long first step once jumped to the
    end of the piece."""
    corners = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], dtype=F64)
    ctrl = torch.cat([corners.repeat_interleave(2, 0), corners[:1]])
    curve = torcharc.BezierSpline(ctrl, degree=2)
    s = torch.cat([torch.linspace(0, 4, 1001, dtype=F64),
                   torch.tensor([1e-12, 1e-8, 1 + 1e-10, 2 - 1e-9, 3 + 1e-6], dtype=F64)])
    t = torcharc.invert(curve, s, method="ode", grid=grid)
    k = torch.clamp(torch.floor(s), max=3)
    want = (k + torch.sqrt(s - k)) / 4
    # dt/ds is infinite at each corner: compare in s, through the closed form s(t).
    s_back = 4 * torch.floor(t * 4).clamp(max=3) / 4 + (t * 4 - torch.floor(t * 4).clamp(
        max=3)) ** 2
    assert float((s_back - s).abs().max()) <= 1e-9
    away = (s - k) > 1e-3                            # where t(s) is well conditioned
    assert float((t - want)[away].abs().max()) <= 1e-9


def test_zero_speed_torchdiffeq_is_bounded():
    """torchdiffeq (one step size for all) answers too, now that every right-hand side stays
    strictly inside its piece; its budget stops it with a clear error."""
    curve = straight_quadratics()
    u = torch.tensor([12.5 / 47], dtype=F64)
    with time_limit(60):
        t = torcharc.invert(curve, u, normalized=True, method="ode", backend="torchdiffeq",
                            grid="per_query")
    assert abs(float(curve(t)[0, 0]) - 12.5) <= 1e-9
    with time_limit(60), pytest.raises(StepBudgetError, match="max_steps=5"):
        torcharc.invert(curve, u, normalized=True, method="ode", backend="torchdiffeq",
                        grid="per_query", max_steps=5)


@pytest.mark.parametrize("call", ["invert", "length"])
def test_step_budget_names_the_curve(call):
    curve = random_cubics(3)
    u = torch.linspace(0, 1, 5, dtype=F64)
    with pytest.raises(StepBudgetError, match=r"curve \d, piece 0 used its step budget "
                                              r"max_steps=3 .*; raise max_steps"):
        if call == "invert":
            torcharc.invert(curve, u, normalized=True, method="ode", max_steps=3)
        else:
            torcharc.arc_length(curve, method="ode", max_steps=3)
    assert issubclass(StepBudgetError, RuntimeError)


def test_step_underflow_is_an_error():
    """A right-hand side that cannot be resolved past τ = 1/2 stops there, fast."""
    def func(tau, y):
        return torch.where(tau < 0.5, torch.ones_like(y), torch.full_like(y, math.nan))

    opts = methods.ODE().ode_options()
    with time_limit(30), pytest.raises(StepBudgetError, match="could not make progress") as e:
        integrate(func, torch.zeros(4, dtype=F64), opts)
    assert e.value.index == (0,)


def test_integrate_elements_are_independent():
    """``dy/dτ = k cos(k τ)``: each element gets ``sin(k)`` to its tolerance, the stiff ones
    take more steps and the smooth ones no more than alone."""
    k = torch.tensor([1.0, 2.0, 20.0, 60.0], dtype=F64)

    def func(tau, y):
        return k[: y.shape[-1]] * torch.cos(k[: y.shape[-1]] * tau)

    opts = methods.ODE(rtol=1e-8, atol=1e-8).ode_options()
    both = integrate(func, torch.zeros(4, dtype=F64), opts)
    alone = integrate(func, torch.zeros(2, dtype=F64), opts)
    torch.testing.assert_close(both.y1, torch.sin(k), rtol=0, atol=1e-6)
    assert torch.equal(both.steps[:2], alone.steps)
    assert torch.equal(both.y1[:2], alone.y1)
    assert int(both.steps[3]) > 4 * int(both.steps[0])


def test_dense_output_matches_closed_form():
    k = torch.tensor([1.0, 3.0, 30.0], dtype=F64)
    opts = methods.ODE(rtol=1e-11, atol=1e-11).ode_options()
    sol = integrate(lambda tau, y: k * torch.cos(k * tau), torch.zeros(3, dtype=F64), opts,
                    dense=True)
    tau = torch.rand(3, 200, dtype=F64, generator=torch.Generator().manual_seed(0))
    index = torch.arange(3).unsqueeze(-1).expand(3, 200)
    got = sol(tau.reshape(-1), index.reshape(-1))
    want = torch.sin(k.unsqueeze(-1) * tau).reshape(-1)
    torch.testing.assert_close(got, want, rtol=0, atol=1e-8)


# ------------------------------------------------------------------ per-curve step control
def test_a_curve_alone_and_in_a_batch_agree():
    """A step size per curve: the same curve gives the same answer alone and beside a hard
    one (a cusp), to rounding."""
    easy = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 2.5], [4.0, 0.0]], dtype=F64)
    cusp = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]], dtype=F64)
    u = torch.linspace(0, 1, 101, dtype=F64)
    alone = torcharc.invert(torcharc.Bezier(easy), u, normalized=True, method="ode")
    batch = torcharc.invert(torcharc.Bezier(torch.stack([cusp, easy])), u, normalized=True,
                            method="ode")
    torch.testing.assert_close(batch[1], alone, rtol=0, atol=1e-14)
    assert spacing(torcharc.Bezier(torch.stack([cusp, easy])), batch, u) <= 1e-8


@pytest.mark.parametrize("targets", ["shared", "per_curve"])
def test_random_cubics_meet_the_spacing_target(targets):
    """128 random 3-D cubics, 1001 targets: ≤ 1e-7 of the length (float64 defaults)."""
    curve = random_cubics(128)
    u = torch.linspace(0, 1, 1001, dtype=F64)
    if targets == "per_curve":
        shift = torch.linspace(0, 0.5, 128, dtype=F64).unsqueeze(-1)
        u = torch.remainder(u + shift, 1.0)
    with time_limit(120):
        t = torcharc.invert(curve, u, normalized=True, method="ode")
    assert t.shape == (128, 1001)
    assert spacing(curve, t, u) <= 1e-7


@pytest.mark.parametrize("grid", ["per_query", "shared"])
def test_cusp_against_mpmath(grid):
    """A cubic with a cusp at t = 1/2: t(s) against mpmath's quadrature and root finder."""
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]], dtype=F64)
    curve = torcharc.Bezier(ctrl)
    p = [[mpmath.mpf(float(v)) for v in row] for row in ctrl]

    def speed(t):
        d = [3 * ((1 - t) ** 2 * (p[1][i] - p[0][i]) + 2 * (1 - t) * t * (p[2][i] - p[1][i])
                  + t ** 2 * (p[3][i] - p[2][i])) for i in range(2)]
        return mpmath.sqrt(d[0] ** 2 + d[1] ** 2)

    def s_of(t):
        return mpmath.quad(speed, [0, min(t, 0.5), t] if t > 0.5 else [0, t])

    mpmath.mp.dps = 30
    L = s_of(mpmath.mpf(1))
    u = torch.tensor([0.05, 0.3, 0.49, 0.5, 0.51, 0.8, 0.999], dtype=F64)
    t = torcharc.invert(curve, u, normalized=True, method="ode", grid=grid)
    for ui, ti in zip(u.tolist(), t.tolist(), strict=True):
        assert abs(float((s_of(mpmath.mpf(ti)) - ui * L) / L)) <= 1e-8


def test_float32_keeps_its_dtype():
    curve = torcharc.Bezier(random_cubics(8).control_points.float())
    u = torch.linspace(0, 1, 201)
    t = torcharc.invert(curve, u, normalized=True, method="ode")
    assert t.dtype == torch.float32
    ref = torcharc.Bezier(curve.control_points.double())
    assert spacing(ref, t.double(), u.double()) <= 1e-5


# ------------------------------------------------------------------ rounding noise
# The minimal cases the property suite (tests/test_properties.py) found, where the ODE used
# up its step budget on speeds that are rounding noise while every other method answered.

def _out_and_back(batch: tuple[int, ...], dtype=F64) -> torcharc.BezierSpline:
    """Six cubics: a line out to (1, 0) with zero speed at its start (``x = τ³``), a line
    back with zero speed at its end (``x = (1 - τ)³``), four segments of zero length."""
    pts = torch.tensor([[0.0, 0.0]] * 3 + [[1.0, 0.0]] + [[0.0, 0.0]] * 15, dtype=dtype)
    return torcharc.BezierSpline(pts.expand(*batch, *pts.shape), degree=3)


def _out_and_back_s(t: torch.Tensor) -> torch.Tensor:
    """The closed form ``s(t)`` of `_out_and_back` (length 2)."""
    t = t.double()
    out = (6 * t).clamp(0, 1) ** 3
    back = 1 - (1 - (6 * t - 1).clamp(0, 1)) ** 3
    return out + back


@pytest.mark.parametrize("grid", ["per_query", "shared"])
@pytest.mark.parametrize("batch", [(), (1,), (2,)], ids=["alone", "batch_of_one", "batch"])
def test_zero_speed_ends_and_zero_length_segments(grid, batch):
    """A batch of one used to fail where the curve alone answered: per-curve parameters are
    evaluated in the power basis, whose rounding near a zero of the speed differs from the
    Bernstein basis of shared ones, and made the piece search split off slivers whose speed
    is noise. Every layout answers, to the closed form, monotone with exact ends."""
    curve = _out_and_back(batch)
    u = torch.linspace(0, 1, 257, dtype=F64)
    with time_limit(60):
        t = torcharc.invert(curve, u, normalized=True, method="ode", grid=grid)
        L = torcharc.arc_length(curve, method="ode")
    torch.testing.assert_close(L, torch.full(batch, 2.0, dtype=F64), rtol=1e-9, atol=0)
    assert float((_out_and_back_s(t) - 2 * u).abs().max()) <= 2e-9
    assert bool((t[..., 0] == 0).all()) and bool((t[..., -1] == 1).all())
    assert bool((t.diff(dim=-1) >= 0).all())


def test_zero_speed_ends_float32():
    curve = _out_and_back((1,), torch.float32)
    u = torch.linspace(0, 1, 1001)
    with time_limit(60):
        t = torcharc.invert(curve, u, normalized=True, method="ode")
    assert t.dtype == torch.float32
    assert float((_out_and_back_s(t) - 2 * u.double()).abs().max()) <= 2e-5
    assert bool((t.diff(dim=-1) >= 0).all()) and float(t[0, -1]) == 1.0


def _nurbs_tiny_span(dtype=F64) -> torcharc.BSpline:
    """A degree-1 NURBS with a span 1e-8 as long as its neighbours."""
    pts = torch.tensor([[2.3, 1.6, 1.8], [2.1, 1.8, 1.8], [1.8, 1.8, 1.8],
                        [1.80000001, 1.8, 1.8], [1.8, 1.8, 1.8], [1.9, 1.8, 1.8],
                        [2.2, 1.8, 1.8]], dtype=F64) * 1e-6
    weights = torch.tensor([1.0, 2.0, 2.0, 0.5, 2.0, 4.0, 8.0], dtype=F64)
    return torcharc.BSpline(pts.to(dtype).unsqueeze(0), degree=1,
                            weights=weights.to(dtype).unsqueeze(0))


@pytest.mark.parametrize("grid", ["per_query", "shared"])
@pytest.mark.parametrize(("dtype", "tol"), [(F64, 1e-7), (torch.float32, 1e-5)],
                         ids=["float64", "float32"])
def test_nurbs_with_a_tiny_span(grid, dtype, tol):
    """Spacing against the quadrature of the float64 curve of the same (rounded) data; in
    float32 the tiny span is below the coordinates' rounding."""
    curve = _nurbs_tiny_span(dtype)
    u = torch.linspace(0, 1, 257, dtype=dtype)
    with time_limit(60):
        t = torcharc.invert(curve, u, normalized=True, method="ode", grid=grid)
    ref = torcharc.BSpline(curve.control_points.double(), degree=1,
                           weights=curve.weights.double())
    assert spacing(ref, t.double(), u.double()) <= tol
    assert bool((t.diff(dim=-1) >= 0).all())


@pytest.mark.parametrize("grid", ["per_query", "shared"])
@pytest.mark.parametrize(("dtype", "tol"), [(F64, 1e-9), (torch.float32, 1e-5)],
                         ids=["float64", "float32"])
def test_bspline_with_a_point_span(grid, dtype, tol):
    """Knots 0, 0, 0, ½, 1, 1, 1 and control points (10, 10) ×3, (11, 10): the first span is
    a point (its speed rounding noise), the second ``x = 10 + 4 (t - ½)²``, so ``s = 4 (t -
    ½)²`` there and ``L = 1``."""
    pts = torch.tensor([[10.0, 10.0], [10.0, 10.0], [10.0, 10.0], [11.0, 10.0]], dtype=dtype)
    curve = torcharc.BSpline(pts.unsqueeze(0), degree=2)
    u = torch.linspace(0, 1, 257, dtype=dtype)
    with time_limit(60):
        t = torcharc.invert(curve, u, normalized=True, method="ode", grid=grid)
    s = 4 * (t.double() - 0.5).clamp_min(0) ** 2
    assert float((s - u.double()).abs().max()) <= tol
    assert bool((t.diff(dim=-1) >= 0).all()) and float(t[0, 0]) == 0 and float(t[0, -1]) == 1


@pytest.mark.parametrize(("points", "degree"), [
    (torch.full((7, 2), 0.3, dtype=F64), 3), (torch.full((3, 2), 10.0, dtype=F64), 2),
    (torch.full((2, 5, 3), -1e8, dtype=F64), 4)], ids=["0.3", "10", "batch_1e8"])
def test_bspline_of_coincident_points_is_a_point(points, degree):
    """Coincident control points: the speed is rounding noise, the curve is lost in rounding.
    The length is rounding-level small (or 0) and quick, and ``t = u`` exactly (as on a
    curve of length 0), with both layouts; absolute distances give ``t`` in ``[0, 1]``."""
    import warnings

    curve = torcharc.BSpline(points, degree=degree)
    bound = 64 * torch.finfo(F64).eps * float(points.abs().max())
    u = torch.linspace(0, 1, 257, dtype=F64)
    with warnings.catch_warnings(), time_limit(20):
        warnings.simplefilter("error")
        L = torcharc.arc_length(curve, method="ode")
        ts = [torcharc.invert(curve, u, normalized=True, method="ode", grid=grid)
              for grid in ("per_query", "shared")]
        t_abs = torcharc.invert(curve, torch.tensor([0.0, 1e-300, 1.0], dtype=F64),
                                method="ode")
    assert bool((L >= 0).all()) and float(L.max()) <= bound, (L, bound)
    for t in ts:
        assert torch.equal(t, u.expand_as(t))
    assert bool(torch.isfinite(t_abs).all()) and bool(((t_abs >= 0) & (t_abs <= 1)).all())
    # A length of rounding noise is a length (s = L at t = 1); one exactly 0 (the span
    # segments of equal points are equal) answers distances with t = 0, as documented.
    positive = (L > 0).unsqueeze(-1)
    assert bool((t_abs[..., 0] == 0).all())
    assert bool(torch.where(positive, t_abs[..., -1:] == 1, t_abs == 0).all())


def _noisy(seed: int, size: float):
    """``dy/dτ = 1`` plus uniform noise of relative ``size``, fresh on every call."""
    gen = torch.Generator().manual_seed(seed)

    def func(tau, y):
        return 1 + size * (2 * torch.rand(y.shape, generator=gen, dtype=F64) - 1)

    return func


def test_error_floor_lets_noise_through():
    """A right-hand side whose noise no step size resolves: with an absolute floor above
    what the noise does, the solve takes a handful of steps; without it, the budget."""
    opts = methods.ODE(max_steps=300).ode_options()
    y0 = torch.zeros(3, dtype=F64)
    with time_limit(30), pytest.raises(StepBudgetError, match="max_steps=300"):
        integrate(_noisy(0, 1e-3), y0, opts)
    sol = integrate(_noisy(0, 1e-3), y0, opts, floor=torch.tensor(1e-3, dtype=F64))
    assert int(sol.steps.max()) <= 10
    torch.testing.assert_close(sol.y1, torch.ones(3, dtype=F64), rtol=0, atol=2e-3)
    # A floor may depend on the step: here 2e-3 of its increment, so the floors add up to
    # 2e-3 over the solve.
    sol = integrate(_noisy(0, 1e-3), y0, opts, floor=lambda tau, h, k, dy: 2e-3 * dy.abs())
    assert int(sol.steps.max()) <= 10
    torch.testing.assert_close(sol.y1, torch.ones(3, dtype=F64), rtol=0, atol=2e-3)


def test_steps_stay_at_min_step():
    """Once a step is down to ``min_step`` (accepted whatever its error), the next is not
    made smaller: noise costs about ``1 / min_step`` steps, not the budget."""
    opts = methods.ODE(max_steps=1000).ode_options()
    sol = integrate(_noisy(1, 1e-3), torch.zeros(2, dtype=F64), opts,
                    min_step=torch.tensor(1e-2, dtype=F64))
    assert int(sol.steps.max()) <= 150
    torch.testing.assert_close(sol.y1, torch.ones(2, dtype=F64), rtol=0, atol=2e-3)


# ------------------------------------------------------------------ gradients
def _spline_gradient(method):
    c = torch.tensor([[[0.0, 0.0], [1.0, 1.0], [2.0, 1.0], [3.0, 0.0], [3.0, -1.0], [5.0, -1.0],
                       [6.0, 0.0]]], dtype=F64, requires_grad=True)
    pts, _ = torcharc.sample_constant_speed(torcharc.BezierSpline(c), 16, method=method)
    return torch.autograd.grad(pts.square().sum(), c)[0]


@pytest.mark.parametrize("config", [
    methods.ODE(grid="shared"), methods.ODE(grid="per_query"),
    methods.ODE(grid="shared", backend="torchdiffeq"),
    methods.ODE(grid="shared", adjoint=True)], ids=["shared", "per_query", "torchdiffeq",
                                                    "adjoint"])
def test_gradient_at_a_kink_matches_newton(config):
    """The spline has a kink at its joint; the shared grid used to step across it and get
    the gradient 35 % wrong. Implicit gradients are exact whatever the layout."""
    want = _spline_gradient("newton")
    got = _spline_gradient(config)
    assert float((got - want).norm() / want.norm()) <= 1e-7


def test_gradient_memory_stays_small():
    """No graph through the solver: B = 64, N = 64 in float64 keeps a few MB for backward
    (backprop through torchdiffeq kept 5.7 GB)."""
    saved = [0]

    def pack(x):
        saved[0] += x.numel() * x.element_size()
        return x

    ctrl = torch.randn(64, 4, 2, dtype=F64, generator=torch.Generator().manual_seed(0))
    ctrl.requires_grad_()
    u = torch.linspace(0, 1, 64, dtype=F64, requires_grad=True)
    with torch.autograd.graph.saved_tensors_hooks(pack, lambda x: x):
        t = torcharc.invert(torcharc.Bezier(ctrl), u, normalized=True, method="ode")
    g_c, g_u = torch.autograd.grad(t.sum(), [ctrl, u])
    assert saved[0] < 50e6
    want = torch.autograd.grad(torcharc.invert(torcharc.Bezier(ctrl), u, normalized=True,
                                               method="newton").sum(), [ctrl, u])
    torch.testing.assert_close(g_c, want[0], rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(g_u, want[1], rtol=1e-6, atol=1e-6)


def test_length_gradient_matches_quadrature():
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 0.5]], dtype=F64,
                        requires_grad=True)
    t = torch.tensor([0.2, 0.7], dtype=F64, requires_grad=True)
    got = torch.autograd.grad(torcharc.arc_length(torcharc.Bezier(ctrl), t, method="ode").sum(),
                              [ctrl, t])
    want = torch.autograd.grad(torcharc.arc_length(torcharc.Bezier(ctrl), t).sum(), [ctrl, t])
    for a, b in zip(got, want, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)


def test_length_of_a_circle():
    L = torcharc.arc_length(torcharc.Circle(torch.tensor([1.0, 2.5], dtype=F64)), method="ode")
    torch.testing.assert_close(L, 2 * math.pi * torch.tensor([1.0, 2.5], dtype=F64),
                               rtol=1e-9, atol=0)


# ------------------------------------------------------------------ options
def test_backend_is_chosen_from_the_options():
    assert methods.ODE().ode_options().resolved_backend == "torcharc"
    assert methods.ODE(solver="dopri8").ode_options().resolved_backend == "torchdiffeq"
    assert methods.ODE(adjoint=True).ode_options().resolved_backend == "torchdiffeq"
    assert methods.ODE(solver="rk4", solver_options={"step_size": 0.1}).ode_options() \
        .resolved_backend == "torchdiffeq"


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"backend": "scipy"}, ValueError, "backend"),
    ({"backend": "torcharc", "solver": "rk4"}, ValueError, "not available with backend"),
    ({"backend": "torcharc", "adjoint": True}, ValueError, "adjoint=True applies to"),
    ({"backend": "torcharc", "solver_options": {"step_size": 0.1}}, ValueError,
     "solver_options applies to"),
    ({"max_steps": 0}, ValueError, "max_steps must be >= 1"),
    ({"max_steps": 2.5}, TypeError, "max_steps must be an int"),
])
def test_bad_options(kwargs, error, match):
    with pytest.raises(error, match=match):
        methods.ODE(**kwargs)


def test_torchdiffeq_shared_grid_takes_per_curve_targets():
    """torchdiffeq's shared layout (pieces in spans, then each target from its span) answers
    per-curve targets too (it used to need targets shared by the batch)."""
    curve = random_cubics(2)
    u = torch.rand(2, 100, dtype=F64, generator=torch.Generator().manual_seed(0))
    for backend in ("torcharc", "torchdiffeq"):
        t = torcharc.invert(curve, u, normalized=True, method="ode", grid="shared",
                            backend=backend)
        assert spacing(curve, t, u) <= 1e-9


@pytest.mark.parametrize("family", FAMILIES)
@examples(1)
@given(data=st.data())
def test_backends_agree_on_every_family(family, data):
    """The two engines at the same tolerance answer the same t(u) to their tolerances: each
    spacing error against the independent reference below 1e-8 (rtol 1e-10), and the two
    within that of each other in arc length."""
    case = data.draw(cases(families=(family,), max_batch=2))
    curve = case.curve(F64)
    u = torch.linspace(0.0, 1.0, 129, dtype=F64)
    with torch.no_grad(), time_limit(120):
        ts = {b: torcharc.invert(curve, u, normalized=True, method="ode", rtol=1e-10,
                                 backend=b) for b in ("torcharc", "torchdiffeq")}
    for backend, t in ts.items():
        err = spacing_errors(case, t, u.numpy())
        err = err[~np.isnan(err)]
        assert (float(err.max()) if err.size else 0.0) <= 1e-8, (backend, err.tolist())
    L = torcharc.arc_length(curve, method="quadrature").unsqueeze(-1)
    s = {b: torcharc.arc_length(curve, t, method="quadrature") for b, t in ts.items()}
    gap = ((s["torcharc"] - s["torchdiffeq"]).abs() / L.clamp_min(1e-300)).nan_to_num()
    assert float(gap.max()) <= 2e-8


# ---------------------------------------------------------------------------- the promise
#: The default ODE inversion's promised spacing error ``max |s_ref(t(u)) - u·L| / L`` per
#: dtype, as stated in methods.ODE's docstring.
ODE_PROMISE = {torch.float64: 1e-8, torch.float32: 1e-5}


def test_promise_is_the_documented_one():
    doc = " ".join(methods.ODE.__doc__.split())
    assert "spacing error at most 1e-8·L (float64) and 1e-5·L (float32)" in doc


@pytest.mark.parametrize("family", FAMILIES)
@examples(2)
@given(data=st.data(), dtype=st.sampled_from([torch.float64, torch.float32]))
def test_default_inversion_keeps_its_promise(family, data, dtype):
    """On fuzzed curves of every family, the default ODE inversion keeps its promise against
    the independent reference of tests/reference.py (mpmath-checked)."""
    case = data.draw(cases(families=(family,), max_batch=2))
    u = torch.linspace(0.0, 1.0, 257, dtype=F64)
    curve = case.curve(dtype)
    with torch.no_grad(), time_limit(120):
        t = torcharc.invert(curve, u.to(dtype), normalized=True, method="ode")
    assert t.dtype == dtype
    rows = case.flat(t.double())
    assert (np.diff(rows, axis=-1) >= 0).all() and (rows[:, [0, -1]] == [0, 1]).all()
    err = spacing_errors(case, t.double(), u.numpy(), dtype)
    if dtype == torch.float32:          # the promise holds where rounding leaves a curve
        err = err[_well_conditioned(case, case.references(dtype))]
    err = err[~np.isnan(err)]
    worst = float(err.max()) if err.size else 0.0
    assert worst <= ODE_PROMISE[dtype], (family, str(dtype), worst)


def test_ode_modules_share_their_plumbing_through_public_names():
    """Regression (seam): inverse/ode.py imported ``_odeint._C`` and six helpers of
    arclength/ode.py. The shared ODE plumbing lives in ``torcharc._ode_pieces`` under public
    names; the ODE modules and the diagnostics import no leading-underscore name of another
    module, and the inversion takes none of that plumbing from the measurement module."""
    import ast
    from pathlib import Path

    import torcharc._ode_pieces as pieces

    root = Path(torcharc.__file__).parent
    shared = set(pieces.__all__)
    for rel in ("inverse/ode.py", "arclength/ode.py", "diagnostics/inversions.py",
                "_ode_pieces.py"):
        tree = ast.parse((root / rel).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, f"{rel} imports {private} from {node.module}"
                if rel == "inverse/ode.py" and node.module == "arclength.ode":
                    assert not shared & {a.name for a in node.names}, node.module
    for name in ("STAGE_TIMES", "resolution_step", "strictly_inside", "rounding",
                 "noise_floor", "segment_scale", "ode_segment_solution"):
        assert hasattr(pieces, name) and name in shared
    from torcharc._odeint import STAGE_TIMES
    assert pieces.STAGE_TIMES is STAGE_TIMES and STAGE_TIMES[-1] == 1.0
