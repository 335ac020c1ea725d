"""``arc_length``: lengths and ``s(t)`` by quadrature, ODE and table against the references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from problems import (
    ALL,
    F32,
    F64,
    HARD,
    PROBLEMS,
    TOL,
    cases,
    curve,
    cusp_closed_form_s,
    default_table,
    mp_quad_s,
    reference,
    segments_of,
)

import torcharc

LENGTHS = ("quadrature", "ode", "table")


def _rel(a, b) -> float:
    return abs(float(a) - b) / abs(b)


# ---------------------------------------------------------------------------- references
def test_cusp_reference_matches_closed_form():
    t = np.linspace(0.0, 1.0, 2001)
    ref = reference("cusp")
    assert abs(ref.length - (2 * math.sqrt(2) - 1)) <= 1e-15
    assert np.abs(ref.s(t) - cusp_closed_form_s(t)).max() <= TOL["reference"] * ref.length


@pytest.mark.parametrize("name", HARD)
def test_reference_matches_direct_mpmath(name):
    """The anchored reference equals one ``mpmath.quad`` from 0 at random ``t``."""
    ref = reference(name)
    seg = segments_of(PROBLEMS[name].curve())
    for t in np.random.default_rng(1).uniform(0.0, 1.0, 1):
        assert abs(ref.s(np.array([t]))[0] - mp_quad_s(seg, t)) <= TOL["reference"] * ref.length
    assert ref.s(np.array([0.0, 1.0])).tolist() == [0.0, ref.length]


def test_polyline_and_collinear_closed_forms_match_mpmath():
    """The closed forms agree with the mpmath reference built from control points."""
    from problems import piecewise_reference

    for name in ("polyline", "collinear_bezier", "line"):
        exact = reference(name)
        mp_ref = piecewise_reference(segments_of(PROBLEMS[name].curve()))
        t = np.linspace(0, 1, 101)
        assert abs(mp_ref.length - exact.length) <= 1e-14 * exact.length
        assert np.abs(mp_ref.s(t) - exact.s(t)).max() <= 1e-14 * exact.length


# ---------------------------------------------------------------------------- lengths
@pytest.mark.parametrize(("name", "method"), cases("length", ALL, LENGTHS))
def test_length(name, method):
    c = curve(name)
    opts = {"table": default_table(name)} if method == "table" else {}
    L = torcharc.arc_length(c, method=method, **opts)
    assert L.shape == () and L.dtype == F64
    err = _rel(L, reference(name).length)
    assert err <= TOL["length"][method], f"{name}/{method}: length error {err:.2e}"


@pytest.mark.parametrize(("name", "method"), cases("length", ALL, ("newton",)))
def test_length_of_newton_path(name, method):
    """The length a Newton reparametrisation works with (its table's integrals)."""
    q = torcharc.reparametrize(curve(name), method="newton")
    err = _rel(q.length, reference(name).length)
    assert err <= TOL["length"]["newton"], f"{name}/newton: length error {err:.2e}"


@pytest.mark.parametrize(("name", "method"),
                         cases("float32_length", ALL, LENGTHS, "float32"))
def test_length_float32(name, method):
    L = torcharc.arc_length(curve(name, "float32"), method=method)
    assert L.dtype == F32 and bool(torch.isfinite(L))
    err = _rel(L, reference(name).length)
    assert err <= TOL["float32"], f"{name}/{method} float32: length error {err:.2e}"


# ---------------------------------------------------------------------------- s(t)
@pytest.mark.parametrize(("name", "method"), cases("s_of_t", ALL, LENGTHS))
def test_s_of_t(name, method):
    """``s(t)`` at random ``t`` (and the breakpoints) against the reference."""
    c = curve(name)
    rng = np.random.default_rng(7)
    t = np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 40), c.breakpoints.numpy()])
    opts = {"table": default_table(name)} if method == "table" else {}
    s = torcharc.arc_length(c, torch.from_numpy(t), method=method, **opts)
    ref = reference(name)
    assert s.shape == t.shape
    err = np.abs(s.numpy() - ref.s(t)).max() / ref.length
    tol = TOL["length"][method] if method != "table" else TOL["spacing"]["table"]
    assert err <= tol, f"{name}/{method}: s(t) error {err:.2e}"
    assert float(s[0]) == 0.0


@pytest.mark.parametrize("method", LENGTHS)
def test_s_of_t_is_monotone(method):
    name = "cusp"
    t = torch.linspace(0, 1, 501, dtype=F64)
    s = torcharc.arc_length(curve(name), t, method=method)
    assert bool((torch.diff(s) >= 0).all())


