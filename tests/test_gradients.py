"""Gradients through every arc-length method, with respect to everything a curve is made of.

``torch.autograd.gradcheck`` (float64, tiny sizes) compares autograd with central finite
differences of the same function. Adaptive ODE solvers choose their steps from the data, so
their output is only piecewise smooth in the curve's parameters and finite differences of it
are noisy; gradchecks of the ODE paths therefore use the fixed-step ``rk4`` solver (a smooth
function of the inputs), and the adaptive solvers' gradients are compared with the
quadrature and Newton gradients instead, which reach the same derivative by other means.
"""

from __future__ import annotations

import contextlib
import signal
import warnings

import pytest
import torch
from torch.autograd import gradcheck
from torch.func import functional_call

import torcharc
from torcharc import methods

F64 = torch.float64

#: A fixed-step ODE: its result is a smooth function of the curve, so gradcheck applies
#: (cubic interpolation between steps, so the derivative in the targets is the exact one too).
RK4 = {"solver": "rk4", "solver_options": {"step_size": 0.05, "interp": "cubic"}}
#: gradcheck settings for the float64 checks below. Fast mode checks the Jacobian along
#: random directions (one finite difference per check instead of one per input).
CHECK = {"eps": 1e-6, "atol": 1e-6, "rtol": 1e-5, "fast_mode": True}


def _leaf(data) -> torch.Tensor:
    return torch.tensor(data, dtype=F64, requires_grad=True)


# ------------------------------------------------------------------ curves from raw tensors
# Each maker builds a curve from plain tensors, so gradcheck can perturb them: the control
# points of a batch of two Beziers, the tangents of a Hermite spline, the weights of a NURBS,
# and every parameter of a small MLPCurve (through torch.func.functional_call).
HERMITE_POINTS = torch.tensor([[0.0, 0.0], [1.0, 1.0], [2.5, 0.5]], dtype=F64)
NURBS_POINTS = torch.tensor([[0.0, 0.0], [1.0, 2.0], [2.0, -1.0], [3.0, 1.0], [4.0, 0.0]],
                            dtype=F64)


def _mlp() -> torcharc.MLPCurve:
    torch.manual_seed(3)
    return torcharc.MLPCurve(2, hidden=3, layers=2, dtype=F64)


class _Apply(torch.nn.Module):
    """``fn(curve)`` as a module, so functional_call can swap the curve's parameters."""

    def __init__(self, curve, fn) -> None:
        super().__init__()
        self.curve, self.fn = curve, fn

    def forward(self):
        return self.fn(self.curve)


MLP_NAMES = [f"curve.{n}" for n, _ in _mlp().named_parameters()]


def _with_mlp(fn, *params):
    module = _Apply(_mlp(), fn)
    return functional_call(module, dict(zip(MLP_NAMES, params, strict=True)), ())


FAMILIES = {
    "bezier_points": (lambda P: torcharc.Bezier(P),
                      lambda: (_leaf([[[0.0, 0.0], [1.0, 2.0], [3.0, 1.5], [4.0, 0.5]],
                                      [[0.0, 1.0], [1.0, -1.0], [2.0, 2.0], [3.5, 0.0]]]),)),
    "hermite_tangents": (lambda T: torcharc.Hermite(HERMITE_POINTS, T),
                         lambda: (_leaf([[1.0, 0.5], [1.5, -0.5], [1.0, 1.0]]),)),
    "nurbs_weights": (lambda w: torcharc.BSpline(NURBS_POINTS, degree=2, weights=w),
                      lambda: (_leaf([1.0, 2.0, 0.5, 1.5, 1.0]),)),
}


def _family_call(family: str, fn):
    """A function of the family's raw tensors, and those tensors."""
    if family == "mlp_parameters":
        inputs = tuple(p.detach().clone().requires_grad_(True) for p in _mlp().parameters())
        return (lambda *params: _with_mlp(fn, *params)), inputs
    make, inputs = FAMILIES[family]
    return (lambda *x: fn(make(*x))), inputs()


ALL_FAMILIES = [*FAMILIES, "mlp_parameters"]
U = torch.tensor([0.1, 0.45, 0.8], dtype=F64)
T = torch.tensor([0.15, 0.6, 0.95], dtype=F64)


# ------------------------------------------------------------------ lengths and s(t)
LENGTH_METHODS = {
    "quadrature": {},
    "table": {},
    "ode": RK4,
}


@pytest.mark.parametrize("method", list(LENGTH_METHODS))
@pytest.mark.parametrize("family", list(FAMILIES))
def test_gradcheck_total_length(family, method):
    opts = LENGTH_METHODS[method]
    f, inputs = _family_call(family, lambda c: torcharc.arc_length(c, method=method, **opts))
    assert gradcheck(f, inputs, **CHECK)


