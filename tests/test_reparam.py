"""``reparametrize`` / ``ArcLengthCurve`` and ``sample_constant_speed``."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import torch
from problems import (
    F32,
    F64,
    INVERSIONS,
    PROBLEMS,
    SLOW,
    TOL,
    cases,
    curve,
    default_table,
    reference,
    reference_for_curve,
    slow,
)

import torcharc

#: max |speed of the positions / L - 1| of an ArcLengthCurve, by method (test_position_speed).
#: A derivative-level figure: for the table it is the slope error of the C1 Hermite
#: interpolant, one order below its value error (the 1e-6 ripple target is over Δu = 1e-3).
SPEED_TOL = {"newton": 1e-9, "table": 1e-4, "ode": 1e-5}


@functools.cache
def _q(name: str, method: str) -> torcharc.ArcLengthCurve:
    """One reparametrisation per problem and method for the whole module (tests only read)."""
    return torcharc.reparametrize(curve(name), method=method)


def _interior_u(n: int = 97) -> torch.Tensor:
    return torch.linspace(0.013, 0.987, n, dtype=F64)


# ---------------------------------------------------------------------------- speed L
@pytest.mark.parametrize(("name", "method"), [
    (n, m) for n in ("bezier_degree7", "polyline", "cusp") for m in INVERSIONS])
def test_speed_is_length(name, method):
    """``‖dQ/du‖ = L``: the analytic speed, and ``L`` itself against the reference."""
    q = _q(name, method)
    ref = reference(name)
    assert abs(float(q.length) - ref.length) <= TOL["length"][method] * ref.length
    speed = q.speed(_interior_u())
    assert float((speed - q.length).abs().max()) <= 1e-12 * ref.length


POSITION_SPEED = [(n, m) for n in ("bezier_degree7", "closed_loop", "polyline", "speed_ratio_300")
                  for m in INVERSIONS if m != "ode" or n in ("bezier_degree7", "polyline")]
POSITION_SPEED.append(("catmull_rom30", "newton"))


@pytest.mark.parametrize(("name", "method"), POSITION_SPEED)
def test_position_speed(name, method):
    """The positions move at speed ``L``: ``d/du s_ref(t(u)) = ‖P'(t)‖_ref · dt/du``.

    ``dt/du`` is the derivative of the method's own ``t(u)`` (autograd through it), the speed
    comes from the reference: together the speed at which ``Q(u)`` really runs along the curve.
    """
    q = _q(name, method)
    ref = reference(name)
    u = torch.linspace(0, 1, 2001, dtype=F64)[1:-1].requires_grad_(True)
    t = q.parameter_at(u)
    (dt_du,) = torch.autograd.grad(t.sum(), u)
    speed = ref.speed(t.detach().numpy()) * dt_du.numpy()
    dev = np.abs(speed / ref.length - 1).max()
    assert dev <= SPEED_TOL[method], f"{name}/{method}: speed deviation {dev:.2e}"


# ---------------------------------------------------------------------------- derivatives
def _chain_rule_derivatives(base, t: torch.Tensor, L: torch.Tensor, order: int):
    """``d^k/du^k P(t(u))`` with ``dt/du = L / ‖P'(t)‖``, by autograd in ``t`` (independent of
    ArcLengthCurve's formulas): ``D = (L/‖P'(t)‖) d/dt`` applied ``k`` times to ``P``."""
    t = t.detach().clone().requires_grad_(True)

    def d_dt(y):
        cols = [torch.autograd.grad(y[..., j].sum(), t, create_graph=True)[0]
                for j in range(y.shape[-1])]
        return torch.stack(cols, -1)

    p = base(t)
    rate = (L / base.velocity(t).norm(dim=-1)).unsqueeze(-1)
    out = [p]
    for _ in range(order):
        out.append(d_dt(out[-1]) * rate)
    return [o.detach() for o in out]


@pytest.mark.parametrize(("name", "method"), [
    (n, m) for n in ("bezier_degree7", "speed_ratio_300", "closed_loop") for m in INVERSIONS
    if m != "ode" or n == "bezier_degree7"] + [("catmull_rom30", "newton")])
def test_derivatives_by_chain_rule(name, method):
    base = curve(name)
    q = _q(name, method)
    u = _interior_u(41)
    got = q.derivatives(u, 3)
    t = q.parameter_at(u)
    want = _chain_rule_derivatives(base, t, q.length, 3)
    for k in range(4):
        scale = float(want[k].abs().max())
        err = float((got[k] - want[k]).abs().max()) / scale
        assert err <= 1e-10, f"order {k}: {err:.2e}"


@pytest.mark.parametrize("method", ["newton", "table", "ode"])
def test_derivatives_by_finite_differences(method):
    """Orders 1-3 against 9-point central differences of the positions ``Q(u)``.

    On a gentle cubic, where a 9-point stencil of width ~1e-2 resolves ``Q(u)``; the hard
    curves are checked against the chain rule above.
    """
    base = torcharc.Bezier(torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 3.0], [4.0, 0.0]],
                                        dtype=F64))
    q = torcharc.reparametrize(base, method=method)
    u = torch.linspace(0.1, 0.9, 9, dtype=F64)
    h = {"newton": 4e-3, "table": 1e-2, "ode": 1e-2}[method]
    k = np.arange(-4, 5)
    pts = q(torch.from_numpy((u.numpy()[:, None] + h * k).reshape(-1)))
    pts = pts.reshape(9, 9, -1)                                       # (u, stencil, D)
    # 9-point central stencils (8th order for the 1st and 2nd, 6th for the 3rd derivative):
    # the weights w solve Σ_i w_i k_i^p / p! = [p == j] for p = 0..8
    fd, noise = [], []
    for j in (1, 2, 3):
        vander = np.array([k.astype(float) ** p / math.factorial(p) for p in range(9)])
        w = np.linalg.solve(vander, np.eye(9)[j])
        fd.append((pts * torch.from_numpy(w)[:, None]).sum(1) / h**j)
        # positions are only as exact as the method's spacing target: the stencil amplifies that
        noise.append(np.abs(w).sum() / h**j * TOL["spacing"][method] * float(q.length))
    got = q.derivatives(u, 3)
    floor = {"newton": [1e-10, 1e-9, 1e-6], "table": [1e-7, 1e-5, 1e-4],
             "ode": [1e-7, 1e-5, 1e-4]}[method]
    for j in range(3):
        scale = float(got[j + 1].abs().max())
        err = float((fd[j] - got[j + 1]).abs().max()) / scale
        assert err <= max(floor[j], noise[j] / scale), f"order {j + 1}: {err:.2e}"


@pytest.mark.parametrize("method", INVERSIONS)
def test_helix_and_circle_are_their_own_arc_length_curves(method):
    """Constant-speed curves: ``Q(u) = P(u)`` with every derivative, in closed form."""
    helix = curve("helix")
    q = torcharc.reparametrize(helix, method=method)
    u = torch.linspace(0, 1, 33, dtype=F64)
    for a, b in zip(q.derivatives(u, 3), helix.derivatives(u, 3), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-7 * float(b.abs().max()))
    r, c0 = 1.7, torch.tensor([0.3, -0.2], dtype=F64)
    circle = curve("circle")
    qc = torcharc.reparametrize(circle, method=method)
    s = torch.linspace(0, 2 * math.pi * r, 17, dtype=F64)
    want = c0 + r * torch.stack([torch.cos(s / r), torch.sin(s / r)], -1)
    torch.testing.assert_close(qc.at_distance(s), want, rtol=0, atol=1e-7)


# ---------------------------------------------------------------------------- as a curve
@pytest.mark.parametrize("method", INVERSIONS)
def test_at_distance_on_a_polyline(method):
    """``at_distance`` against the closed form: walk ``s`` along the segments."""
    pts = PROBLEMS["polyline"].data
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0, cum[-1], 57)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    want = pts[k] + ((s - cum[k]) / seg[k])[:, None] * (pts[k + 1] - pts[k])
    q = torcharc.reparametrize(curve("polyline"), method=method)
    got = q.at_distance(torch.from_numpy(s))
    tol = {"newton": 1e-12, "table": 1e-9, "ode": 1e-7}[method] * cum[-1]
    np.testing.assert_allclose(got.numpy(), want, atol=tol, rtol=0)
    assert q.base is curve("polyline")


@pytest.mark.parametrize("method", ["newton", "table", pytest.param("ode", marks=SLOW)])
def test_measured_again(method):
    """An ArcLengthCurve is a Curve: measured again, it has the base curve's length."""
    name = "bezier_degree7"
    q = _q(name, method)
    ref = reference(name)
    L = torcharc.arc_length(q)
    assert abs(float(L) - ref.length) <= TOL["length"]["ode" if method == "ode" else "table"] \
        * ref.length
    # s along q is u·L (the definition of the parametrisation)
    u = torch.linspace(0, 1, 11, dtype=F64)
    torch.testing.assert_close(torcharc.arc_length(q, u), u * L, rtol=0, atol=1e-12 * ref.length)
    # and re-parametrising it again changes nothing: t(u) = u
    if method != "ode":
        qq = torcharc.reparametrize(q, method=method)
        torch.testing.assert_close(qq.parameter_at(u), u, rtol=0,
                                   atol=TOL["spacing"][method] * 10)


