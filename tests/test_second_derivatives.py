"""Second derivatives through every inversion method: Hessians, Hessian-vector products and
``gradgradcheck``.

Each Hessian from double backward is compared with central finite differences (float64) of
the first gradient, which every method gets right (``test_gradients.py``); Hessian-vector
products in the queries ``s`` are compared with the closed form ``t''(s) = -v_t / v³``
(``v = ‖P'(t)‖``, ``v_t = P'·P''/v``) written out from the control points in NumPy, and with
``t = √s`` on the collinear Bezier ``P(t) = (t², 0)``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.autograd import gradgradcheck
from torch.autograd.functional import hessian, hvp

import torcharc
from torcharc import methods

F64 = torch.float64
#: Inversion methods and their options; the ODE is the adaptive default.
METHODS = {
    "table": {},
    "table_fixed": {"method": methods.Table(size=32)},
    "newton": {"method": "newton"},
    "ode": {"method": "ode"},
}
CONTROL = [[0.0, 0.0], [1.0, 2.0], [3.0, 1.5], [4.0, 0.5]]
#: Relative error allowed between double backward and finite differences of the gradient.
RTOL = 1e-5


def _options(name: str) -> dict:
    opts = dict(METHODS[name])
    return {"method": opts.pop("method", "table"), **opts}


def _weights(*shape: int) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(7), dtype=F64)


def _fd_hessian(f, inputs: tuple[torch.Tensor, ...], eps: float = 1e-5) -> torch.Tensor:
    """Central differences of ``f``'s autograd gradient: ``(n, n)`` over all inputs."""
    sizes = [x.numel() for x in inputs]
    flat = torch.cat([x.reshape(-1) for x in inputs])

    def grad(z):
        parts = [p.reshape(x.shape).clone().requires_grad_(True)
                 for p, x in zip(z.split(sizes), inputs, strict=True)]
        return torch.cat([g.reshape(-1) for g in torch.autograd.grad(f(*parts), parts)])

    rows = []
    for i in range(flat.numel()):
        step = torch.zeros_like(flat)
        step[i] = eps
        rows.append((grad(flat + step) - grad(flat - step)) / (2 * eps))
    H = torch.stack(rows)
    return 0.5 * (H + H.T)


def _fd_directional(f, inputs: tuple[torch.Tensor, ...], z: tuple[torch.Tensor, ...],
                    eps: float = 1e-5) -> torch.Tensor:
    """Central differences of ``f``'s autograd gradient along ``z``: ``H·z``, flattened."""
    def grad(sign):
        parts = [(x + sign * eps * d).requires_grad_(True)
                 for x, d in zip(inputs, z, strict=True)]
        return torch.cat([g.reshape(-1) for g in torch.autograd.grad(f(*parts), parts)])

    return (grad(1) - grad(-1)) / (2 * eps)


def _autograd_hessian(f, inputs: tuple[torch.Tensor, ...]) -> torch.Tensor:
    H = hessian(f, inputs)
    sizes = [x.numel() for x in inputs]
    return torch.cat([torch.cat([H[i][j].reshape(sizes[i], sizes[j])
                                 for j in range(len(inputs))], 1)
                      for i in range(len(inputs))], 0)


def _relative(H: torch.Tensor, ref: torch.Tensor) -> float:
    return float((H - ref).norm() / ref.norm())


# ------------------------------------------------------------------ Hessians in the curve
@pytest.mark.parametrize("name", list(METHODS))
def test_hessian_of_constant_speed_samples(name):
    """The issue's case: ``f(P) = Σ w·sample_constant_speed(Bezier(P), 9)``."""
    w = _weights(9, 2)
    opts = _options(name)

    def f(P):
        return (torcharc.sample_constant_speed(torcharc.Bezier(P), 9, **opts)[0] * w).sum()

    P = torch.tensor(CONTROL, dtype=F64)
    assert _relative(_autograd_hessian(f, (P,)), _fd_hessian(f, (P,))) < RTOL


@pytest.mark.parametrize("name", ["table", "newton", "ode"])
@pytest.mark.parametrize("first", [7, 10], ids=["apart", "stacked"])
def test_hessian_ragged_batch(name, first):
    """A ragged batch of two cubic splines (2 or 3, and 4 segments; 3 and 4 are measured as
    one group of stacked segments): Hessian-vector products in both curves' data equal the
    finite differences of the gradient along the direction, and a direction in one curve's
    data moves only that curve's gradient."""
    a = torch.randn(first, 2, generator=torch.Generator().manual_seed(1), dtype=F64)
    b = torch.randn(13, 2, generator=torch.Generator().manual_seed(2), dtype=F64)
    w = _weights(2, 9, 2)
    opts = _options(name)

    def f(a, b):
        curve = torcharc.BezierSpline.ragged([a, b], degree=3)
        return (torcharc.sample_constant_speed(curve, 9, **opts)[0] * w).sum()

    za, zb = _weights(2, first, 2)[1], _weights(3, 13, 2)[2]
    for z in ((za, zb), (za, torch.zeros_like(zb))):
        _, Hz = hvp(f, (a, b), z)
        fd = _fd_directional(f, (a, b), z)
        assert _relative(torch.cat([h.reshape(-1) for h in Hz]), fd) < RTOL
    assert Hz[1].abs().max() == 0