@pytest.mark.parametrize("method", list(LENGTH_METHODS))
@pytest.mark.parametrize("family", list(FAMILIES))
def test_gradcheck_s_of_t(family, method):
    opts = LENGTH_METHODS[method]
    f, inputs = _family_call(family, lambda c: torcharc.arc_length(c, T, method=method, **opts))
    assert gradcheck(f, inputs, **CHECK)


def test_gradcheck_length_mlp():
    f, inputs = _family_call("mlp_parameters", lambda c: torcharc.arc_length(c))
    assert gradcheck(f, inputs, **CHECK)


# ------------------------------------------------------------------ the table
@pytest.mark.parametrize("interpolation", ["hermite", "linear"])
@pytest.mark.parametrize("mode", ["integrated", "chord"])
@pytest.mark.parametrize("family", ["bezier_points", "nurbs_weights"])
def test_gradcheck_table_build_and_lookup(family, mode, interpolation):
    """``s_k``, ``L``, ``t(s)`` and ``s(t)`` of a fixed-size table, w.r.t. the curve and ``s``."""
    make, inputs = FAMILIES[family]
    s = _leaf([0.2, 1.1, 2.3])

    def f(x, s):
        table = torcharc.ArcLengthTable(make(x), size=12, mode=mode,
                                        interpolation=interpolation)
        return table.s, table.length, table.t_of_s(s), table.s_of_t(T)

    assert gradcheck(f, (*inputs(), s), **CHECK)


def test_gradcheck_table_lookup_mlp():
    def fn(c):
        table = torcharc.ArcLengthTable(c, size=12)
        return table.t_of_s(U, normalized=True), table.s_of_t(T)

    f, inputs = _family_call("mlp_parameters", fn)
    assert gradcheck(f, inputs, **CHECK)


# ------------------------------------------------------------------ inversion
INVERSIONS = {
    "table": {},
    "newton": {},
    "ode_shared": {"grid": "shared", **RK4},
    "ode_per_query": {"grid": "per_query", **RK4},
}


def _method(name: str) -> str:
    return "ode" if name.startswith("ode") else name


@pytest.mark.parametrize("normalized", [False, True], ids=["s", "u"])
@pytest.mark.parametrize(("family", "method"), [
    *(("bezier_points", m) for m in INVERSIONS),
    ("hermite_tangents", "table"), ("hermite_tangents", "newton")])
def test_gradcheck_invert(family, method, normalized):
    """``t(s)`` w.r.t. the curve and the targets (ODE by plain backprop through rk4)."""
    make, inputs = FAMILIES[family]
    x = _leaf([0.1, 0.45, 0.8]) if normalized else _leaf([0.3, 1.2, 2.0])

    def f(data, x):
        return torcharc.invert(make(data), x, method=_method(method), normalized=normalized,
                               **INVERSIONS[method])

    assert gradcheck(f, (*inputs(), x), **CHECK)


@pytest.mark.parametrize("method", ["newton", "table"])
def test_gradcheck_invert_nurbs_weights(method):
    f, inputs = _family_call(
        "nurbs_weights", lambda c: torcharc.invert(c, U, method=method, normalized=True))
    assert gradcheck(f, inputs, **CHECK)


def test_newton_gradient_is_implicit_not_unrolled():
    """One iteration or five: the same gradient (the iterations carry none)."""
    ctrl = _leaf([[0.0, 0.0], [1.0, 2.0], [3.0, 1.5], [4.0, 0.5]])
    grads = []
    for iterations in (1, 6):
        t = torcharc.invert(torcharc.Bezier(ctrl), U, method="newton", normalized=True,
                            max_iterations=iterations)
        grads.append(torch.autograd.grad(t.sum(), ctrl)[0])
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ reparametrize, sampling
#: Fixed-size tables keep the checks quick (the gradient does not depend on the size).
SMALL_TABLE = methods.Table(size=16)
RESAMPLING = {"table": SMALL_TABLE, "newton": methods.Newton(table=SMALL_TABLE),
              "ode": methods.ODE(grid="per_query", **RK4)}


@pytest.mark.parametrize(("family", "method"), [
    (family, method) for family in ALL_FAMILIES for method in RESAMPLING
    # rk4 through a forward-mode MLP is slow on a CPU; its table and Newton paths are here
    if (family, method) != ("mlp_parameters", "ode")])
def test_gradcheck_sample_constant_speed(family, method):
    config = RESAMPLING[method]
    f, inputs = _family_call(
        family, lambda c: torcharc.sample_constant_speed(c, 4, method=config).points)
    assert gradcheck(f, inputs, **CHECK)


