"""``ArcLengthTable``: knots, exact knot values, interpolation order, chord tables, sizing."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from problems import (
    ALL,
    F32,
    F64,
    HARD,
    TARGETS,
    TOL,
    case_marks,
    cases,
    curve,
    default_table,
    inverted,
    reference,
    reference_for_curve,
    spacing_error,
    uniform_targets,
)

import torcharc

#: A smooth cubic with no slow point: the interpolation error is the textbook one.
SMOOTH = [[0.0, 0.0], [1.0, 2.0], [3.0, 3.0], [4.0, 0.0]]


# ---------------------------------------------------------------------------- structure
@pytest.mark.parametrize(("name", "method"), cases("table", ALL, ("table",)))
def test_default_table_structure(name, method):
    table = default_table(name)
    c = curve(name)
    K = table.size + 1
    assert table.t.shape == table.s.shape == table.speed.shape == (K,)
    assert table.length.shape == ()
    assert float(table.t[0]) == 0.0 and float(table.t[-1]) == 1.0
    assert float(table.s[0]) == 0.0 and float(table.s[-1]) == float(table.length)
    assert bool((torch.diff(table.t) >= 0).all()) and bool((torch.diff(table.s) >= 0).all())
    assert not table.t.requires_grad
    # every breakpoint of the curve is a knot: no interval straddles a joint
    knots = set(table.t.tolist())
    assert all(b in knots for b in c.breakpoints.tolist())


@pytest.mark.parametrize(("name", "method"), cases("table", ALL, ("table",)))
def test_knot_values_are_exact(name, method):
    """Integrated tables: ``s_k = s(t_k)`` to rounding, the length included."""
    table = default_table(name)
    ref = reference(name)
    err = np.abs(table.s.numpy() - ref.s(table.t.numpy())).max() / ref.length
    assert err <= TOL["length"]["table"], f"{name}: knot error {err:.2e}"


@pytest.mark.parametrize(("name", "method"), cases("knots", HARD, ("tol=1e-6",)))
def test_knot_values_exact_for_coarse_tables(name, method):
    """'Exact to rounding' holds for loosely refined tables too (the one Newton starts from):
    their s_k come from an adaptive quadrature."""
    c = curve(name)
    table = torcharc.ArcLengthTable(c, tol=float(method.split("=")[1]))
    ref = reference(name)
    err = np.abs(table.s.numpy() - ref.s(table.t.numpy())).max() / ref.length
    assert err <= TOL["length"]["table"], f"{name} {method}: knot error {err:.2e}"


@pytest.mark.parametrize("size", [64, 256])
@pytest.mark.parametrize("name", HARD)
def test_fixed_size_knot_values_are_not_the_weak_point(name, size):
    """A fixed-size table's s_k are 6-point sums over its own intervals: never less accurate
    than its interpolation between them (the spacing error, against the reference)."""
    c = curve(name)
    table = torcharc.ArcLengthTable(c, size=size)
    assert table.size == max(size, c.breakpoints.numel() - 1)
    ref = reference(name)
    knot_err = np.abs(table.s.numpy() - ref.s(table.t.numpy())).max() / ref.length
    u = torch.linspace(0.0, 1.0, TARGETS, dtype=F64)
    spacing = ref.spacing(table.t_of_s(u, normalized=True), uniform_targets(ref.length))
    assert knot_err <= max(spacing, 1e-13), f"{name}: knots {knot_err:.2e}, spacing {spacing:.2e}"


def test_cusp_is_a_knot():
    """The interior zero of ‖P'‖ is found and made a knot."""
    table = default_table("cusp")
    assert bool((table.t - 0.5).abs().min() <= 1e-12)


def test_knots_gather_where_the_curve_is_slow():
    """Adaptive sizing puts knots densely around the slow turn of ``speed_ratio_300``."""
    t = default_table("speed_ratio_300").t.numpy()
    h, mid = np.diff(t), 0.5 * (t[1:] + t[:-1])
    near = np.median(h[np.abs(mid - 0.5) < 0.02])
    far = min(h[0], h[-1])                          # the intervals at the curve's ends
    assert near < far / 3


def test_speed_attribute_matches_the_reference():
    table = default_table("bezier_degree7")
    ref = reference("bezier_degree7")
    np.testing.assert_allclose(table.speed.numpy(), ref.speed(table.t.numpy()), rtol=1e-12)