@pytest.mark.parametrize("name", list(METHODS))
def test_hessian_in_curve_and_queries(name):
    """Mixed second derivatives: ``invert`` in the control points and the targets ``s``."""
    w = _weights(3)
    opts = _options(name)

    def f(P, s):
        return (torcharc.invert(torcharc.Bezier(P), s, **opts) * w).sum()

    P = torch.tensor(CONTROL, dtype=F64)
    s = torch.tensor([0.5, 1.7, 3.2], dtype=F64)
    assert _relative(_autograd_hessian(f, (P, s)), _fd_hessian(f, (P, s))) < RTOL


# ------------------------------------------------------------------ gradgradcheck
@pytest.mark.parametrize("name", list(METHODS))
def test_gradgradcheck(name):
    opts = _options(name)
    P = torch.tensor(CONTROL, dtype=F64, requires_grad=True)
    s = torch.tensor([0.4, 2.1, 3.9], dtype=F64, requires_grad=True)

    def f(P, s):
        return torcharc.invert(torcharc.Bezier(P), s, **opts)

    assert gradgradcheck(f, (P, s), eps=1e-6, atol=1e-6, rtol=1e-5,
                         fast_mode=True)


@pytest.mark.parametrize("name", list(METHODS))
def test_gradgradcheck_normalized_spline(name):
    """Fractions ``u`` of a two-segment spline's length (the length's own second
    derivatives enter through ``s = u·L``)."""
    opts = _options(name)
    data = torch.tensor([[0.0, 0.0], [1.0, 1.0], [2.0, -1.0], [3.0, 0.0], [4.0, 1.0],
                         [5.0, 2.0], [6.0, 0.0]], dtype=F64, requires_grad=True)
    u = torch.tensor([0.3, 0.55, 0.9], dtype=F64)

    def f(data):
        curve = torcharc.BezierSpline(data, degree=3)
        return torcharc.invert(curve, u, normalized=True, **opts)

    assert gradgradcheck(f, (data,), eps=1e-6, atol=1e-6, rtol=1e-5,
                         fast_mode=True)


# ------------------------------------------------------------------ Hessian-vector products in s
def _bezier_t_second_derivative(ctrl: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``t''(s) = -v_t / v³`` of a cubic Bezier from its control points (NumPy)."""
    p0, p1, p2, p3 = ctrl
    d1 = (3 * np.outer((1 - t) ** 2, p1 - p0) + 6 * np.outer((1 - t) * t, p2 - p1)
          + 3 * np.outer(t ** 2, p3 - p2))
    d2 = 6 * np.outer(1 - t, p2 - 2 * p1 + p0) + 6 * np.outer(t, p3 - 2 * p2 + p1)
    v = np.linalg.norm(d1, axis=-1)
    v_t = (d1 * d2).sum(-1) / v
    return -v_t / v ** 3


#: Relative error of ``t''(s)`` against the exact one: the solvers' is the implicit
#: function's; a table's is its interpolant's, whose second derivative converges as ``h²``
#: (its values as ``h⁴``): a fixed-size table of 32 intervals is a few percent off.
HVP_RTOL = {"table": 1e-7, "table_fixed": 0.1, "newton": 1e-7, "ode": 1e-7}


@pytest.mark.parametrize("name", list(METHODS))
def test_hvp_in_queries(name):
    """``∇²_s (w·t(s))·z = w·t''(s)·z`` (the Hessian in ``s`` is diagonal), and equal to the
    finite differences of the method's own gradient."""
    opts = _options(name)
    curve = torcharc.Bezier(torch.tensor(CONTROL, dtype=F64))
    s = torch.tensor([0.3, 1.2, 2.5, 3.6, 4.4], dtype=F64)
    w, z = _weights(5), _weights(2, 5)[1]

    _, Hz = hvp(lambda s: (torcharc.invert(curve, s, **opts) * w).sum(), s, z)
    t = torcharc.invert(curve, s, method="newton").numpy()
    expected = w.numpy() * _bezier_t_second_derivative(np.array(CONTROL), t) * z.numpy()
    np.testing.assert_allclose(Hz.numpy(), expected, rtol=HVP_RTOL[name], atol=0)
    fd = _fd_hessian(lambda s: (torcharc.invert(curve, s, **opts) * w).sum(), (s,)) @ z
    assert _relative(Hz, fd) < RTOL


@pytest.mark.parametrize("name", list(METHODS))
def test_hvp_closed_form_sqrt(name):
    """``P(t) = (t², 0)`` has ``s = t²``, ``t = √s`` and ``t'' = -¼ s^{-3/2}``."""
    opts = _options(name)
    curve = torcharc.Bezier(torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]], dtype=F64))
    s = torch.tensor([0.04, 0.25, 0.5, 0.81], dtype=F64)
    z = torch.tensor([1.0, -2.0, 0.5, 3.0], dtype=F64)

    _, Hz = hvp(lambda s: torcharc.invert(curve, s, **opts).sum(), s, z)
    expected = -0.25 * s ** -1.5 * z
    torch.testing.assert_close(Hz, expected, rtol=HVP_RTOL[name], atol=0)


