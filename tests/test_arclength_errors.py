"""Bad and edge input of the arc-length API: clamping, wrapping, empty shapes, zero length,
unknown methods and options, wrong dtypes and batch shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from problems import F64, PROBLEMS, SLOW, TOL, reference

import torcharc
from torcharc import methods

LENGTHS = ("quadrature", "ode", "table")
INVERSIONS = ("table", "newton", "ode")
SMOOTH = [[0.0, 0.0], [1.0, 2.0], [3.0, 1.5], [4.0, 0.0]]


def _curve() -> torcharc.Bezier:
    return torcharc.Bezier(torch.tensor(SMOOTH, dtype=F64))


def _batch(shape=(3,), seed: int = 0) -> torcharc.Bezier:
    g = torch.Generator().manual_seed(seed)
    return torcharc.Bezier(torch.randn(*shape, 4, 2, generator=g, dtype=F64))


# ---------------------------------------------------------------------------- clamping
@pytest.mark.parametrize("method", INVERSIONS)
def test_distances_outside_are_clamped(method):
    """Documented: ``s`` outside ``[0, L]`` is clamped, and so is ``u`` outside ``[0, 1]``."""
    c = _curve()
    L = float(torcharc.arc_length(c))
    inside = torcharc.invert(c, torch.tensor([0.0, 0.3 * L, L], dtype=F64), method=method)
    outside = torcharc.invert(c, torch.tensor([-1.0, -1e-3, 0.3 * L, L + 1e-3, 2 * L],
                                              dtype=F64), method=method)
    assert outside[[0, 1]].tolist() == [0.0, 0.0] and outside[[3, 4]].tolist() == [1.0, 1.0]
    assert float(outside[2]) == float(inside[1])
    u = torcharc.invert(c, torch.tensor([-0.5, 1.5], dtype=F64), method=method, normalized=True)
    assert u.tolist() == [0.0, 1.0]


@pytest.mark.parametrize("method", LENGTHS)
def test_parameters_outside_are_clamped(method):
    c = _curve()
    s = torcharc.arc_length(c, torch.tensor([-0.5, 0.0, 1.0, 1.5], dtype=F64), method=method)
    assert float(s[0]) == float(s[1]) == 0.0
    assert float(s[2]) == float(s[3])


@pytest.mark.parametrize("method", INVERSIONS)
def test_clamped_table_lookup(method):
    table = torcharc.ArcLengthTable(_curve())
    L = float(table.length)
    assert table.t_of_s(torch.tensor([-3.0, 2 * L], dtype=F64)).tolist() == [0.0, 1.0]
    assert table.s_of_t(torch.tensor([-1.0, 2.0], dtype=F64)).tolist() == [0.0, L]


# ---------------------------------------------------------------------------- wrapping
@pytest.mark.parametrize(("name", "method"), [("circle", m) for m in INVERSIONS] + [
    ("closed_loop", "table"), ("closed_loop", "newton"),
    pytest.param("closed_loop", "ode", marks=SLOW)])
def test_closed_curves_wrap(name, method):
    """``wrap=True`` on a closed curve takes ``s`` modulo ``L`` (both directions)."""
    c = PROBLEMS[name].curve()
    assert c.closed
    ref = reference(name)
    s = torch.tensor([0.1, 0.5, 0.9], dtype=F64) * ref.length
    base = torcharc.invert(c, s, method=method)
    tol = TOL["spacing"][method] * ref.length
    for shift in (1, 3, -1):
        t = torcharc.invert(c, s + shift * ref.length, method=method, wrap=True)
        np.testing.assert_allclose(ref.s(t.numpy()), ref.s(base.numpy()), atol=2 * tol)
    u = torcharc.invert(c, torch.tensor([1.25, -0.75], dtype=F64), method=method, wrap=True,
                        normalized=True)
    np.testing.assert_allclose(ref.s(u.numpy()), [0.25 * ref.length] * 2, atol=2 * tol)
    # without wrap, the same distances clamp
    assert torcharc.invert(c, s + ref.length, method=method).tolist() == [1.0, 1.0, 1.0]


@pytest.mark.parametrize("method", INVERSIONS)
def test_wrap_on_an_open_curve_clamps(method):
    c = _curve()
    assert not c.closed
    assert torcharc.invert(c, torch.tensor([100.0], dtype=F64), method=method,
                           wrap=True).tolist() == [1.0]


# ---------------------------------------------------------------------------- empty
@pytest.mark.parametrize("method", LENGTHS)
def test_no_parameters(method):
    c = _batch((2, 3))
    s = torcharc.arc_length(c, torch.zeros(0, dtype=F64), method=method)
    assert s.shape == (2, 3, 0) and s.dtype == F64


@pytest.mark.parametrize("method", INVERSIONS)
def test_no_targets(method):
    c = _batch((2, 3))
    for normalized in (False, True):
        t = torcharc.invert(c, torch.zeros(0, dtype=F64), method=method, normalized=normalized)
        assert t.shape == (2, 3, 0) and t.dtype == F64
    t = torcharc.invert(c, torch.zeros(2, 3, 0, dtype=F64), method=method)
    assert t.shape == (2, 3, 0)


def test_no_targets_in_a_table():
    table = torcharc.ArcLengthTable(_batch((2,)))
    assert table.t_of_s(torch.zeros(0, dtype=F64)).shape == (2, 0)
    assert table.s_of_t(torch.zeros(0, dtype=F64)).shape == (2, 0)


@pytest.mark.parametrize("method", LENGTHS)
def test_empty_batch_queries(method):
    c = _batch((0,))
    s = torcharc.arc_length(c, torch.linspace(0, 1, 5, dtype=F64), method=method)
    assert s.shape == (0, 5)


@pytest.mark.parametrize("method", INVERSIONS)
def test_empty_batch_inversion(method):
    c = _batch((0,))
    t = torcharc.invert(c, torch.linspace(0, 1, 5, dtype=F64), method=method, normalized=True)
    assert t.shape == (0, 5)
    points, t = torcharc.sample_constant_speed(c, 4, method=method)
    assert points.shape == (0, 4, 2) and t.shape == (0, 4)


@pytest.mark.parametrize("method", LENGTHS)
def test_empty_batch_length(method):
    """``L`` of an empty batch has shape ``(0,)``."""
    assert torcharc.arc_length(_batch((0,)), method=method).shape == (0,)


def test_empty_batch_table_and_reparametrisation():
    c = _batch((0, 2))
    assert torcharc.ArcLengthTable(c).length.shape == (0, 2)
    q = torcharc.reparametrize(c)
    assert q(torch.linspace(0, 1, 3, dtype=F64)).shape == (0, 2, 3, 2)


# ---------------------------------------------------------------------------- zero length
def _with_zero_length(learnable: bool = False) -> torcharc.Bezier:
    ctrl = torch.tensor([SMOOTH, [[1.0, -2.0]] * 4], dtype=F64)
    return torcharc.Bezier(ctrl, learnable=learnable)


@pytest.mark.parametrize("method", LENGTHS)
def test_zero_length_curve_length(method):
    """All control points equal: ``L = 0`` and ``s(t) = 0``, next to a normal curve."""
    c = _with_zero_length()
    L = torcharc.arc_length(c, method=method)
    assert float(L[1]) == 0.0 and float(L[0]) > 0
    s = torcharc.arc_length(c, torch.linspace(0, 1, 5, dtype=F64), method=method)
    assert s[1].tolist() == [0.0] * 5


@pytest.mark.parametrize("method", INVERSIONS)
def test_zero_length_curve_inversion(method):
    """Documented: a zero-length curve gives ``t = u`` (normalised) and ``t = 0`` (absolute)."""
    c = _with_zero_length()
    u = torch.tensor([0.0, 0.3, 0.5, 1.0], dtype=F64)
    t = torcharc.invert(c, u, method=method, normalized=True)
    assert t[1].tolist() == u.tolist()
    t_abs = torcharc.invert(c, u, method=method)
    assert bool(torch.isfinite(t_abs).all()) and t_abs[1].tolist() == [0.0] * 4
    single = torcharc.Bezier(torch.ones(4, 2, dtype=F64))
    assert torcharc.invert(single, u, method=method, normalized=True).tolist() == u.tolist()
    q = torcharc.reparametrize(c, method=method)
    pts = q.derivatives(u, 3)
    assert all(bool(torch.isfinite(p).all()) for p in pts)
    torch.testing.assert_close(pts[0][1], torch.tensor([[1.0, -2.0]] * 4, dtype=F64))
    _, ts = torcharc.sample_constant_speed(c, 5, method=method)
    assert bool(torch.isfinite(ts).all())


@pytest.mark.parametrize(("kind", "method"), [("length", m) for m in LENGTHS] +
                         [("invert", m) for m in INVERSIONS])
def test_zero_length_curve_gradients(kind, method):
    """Gradients stay finite (no NaN from 0/0 in the speed)."""
    c = _with_zero_length(learnable=True)
    u = torch.tensor([0.2, 0.5, 0.8], dtype=F64)
    if kind == "length":
        out = torcharc.arc_length(c, method=method).sum() + torcharc.arc_length(
            c, u, method=method).sum()
    else:
        out = torcharc.invert(c, u, method=method, normalized=True).sum()
        if method != "ode":       # (absolute targets by ODE: same code path, 10x the time)
            out = out + torcharc.invert(c, u, method=method).sum()
    (g,) = torch.autograd.grad(out, c.control_points)
    assert bool(torch.isfinite(g).all())


# ---------------------------------------------------------------------------- shapes
def test_mismatched_batch_shapes():
    c = _batch((3,))
    s = torch.zeros(2, 5, dtype=F64)
    for method in INVERSIONS:
        with pytest.raises(ValueError, match=r"batch \(3,\).*got shape \(2, 5\)"):
            torcharc.invert(c, s, method=method)
    for method in LENGTHS:
        with pytest.raises(ValueError, match=r"batch \(3,\).*got shape \(2, 5\)"):
            torcharc.arc_length(c, s, method=method)
    table = torcharc.ArcLengthTable(c)
    with pytest.raises(ValueError, match=r"batch shape \(2,\).*\(3,\)"):
        table.t_of_s(s)
    with pytest.raises(ValueError, match=r"batch shape \(2,\).*\(3,\)"):
        table.s_of_t(s)


def test_broadcasting_batch_shapes_are_accepted():
    """``(1, N)`` targets broadcast against a batch of 3 curves."""
    c = _batch((3,))
    t = torcharc.invert(c, torch.tensor([[0.25, 0.5]], dtype=F64), normalized=True)
    assert t.shape == (3, 2)


# ---------------------------------------------------------------------------- names
def test_unknown_method_names_list_the_valid_ones():
    c = _curve()
    with pytest.raises(ValueError, match=r"valid methods are \['quadrature', 'ode', 'table'\]"):
        torcharc.arc_length(c, method="newton")
    for f in (lambda m: torcharc.invert(c, [0.5], method=m),
              lambda m: torcharc.reparametrize(c, method=m),
              lambda m: torcharc.sample_constant_speed(c, 5, method=m)):
        with pytest.raises(ValueError, match=r"valid methods are \['table', 'ode', 'newton'\]"):
            f("bisection")
    with pytest.raises(ValueError, match=r"valid choices are \['integrated', 'chord'\]"):
        torcharc.ArcLengthTable(c, mode="exact")
    with pytest.raises(ValueError, match=r"valid choices are \['gauss', 'hermite', 'linear'\]"):
        torcharc.ArcLengthTable(c, interpolation="cubic")
    with pytest.raises(ValueError, match=r"unknown grid 'dense'.*'per_query'"):
        torcharc.invert(c, [0.5], method="ode", grid="dense")
    # Both backends' shared layouts answer per-curve targets (tests/test_ode.py), so that
    # is no longer an error.


def test_config_object_of_the_wrong_kind():
    with pytest.raises(TypeError, match=r"config object of type.*got Newton"):
        torcharc.arc_length(_curve(), method=methods.Newton())
    with pytest.raises(TypeError, match=r"method must be one of"):
        torcharc.invert(_curve(), [0.5], method=methods.Quadrature())


def test_config_objects_work_like_names():
    c = _curve()
    a = torcharc.invert(c, [0.5], method=methods.Newton(max_iterations=4), normalized=True)
    b = torcharc.invert(c, [0.5], method="newton", max_iterations=4, normalized=True)
    assert a.tolist() == b.tolist()
    L = torcharc.arc_length(c, method=methods.Quadrature(tol=1e-10))
    assert abs(float(L) - float(torcharc.arc_length(c))) <= 1e-10 * float(L)


def test_unknown_options_list_the_valid_ones():
    c = _curve()
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['rtol'\].*valid options are "
                                        r"\['max_intervals', 'nodes', 'tol'\]"):
        torcharc.arc_length(c, rtol=1e-3)
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['iterations'\].*valid options"):
        torcharc.invert(c, [0.5], method="table", iterations=3)
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['size'\].*'speed_floor'"):
        torcharc.invert(c, [0.5], method="ode", size=3)
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['grid'\]"):
        torcharc.reparametrize(c, method="newton", grid="shared")
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['order'\].*'nodes'"):
        torcharc.sample_constant_speed(c, 5, method="table", order=4)


# ---------------------------------------------------------------------------- dtypes
def test_integer_distances_are_rejected():
    c = _curve()
    for method in INVERSIONS:
        with pytest.raises(TypeError, match=r"s must be a floating-point tensor, got dtype "
                                            r"torch.int64"):
            torcharc.invert(c, torch.tensor([1, 2]), method=method)
        with pytest.raises(TypeError, match=r"u must be a floating-point tensor"):
            torcharc.invert(c, torch.tensor([0, 1]), method=method, normalized=True)
        with pytest.raises(TypeError, match=r"s must hold floating-point numbers.*int64"):
            torcharc.invert(c, np.array([1, 2]), method=method)
    with pytest.raises(TypeError, match=r"t must be a floating-point tensor"):
        torcharc.arc_length(c, torch.tensor([0, 1]))
    table = torcharc.ArcLengthTable(c)
    with pytest.raises(TypeError, match=r"s must be a floating-point tensor"):
        table.t_of_s(torch.tensor([1, 2]))


def test_python_numbers_and_lists_are_accepted():
    c = _curve()
    L = float(torcharc.arc_length(c))
    assert torcharc.invert(c, 0.0).shape == ()
    assert torcharc.invert(c, [0.0, L + 1.0]).tolist() == [0.0, 1.0]
    assert torcharc.arc_length(c, 1.0).shape == ()


def test_not_a_curve():
    for f in (torcharc.arc_length, lambda x: torcharc.invert(x, [0.5]),
              torcharc.ArcLengthTable, torcharc.reparametrize,
              lambda x: torcharc.sample_constant_speed(x, 4)):
        with pytest.raises(TypeError, match=r"curve must be a torcharc.Curve, got Tensor"):
            f(torch.zeros(4, 2))


# ---------------------------------------------------------------------------- table options
def test_table_option_errors():
    c = _curve()
    with pytest.raises(ValueError, match=r"tol applies to mode='integrated' only"):
        torcharc.ArcLengthTable(c, mode="chord", tol=1e-6)
    with pytest.raises(ValueError, match=r"tol must be a positive number, got -1"):
        torcharc.ArcLengthTable(c, tol=-1.0)
    with pytest.raises(ValueError, match=r"tol must be a positive number"):
        torcharc.ArcLengthTable(c, tol=math.nan)
    with pytest.raises(ValueError, match=r"size must be >= 1, got 0"):
        torcharc.ArcLengthTable(c, size=0)
    with pytest.raises(TypeError, match=r"size must be an int, got float"):
        torcharc.ArcLengthTable(c, size=10.0)
    with pytest.raises(ValueError, match=r"must have shape \(N,\) or \(\*batch, N\), got a scalar"):
        torcharc.ArcLengthTable(c).t_of_s(torch.tensor(1.0, dtype=F64))


# ---------------------------------------------------------------------------- sampling
def test_sampling_argument_errors():
    c = _curve()
    with pytest.raises(ValueError, match=r"exactly one of n .* and spacing"):
        torcharc.sample_constant_speed(c)
    with pytest.raises(ValueError, match=r"exactly one of n .* and spacing"):
        torcharc.sample_constant_speed(c, 5, spacing=0.1)
    with pytest.raises(ValueError, match=r"n must be >= 2, got 1"):
        torcharc.sample_constant_speed(c, 1)
    with pytest.raises(TypeError, match=r"n must be an int"):
        torcharc.sample_constant_speed(c, 5.0)
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match=r"spacing must be positive and finite"):
            torcharc.sample_constant_speed(c, spacing=bad)


def test_reparametrised_derivative_order_limit():
    q = torcharc.reparametrize(_curve())
    with pytest.raises(ValueError, match=r"derivatives up to order 3"):
        q.derivatives(torch.tensor([0.5], dtype=F64), 4)


# ---------------------------------------------------------------------------- devices
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_targets_on_another_device():
    c = _curve()
    with pytest.raises(ValueError, match=r"s is on cuda.*but the curve is on cpu"):
        torcharc.invert(c, torch.tensor([0.5], dtype=F64, device="cuda"))