@pytest.mark.parametrize("method", ["table", "newton"])
@pytest.mark.parametrize("family", ALL_FAMILIES)
def test_gradcheck_reparametrize(family, method):
    """Points, velocities and the length of the arc-length curve ``Q(u)``."""
    def fn(c):
        q = torcharc.reparametrize(c, method=RESAMPLING[method])
        return q(U), q.velocity(U), q.length

    f, inputs = _family_call(family, fn)
    assert gradcheck(f, inputs, **CHECK)


def test_gradcheck_sample_by_spacing():
    ctrl = _leaf([[0.0, 0.0], [1.0, 2.0], [3.0, 1.5], [4.0, 0.5]])
    assert gradcheck(lambda c: torcharc.sample_constant_speed(torcharc.Bezier(c),
                                                              spacing=0.7).points,
                     (ctrl,), **CHECK)


# ------------------------------------------------------------------ the ODE adjoint
@contextlib.contextmanager
def _time_limit(seconds: int):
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


def _learnable_bezier() -> torcharc.Bezier:
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 0.5]], dtype=F64)
    return torcharc.Bezier(ctrl, learnable=True)


def _grads(curve, fn, *extra):
    out = fn(curve, *extra)
    return torch.autograd.grad(out.sum(), [curve.control_points, *extra])


def _finite_difference(fn, eps: float = 1e-6) -> torch.Tensor:
    """Central differences of ``fn(ctrl).sum()`` w.r.t. every control coordinate."""
    base = _learnable_bezier().control_points.detach()
    g = torch.zeros_like(base)
    for i in range(base.numel()):
        d = torch.zeros_like(base).flatten()
        d[i] = eps
        d = d.reshape(base.shape)
        with torch.no_grad():
            hi = fn(torcharc.Bezier(base + d)).sum()
            lo = fn(torcharc.Bezier(base - d)).sum()
        g.view(-1)[i] = (hi - lo) / (2 * eps)
    return g


def test_adjoint_length_gradients_match_finite_differences():
    """``odeint_adjoint`` with the curve's parameters visible to it (fixed-step rk4)."""
    config = methods.ODE(adjoint=True, **RK4)
    curve = _learnable_bezier()
    (g,) = _grads(curve, lambda c: torcharc.arc_length(c, T, method=config))
    expected = _finite_difference(lambda c: torcharc.arc_length(c, T, method="ode", **RK4))
    torch.testing.assert_close(g, expected, rtol=1e-6, atol=1e-7)


def test_adjoint_inversion_gradients_match_finite_differences():
    """The inversion's gradient is the implicit function's, that of the exact inverse
    whatever the solver (``adjoint=True`` changes nothing): finite differences of Newton's
    inversion (exact to rounding), not of the fixed-step solve's values, whose own
    discretisation error moves with the curve."""
    config = methods.ODE(adjoint=True, grid="shared", **RK4)
    s = torch.tensor([0.4, 1.6, 3.2], dtype=F64)
    (g,) = _grads(_learnable_bezier(), lambda c: torcharc.invert(c, s, method=config))
    expected = _finite_difference(lambda c: torcharc.invert(c, s, method="newton"))
    torch.testing.assert_close(g, expected, rtol=1e-5, atol=1e-7)


def test_adjoint_backprop_and_implicit_gradients_agree():
    """The same curve, the same targets: three independent routes to ``∂t/∂θ`` and ``∂t/∂s``.

    Adaptive dopri5 by adjoint and by backprop through the solver, and the
    implicit-function-theorem gradient of Newton's method; and ``∂L/∂θ`` by adjoint, by
    backprop and by quadrature.
    """
    s = torch.tensor([0.4, 1.6, 3.2], dtype=F64, requires_grad=True)
    opts = {"grid": "shared", "rtol": 1e-9}
    inv = {
        "adjoint": lambda c, s: torcharc.invert(c, s, method="ode", adjoint=True, **opts),
        "backprop": lambda c, s: torcharc.invert(c, s, method="ode", **opts),
        "newton": lambda c, s: torcharc.invert(c, s, method="newton"),
    }
    grads = {k: _grads(_learnable_bezier(), fn, s) for k, fn in inv.items()}
    for name in ("adjoint", "backprop"):
        # The solver controls the error of t, not of its derivatives: they agree to ~5e-7
        # of the gradients' scale (~0.3), so the absolute tolerance is 1e-6.
        for got, want in zip(grads[name], grads["newton"], strict=True):
            torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)
    lengths = {
        "adjoint": lambda c: torcharc.arc_length(c, method="ode", adjoint=True, rtol=1e-9),
        "backprop": lambda c: torcharc.arc_length(c, method="ode", rtol=1e-9),
        "quadrature": lambda c: torcharc.arc_length(c),
    }
    grads = {k: _grads(_learnable_bezier(), fn)[0] for k, fn in lengths.items()}
    for name in ("adjoint", "backprop"):
        torch.testing.assert_close(grads[name], grads["quadrature"], rtol=1e-6, atol=1e-8)