# ------------------------------------------------------------------ the first order is unchanged
@pytest.mark.parametrize("name", ["newton", "ode"])
def test_first_order_backward_skips_the_speed_graph(name):
    """A first-order backward of an implicit attach never differentiates the speed at
    ``t*`` (its gradient there is exactly 0): only a differentiable backward does."""
    from torcharc.inverse import implicit

    opts = _options(name)
    calls = []
    original = implicit._Attach.backward

    def spy(ctx, grad):
        out = original(ctx, grad)
        calls.append(out[2] is not None)
        return out

    P = torch.tensor(CONTROL, dtype=F64, requires_grad=True)
    try:
        implicit._Attach.backward = staticmethod(spy)
        t = torcharc.invert(torcharc.Bezier(P), torch.tensor([1.0, 2.0], dtype=F64), **opts)
        (g,) = torch.autograd.grad(t.sum(), P, create_graph=False)
        assert calls == [False]
        t = torcharc.invert(torcharc.Bezier(P), torch.tensor([1.0, 2.0], dtype=F64), **opts)
        (g2,) = torch.autograd.grad(t.sum(), P, create_graph=True)
        assert calls == [False, True]
    finally:
        implicit._Attach.backward = original
    torch.testing.assert_close(g, g2.detach(), rtol=0, atol=0)


# ------------------------------------------------------------------ lengths by ODE
#: A fixed-step torchdiffeq solve: a smooth function of the curve, so finite differences
#: of it are clean.
RK4 = {"solver": "rk4", "solver_options": {"step_size": 0.05, "interp": "cubic"}}


@pytest.mark.parametrize("config", [methods.ODE(), methods.ODE(**RK4)],
                         ids=["torcharc", "torchdiffeq"])
def test_gradgradcheck_ode_arc_length(config):
    """``s(t)`` by ODE, second derivatives in the curve and in ``t`` (the torchdiffeq
    backend attaches ``∂s/∂t = ‖P'(t)‖`` outside its solve)."""
    P = torch.tensor(CONTROL, dtype=F64, requires_grad=True)
    t = torch.tensor([0.15, 0.6, 0.95], dtype=F64, requires_grad=True)

    def f(P, t):
        return torcharc.arc_length(torcharc.Bezier(P), t, method=config)

    assert gradgradcheck(f, (P, t), eps=1e-6, atol=1e-6, rtol=1e-5, fast_mode=True)


def test_adjoint_ode_refuses_second_derivatives():
    """torchdiffeq's adjoint backward is not differentiable: a differentiable backward
    raises instead of returning a Hessian without the solve's second-order terms; the
    first-order gradient is unchanged."""
    config = methods.ODE(adjoint=True, **RK4)
    P = torch.tensor(CONTROL, dtype=F64, requires_grad=True)
    (g,) = torch.autograd.grad(torcharc.arc_length(torcharc.Bezier(P), method=config), P)
    (ref,) = torch.autograd.grad(torcharc.arc_length(torcharc.Bezier(P), method="ode",
                                                     **RK4), P)
    torch.testing.assert_close(g, ref, rtol=1e-6, atol=1e-9)
    L = torcharc.arc_length(torcharc.Bezier(P), method=config)
    with pytest.raises(RuntimeError, match=r"second derivatives .*ODE\(adjoint=True\)"):
        torch.autograd.grad(L, P, create_graph=True)


# ------------------------------------------------------------------ closest points
@pytest.mark.parametrize("family", ["bezier", "catmull_rom", "bspline"])
def test_hessian_of_closest_points(family):
    """Regression: ``closest_point`` re-attached ``t`` by one first-order Newton step, so the
    Hessian of anything built on it was 100 % off. In the curve and the query points at
    once, with every output (point, t, s, distance) in the objective; the queries' closest
    points are interior (at an end of the curve ``t`` is constant and the gradient kinks)."""
    from torcharc.geometry import closest_point

    make = {"bezier": torcharc.Bezier, "catmull_rom": torcharc.CatmullRom,
            "bspline": lambda P: torcharc.BSpline(P, degree=3)}[family]
    w = _weights(2, 2)

    def f(P, Q):
        hit = closest_point(make(P), Q)
        return ((hit.distance ** 2).sum() + (hit.point * w).sum() + hit.t.sum()
                + hit.s.sum())

    P = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 1.0]], dtype=F64)
    Q = torch.tensor([[1.5, 0.2], [2.6, 0.1]], dtype=F64)
    with torch.no_grad():
        t = closest_point(make(P), Q).t
    assert bool(((t > 0.05) & (t < 0.95)).all())
    assert _relative(_autograd_hessian(f, (P, Q)), _fd_hessian(f, (P, Q))) < RTOL