@slow
def test_measured_again_by_ode():
    """Both ways nested: an ODE-reparametrised curve measured by the ODE."""
    q = torcharc.reparametrize(curve("closed_loop"), method="ode")
    ref = reference("closed_loop")
    L = torcharc.arc_length(q, method="ode")
    assert abs(float(L) - ref.length) <= TOL["length"]["ode"] * ref.length


def test_arc_length_curve_protocol():
    base = curve("closed_loop")
    q = _q("closed_loop", "table")
    assert isinstance(q, torcharc.Curve) and isinstance(q, torcharc.ArcLengthCurve)
    assert q.dim == 2 and q.dtype == F64 and q.batch_shape == base.batch_shape
    assert q.closed == base.closed
    bp = q.breakpoints
    assert float(bp[..., 0]) == 0.0 and float(bp[..., -1]) == 1.0
    assert bool((torch.diff(bp) >= 0).all())
    # the breakpoints sit at the base curve's joints, measured in u = s/L
    ref = reference("closed_loop")
    want = ref.s(base.breakpoints.numpy()) / ref.length
    np.testing.assert_allclose(bp.numpy(), want, atol=1e-9)
    assert q.closed and not _q("bezier_degree7", "table").closed


def test_batched_reparametrisation():
    rng = np.random.default_rng(12)
    ctrl = rng.normal(size=(3, 6, 2))
    q = torcharc.reparametrize(torcharc.Bezier(torch.from_numpy(ctrl)), method="newton")
    assert q.length.shape == (3,)
    u = torch.linspace(0, 1, 21, dtype=F64)
    assert q(u).shape == (3, 21, 2)
    t = q.parameter_at(u)
    for i in range(3):
        ref = reference_for_curve(torcharc.Bezier(torch.from_numpy(ctrl[i])))
        assert ref.spacing(t[i], u.numpy() * ref.length) <= TOL["spacing"]["newton"]