def test_batched_table():
    rng = np.random.default_rng(4)
    ctrl = rng.normal(size=(2, 3, 4, 2))
    c = torcharc.Bezier(torch.from_numpy(ctrl))
    table = torcharc.ArcLengthTable(c)
    assert table.t.shape[:-1] == (2, 3) and table.length.shape == (2, 3)
    for i, j in ((0, 0), (1, 2)):
        ref = reference_for_curve(torcharc.Bezier(torch.from_numpy(ctrl[i, j])))
        assert abs(float(table.length[i, j]) - ref.length) <= 1e-12 * ref.length
        s = torch.linspace(0, 1, 101, dtype=F64) * ref.length
        t = table.t_of_s(s.expand(2, 3, 101))[i, j]
        assert ref.spacing(t, s.numpy()) <= TOL["spacing"]["table"]


# ---------------------------------------------------------------------------- queries
def test_t_of_s_and_s_of_t_round_trip():
    """``s_of_t`` reproduces the reference at random ``t``; ``t_of_s(s_of_t(t)) = t``."""
    name = "closed_loop"
    table = default_table(name)
    ref = reference(name)
    t = torch.from_numpy(np.random.default_rng(2).uniform(0, 1, 300))
    s = table.s_of_t(t)
    assert np.abs(s.numpy() - ref.s(t.numpy())).max() <= TOL["spacing"]["table"] * ref.length
    back = table.t_of_s(s)
    assert ref.spacing(back, s.numpy()) <= TOL["spacing"]["table"]
    assert table.t_of_s(torch.tensor([0.0, float(table.length)], dtype=F64)).tolist() == [0, 1]


def test_hermite_t_of_s_is_c1_with_exact_knot_slopes():
    """At interior knots ``dt/ds`` from either side equals ``1/‖P'(t_k)‖``; linear jumps."""
    c = torcharc.Bezier(torch.tensor(SMOOTH, dtype=F64))
    ref = reference_for_curve(c)
    slopes = {}
    for interp in ("hermite", "linear"):
        table = torcharc.ArcLengthTable(c, size=16, interpolation=interp)
        sk = table.s[1:-1]
        side = []
        for offset in (-1e-7, 1e-7):
            s = (sk + offset * float(table.length)).clone().requires_grad_(True)
            (g,) = torch.autograd.grad(table.t_of_s(s).sum(), s)
            side.append(g)
        slopes[interp] = side
        exact = torch.from_numpy(1 / ref.speed(table.t[1:-1].numpy()))
        if interp == "hermite":
            torch.testing.assert_close(side[0], exact, rtol=1e-5, atol=0)
            torch.testing.assert_close(side[1], exact, rtol=1e-5, atol=0)
        else:
            assert float(((side[1] - side[0]).abs() / exact).max()) > 1e-3


@pytest.mark.parametrize("name", HARD)
def test_chord_linear_table_is_worse(name):
    """The engines' table (chords, linear, 200 intervals) against the default table."""
    chord = spacing_error(name, "chord")
    # a slow default-table run is replaced by its target (asserted by test_inverse)
    slow = bool(case_marks("spacing", name, "table"))
    hermite = TOL["spacing"]["table"] if slow else spacing_error(name, "table")
    assert chord > 10 * hermite, (chord, hermite)


@pytest.mark.parametrize("name", HARD)
def test_chord_table_is_biased_low(name):
    """Chords are shorter than arcs: every ``s_k`` of a chord table is at most ``s(t_k)``."""
    table = torcharc.ArcLengthTable(curve(name), mode="chord")
    assert table.size == 200 or table.size >= 200 - 1
    ref = reference(name)
    assert bool(np.all(table.s.numpy() <= ref.s(table.t.numpy()) * (1 + 1e-15)))
    assert float(table.length) < ref.length


# ---------------------------------------------------------------------------- sizing
def _fixed_size_errors(interpolation: str, mode: str, sizes) -> list[float]:
    c = torcharc.Bezier(torch.tensor(SMOOTH, dtype=F64))
    ref = reference_for_curve(c)
    u = torch.linspace(0, 1, TARGETS, dtype=F64)
    out = []
    for K in sizes:
        table = torcharc.ArcLengthTable(c, size=K, tol=None, mode=mode,
                                        interpolation=interpolation)
        assert table.size == K
        out.append(ref.spacing(table.t_of_s(u, normalized=True), uniform_targets(ref.length)))
    return out


@pytest.mark.parametrize(("interpolation", "mode", "order"), [
    ("hermite", "integrated", 4), ("linear", "integrated", 2), ("linear", "chord", 2)])
def test_convergence_order(interpolation, mode, order):
    """Spacing error against table size on a log-log fit: slope -4 (Hermite), -2 (linear)."""
    sizes = [8, 16, 32, 64, 128]
    errors = _fixed_size_errors(interpolation, mode, sizes)
    slope = np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert abs(slope + order) <= 0.4, (slope, errors)