def test_adjoint_inversion_per_query_and_normalized():
    """Per-query targets and normalised targets through the adjoint.

    The time limit guards against a hang (an adjoint that re-enters the nested length solve
    at every right-hand side took minutes); it is not a speed measurement.
    """
    s = torch.tensor([0.4, 1.6, 3.2], dtype=F64, requires_grad=True)
    u = torch.tensor([0.1, 0.4, 0.8], dtype=F64, requires_grad=True)
    cases = [
        (s, {"grid": "per_query"}, {}),
        (u, {"grid": "shared", "normalized": True}, {"normalized": True}),
    ]
    with _time_limit(120):
        for x, ode_opts, newton_opts in cases:
            got = _grads(_learnable_bezier(), lambda c, x, o=ode_opts: torcharc.invert(
                c, x, method="ode", adjoint=True, rtol=1e-8, **o), x)
            want = _grads(_learnable_bezier(), lambda c, x, o=newton_opts: torcharc.invert(
                c, x, method="newton", **o), x)
            for a, b in zip(got, want, strict=True):
                torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


def test_adjoint_reaches_buffers():
    """A curve built from a network's output (a buffer that requires grad)."""
    ctrl = _leaf([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 0.5]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        L = torcharc.arc_length(torcharc.Bezier(ctrl), method="ode", adjoint=True, **RK4)
    (g,) = torch.autograd.grad(L, ctrl)
    (want,) = torch.autograd.grad(torcharc.arc_length(torcharc.Bezier(ctrl)), ctrl)
    # RK4 with h = 0.05 is accurate to ~h⁴ ≈ 1e-5 relative; a missing gradient would be 0.
    torch.testing.assert_close(g, want, rtol=1e-4, atol=1e-8)


# ------------------------------------------------------------------ degenerate curves
DEGENERATE = {
    # a cubic with a cusp at t = 1/2: P'(1/2) = 0
    "cusp": [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]],
    # a polyline whose middle segment has length 0
    "zero_segment": [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
    # every point the same: a curve of length 0
    "zero_length": [[0.5, 0.5], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]],
}


def _degenerate_outputs(curve, u):
    yield "length quadrature", torcharc.arc_length(curve)
    yield "length ode", torcharc.arc_length(curve, method="ode", rtol=1e-6)
    yield "length table", torcharc.arc_length(curve, method="table")
    yield "s(t) table", torcharc.ArcLengthTable(curve).s_of_t(u)
    for method in ("table", "newton", methods.ODE(rtol=1e-6)):
        yield f"invert {method}", torcharc.invert(curve, u, method=method, normalized=True)
    yield "sample", torcharc.sample_constant_speed(curve, 6).points
    q = torcharc.reparametrize(curve)
    yield "reparametrize", torch.cat([q(u), q.velocity(u)], -1)
    yield "constant speed loss", torcharc.losses.constant_speed_loss(curve)


@pytest.mark.parametrize("family", ["Bezier", "Polyline"])
@pytest.mark.parametrize("case", list(DEGENERATE))
def test_gradients_finite_on_degenerate_curves(case, family):
    ctrl = _leaf(DEGENERATE[case])
    u = _leaf([0.0, 0.25, 0.5, 0.75, 1.0])
    curve = getattr(torcharc, family)(ctrl)
    speed = curve.speed(torch.linspace(0, 1, 201, dtype=F64))
    if case == "cusp" and family == "Bezier":
        assert float(speed.detach().min()) < 1e-12                     # the cusp is really there
    for name, out in _degenerate_outputs(curve, u):
        assert bool(torch.isfinite(out).all()), name
        grads = torch.autograd.grad(out.sum(), (ctrl, u), allow_unused=True)
        for g in grads:
            assert g is None or bool(torch.isfinite(g).all()), name


def test_zero_length_curve_gradient_values():
    """A point has ``L = 0``; moving all control points together keeps it a point."""
    ctrl = _leaf(DEGENERATE["zero_length"])
    L = torcharc.arc_length(torcharc.Bezier(ctrl))
    (g,) = torch.autograd.grad(L, ctrl)
    assert float(L.detach()) == 0.0
    assert bool(torch.isfinite(g).all())
    # the sum over the points of the gradient is the derivative for a rigid shift: zero
    torch.testing.assert_close(g.sum(0), torch.zeros(2, dtype=F64), atol=1e-12, rtol=0)