def test_float32_reparametrisation():
    q = torcharc.reparametrize(curve("closed_loop", "float32"))
    u = torch.linspace(0, 1, 101, dtype=F32)
    pts = q(u)
    assert pts.dtype == F32 and bool(torch.isfinite(pts).all())
    ref = reference("closed_loop")
    assert ref.spacing(q.parameter_at(u), u.double().numpy() * ref.length) <= TOL["float32"]


def test_gradients_through_reparametrisation():
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 1.5], [4.0, 0.0]], dtype=F64,
                        requires_grad=True)
    u = torch.tensor([0.3, 0.7], dtype=F64)

    def f(c):
        return torcharc.reparametrize(torcharc.Bezier(c), method="newton")(u)

    assert torch.autograd.gradcheck(f, (ctrl,), eps=1e-6, atol=1e-7, rtol=1e-5)


# ---------------------------------------------------------------------------- sampling
@pytest.mark.parametrize(("name", "method"),
                         cases("spacing", ["cusp", "closed_loop", "polyline"], INVERSIONS))
def test_sample_constant_speed_n(name, method):
    c = curve(name)
    ref = reference(name)
    table = default_table(name) if method == "table" else None
    out = torcharc.sample_constant_speed(c, 257, method=method, table=table)
    points, t = out
    assert points.shape == (257, c.dim) and t.shape == (257,)
    assert out.points is points and out.t is t
    torch.testing.assert_close(points, c(t))
    assert float(t[0]) == 0.0 and float(t[-1]) == 1.0
    err = ref.spacing(t, np.linspace(0, 1, 257) * ref.length)
    assert err <= TOL["spacing"][method], f"{name}/{method}: spacing error {err:.2e}"


@pytest.mark.parametrize("method", INVERSIONS)
def test_sample_constant_speed_spacing(method):
    """``spacing=``: points every ``d`` along each curve; shorter curves repeat their end."""
    radii = torch.tensor([1.0, 2.5], dtype=F64)
    c = torcharc.Arc(radii, sweep=torch.tensor(2.0, dtype=F64))      # lengths 2 and 5
    d = 0.3
    points, t = torcharc.sample_constant_speed(c, spacing=d, method=method)
    count = math.floor(5.0 / d) + 1
    assert points.shape == (2, count, 2) and t.shape == (2, count)
    s = d * np.arange(count)
    tol = {"newton": 1e-12, "table": 1e-9, "ode": 1e-7}[method]
    for i, L in enumerate((2.0, 5.0)):
        want = np.minimum(s, L) / L
        np.testing.assert_allclose(t[i].numpy(), want, atol=tol, rtol=0)
        past = s >= L
        if past.any():
            assert bool((t[i, torch.from_numpy(past)] == 1.0).all())
            end = c(torch.tensor([1.0], dtype=F64))[i, 0]
            torch.testing.assert_close(points[i, torch.from_numpy(past)],
                                       end.expand(int(past.sum()), 2))
    # per-curve spacing: each curve gets its own step
    per = torch.tensor([0.5, 1.25], dtype=F64)
    _, t2 = torcharc.sample_constant_speed(c, spacing=per, method=method)
    assert t2.shape == (2, 5)
    np.testing.assert_allclose(t2.numpy(), np.tile(np.linspace(0, 1, 5), (2, 1)), atol=tol)