@pytest.mark.parametrize("tol", [1e-6, 1e-8])
@pytest.mark.parametrize("name", ["cusp", "speed_ratio_300", "bezier_degree7", "closed_loop"])
def test_tol_knob(name, tol):
    """``tol=`` sizes the table: the spacing error lands near the requested tolerance."""
    table = torcharc.ArcLengthTable(curve(name), tol=tol)
    ref = reference(name)
    u = torch.linspace(0, 1, TARGETS, dtype=F64)
    err = ref.spacing(table.t_of_s(u, normalized=True), uniform_targets(ref.length))
    assert err <= 2 * tol
    # A tighter tolerance never takes fewer intervals, and it is met too (a slow turn's
    # graded parts may meet both with the same knots).
    tight = torcharc.ArcLengthTable(curve(name), tol=tol / 100)
    assert table.size <= tight.size
    assert ref.spacing(tight.t_of_s(u, normalized=True), uniform_targets(ref.length)) <= (
        2 * tol / 100)


def test_default_table_meets_the_table_target_everywhere():
    """A summary over the cheap problems (the slow ones run in test_inverse with marks)."""
    for name in ALL:
        if case_marks("spacing", name, "table"):
            continue
        assert spacing_error(name, "table") <= TOL["spacing"]["table"], name


# ---------------------------------------------------------------------------- float32
def test_float32_long_table_does_not_drift():
    """A float32 table of 65536 intervals keeps ``s_k`` within float32 rounding of exact."""
    c = torcharc.Helix(torch.tensor(0.6), torch.tensor(0.35), torch.tensor(3.5))
    table = torcharc.ArcLengthTable(c, size=1 << 16)
    assert table.s.dtype == F32
    L = 3.5 * math.sqrt((2 * math.pi * 0.6) ** 2 + 0.35**2)
    exact = table.t.double().numpy() * L
    assert np.abs(table.s.double().numpy() - exact).max() <= 5e-7 * L


@pytest.mark.parametrize("name", ["cusp", "closed_loop", "catmull_rom30"])
def test_float32_table(name):
    table = default_table(name, "float32")
    assert table.t.dtype == table.s.dtype == F32
    ref = reference(name)
    assert abs(float(table.length) - ref.length) <= TOL["float32"] * ref.length
    t = inverted(name, "table", "float32")
    assert ref.spacing(t, uniform_targets(ref.length)) <= TOL["float32"]


# ---------------------------------------------------------------------------- explicit
def test_table_is_an_explicit_snapshot():
    """Changing the curve's parameters leaves a built table as it was; a new one follows."""
    c = torcharc.Bezier(torch.tensor(SMOOTH, dtype=F64), learnable=True)
    table = torcharc.ArcLengthTable(c)
    before = float(table.length.detach())
    with torch.no_grad():
        c.control_points.mul_(2.0)
    assert float(table.length.detach()) == before
    assert abs(float(torcharc.ArcLengthTable(c).length.detach()) - 2 * before) <= 1e-12 * before


def test_table_gradients_reach_control_points():
    ctrl = torch.tensor(SMOOTH, dtype=F64, requires_grad=True)
    table = torcharc.ArcLengthTable(torcharc.Bezier(ctrl))
    (g,) = torch.autograd.grad(table.length, ctrl)
    ref = torch.tensor(SMOOTH, dtype=F64, requires_grad=True)
    (g_ref,) = torch.autograd.grad(torcharc.arc_length(torcharc.Bezier(ref)), ref)
    torch.testing.assert_close(g, g_ref, rtol=1e-10, atol=1e-12)


def test_a_float64_table_moved_to_float32_keeps_its_series():
    """Regression: a float64 ``"gauss"`` table moved to float32 read its lookup columns as
    a float32 table's (8 nodes an interval, not the 12 it was built with): answers 1e-5
    off. It now answers to float32's rounding."""
    q = torcharc.reparametrize(curve("speed_ratio_300"))
    moved = copy.deepcopy(q).to(torch.float32)
    u = torch.linspace(0, 1, 401, dtype=F64)
    want = q.parameter_at(u)
    got = moved.parameter_at(u.float())
    assert got.dtype == torch.float32 and moved.table.series.dtype == torch.float32
    assert float((got.double() - want).abs().max()) <= 1e-6
    t = torch.linspace(0, 1, 11, dtype=F64)
    torch.testing.assert_close(moved.table.s_of_t(t.float()).double(), q.table.s_of_t(t),
                               rtol=1e-6, atol=0.0)