# ---------------------------------------------------------------------------- batches
@pytest.mark.parametrize("method", LENGTHS)
def test_batch_shapes_and_values(method):
    """A ``(2, 3)`` batch of Beziers: each length equals the curve's own reference."""
    rng = np.random.default_rng(9)
    ctrl = rng.normal(size=(2, 3, 5, 2))
    c = torcharc.Bezier(torch.from_numpy(ctrl))
    L = torcharc.arc_length(c, method=method)
    assert L.shape == (2, 3)
    from problems import reference_for_curve

    for i in range(2):
        for j in range(3):
            ref = reference_for_curve(torcharc.Bezier(torch.from_numpy(ctrl[i, j])))
            assert _rel(L[i, j], ref.length) <= TOL["length"][method]
    t_shared = torch.linspace(0, 1, 7, dtype=F64)
    assert torcharc.arc_length(c, t_shared, method=method).shape == (2, 3, 7)
    t_batched = torch.rand(2, 3, 4, dtype=F64)
    s = torcharc.arc_length(c, t_batched, method=method)
    assert s.shape == (2, 3, 4)
    assert torcharc.arc_length(c, 0.5, method=method).shape == (2, 3)


def test_batched_lengths_of_different_families():
    """Circles of a batch of radii: ``2πr`` each; helices ``turns·sqrt((2πr)² + pitch²)``."""
    r = torch.tensor([1e-3, 0.5, 2.0, 1e3], dtype=F64)
    for method in LENGTHS:
        L = torcharc.arc_length(torcharc.Circle(r), method=method)
        torch.testing.assert_close(L, 2 * math.pi * r, rtol=TOL["length"][method], atol=0)
    h = torcharc.Helix(r, torch.tensor([0.1, 1.0, 3.0, 0.0], dtype=F64), 2.5)
    for method in LENGTHS:
        L = torcharc.arc_length(h, method=method)
        torch.testing.assert_close(L, h.exact_length(), rtol=TOL["length"][method], atol=0)


# ---------------------------------------------------------------------------- gradients
def _tiny() -> torch.Tensor:
    return torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 1.5]], dtype=F64, requires_grad=True)


@pytest.mark.parametrize("method", LENGTHS)
def test_gradcheck_length(method):
    atol = 1e-5 if method == "ode" else 1e-8

    def f(ctrl):
        return torcharc.arc_length(torcharc.Bezier(ctrl), method=method)

    assert torch.autograd.gradcheck(f, (_tiny(),), eps=1e-6, atol=atol, rtol=1e-4)


@pytest.mark.parametrize("method", LENGTHS)
def test_gradcheck_s_of_t(method):
    t = torch.tensor([0.15, 0.6, 0.95], dtype=F64)
    atol = 1e-5 if method == "ode" else 1e-8

    def f(ctrl):
        return torcharc.arc_length(torcharc.Bezier(ctrl), t, method=method)

    assert torch.autograd.gradcheck(f, (_tiny(),), eps=1e-6, atol=atol, rtol=1e-4)


@pytest.mark.parametrize("method", LENGTHS)
def test_length_gradient_closed_forms(method):
    """``∂L/∂P_k`` of a polyline is the difference of the unit vectors of its two segments;
    ``∂(2πr)/∂r = 2π``."""
    pts = torch.from_numpy(PROBLEMS["polyline"].data).clone().requires_grad_(True)
    (g,) = torch.autograd.grad(torcharc.arc_length(torcharc.Polyline(pts), method=method), pts)
    d = np.diff(PROBLEMS["polyline"].data, axis=0)
    unit = d / np.linalg.norm(d, axis=1, keepdims=True)
    expected = np.zeros_like(PROBLEMS["polyline"].data)
    expected[:-1] -= unit
    expected[1:] += unit
    np.testing.assert_allclose(g.numpy(), expected, atol=1e-9)
    r = torch.tensor(1.3, dtype=F64, requires_grad=True)
    (gr,) = torch.autograd.grad(torcharc.arc_length(torcharc.Circle(r), method=method), r)
    assert abs(float(gr) - 2 * math.pi) <= 1e-9


@pytest.mark.parametrize("method", LENGTHS)
def test_gradients_finite_at_cusp(method):
    ctrl = torch.from_numpy(PROBLEMS["cusp"].data).clone().requires_grad_(True)
    c = torcharc.Bezier(ctrl)
    L = torcharc.arc_length(c, method=method)
    s = torcharc.arc_length(c, torch.tensor([0.25, 0.5, 0.75], dtype=F64), method=method)
    (g,) = torch.autograd.grad(L + s.sum(), ctrl)
    assert bool(torch.isfinite(g).all())
