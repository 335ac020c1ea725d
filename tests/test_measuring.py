"""A table build makes a curve's derived data once (`torcharc.curves.measuring`): the same
table and gradients as making them at every evaluation, and nothing kept past the build."""

from __future__ import annotations

import contextlib

import pytest
import torch

import torcharc
from torcharc.arclength import table as table_module
from torcharc.curves.catmull_rom import CatmullRom
from torcharc.curves.measuring import measuring, once

F64 = torch.float64


def _waypoints(n: int = 12, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, 2, generator=g, dtype=F64).cumsum(0)


class _Counted(CatmullRom):
    """A Catmull-Rom spline that counts how often its segments are made."""

    made = 0

    def _segments_about(self, origin):
        type(self).made += 1
        return super()._segments_about(origin)


def test_a_build_makes_the_segments_once_and_an_evaluation_outside_makes_them_anew():
    curve = _Counted(_waypoints())
    _Counted.made = 0
    torcharc.ArcLengthTable(curve)
    assert _Counted.made == 1
    curve(torch.linspace(0, 1, 5, dtype=F64))
    curve.velocity(torch.linspace(0, 1, 5, dtype=F64))
    assert _Counted.made == 3


@pytest.mark.parametrize("method", ["table", "newton", "ode"])
def test_a_public_call_makes_them_once_for_all_its_work(method):
    """The entry points measure within one block: the table, the solver's evaluations and
    the points returned share one making of the segments."""
    curve = _Counted(_waypoints())
    _Counted.made = 0
    torcharc.sample_constant_speed(curve, 33, method=method)
    assert _Counted.made == 1
    _Counted.made = 0
    torcharc.arc_length(curve)
    assert _Counted.made == 1


def _without_measuring(monkeypatch):
    monkeypatch.setattr(table_module, "measuring", lambda curve: contextlib.nullcontext())


@pytest.mark.parametrize("family", ["catmull_rom", "hermite", "bezier_spline", "bezier"])
def test_the_table_and_its_gradients_are_those_of_evaluating_afresh(family, monkeypatch):
    pts = _waypoints(13)

    def make(p):
        if family == "catmull_rom":
            return torcharc.CatmullRom(p, alpha=0.5)
        if family == "hermite":
            return torcharc.Hermite(p, torch.roll(p, 1, 0) - p)
        if family == "bezier_spline":
            return torcharc.BezierSpline(p, degree=3)
        return torcharc.Bezier(p[:8])

    def run():
        p = pts.clone().requires_grad_(True)
        table = torcharc.ArcLengthTable(make(p))
        t = table.t_of_s(torch.linspace(0, 1, 17, dtype=F64), normalized=True)
        (table.length + t.sum()).backward()
        return table, t.detach(), p.grad

    kept, t_kept, g_kept = run()
    _without_measuring(monkeypatch)
    fresh, t_fresh, g_fresh = run()
    assert g_kept is not None and g_kept.abs().sum() > 0
    assert torch.equal(kept.t, fresh.t)
    torch.testing.assert_close(kept.s, fresh.s, rtol=1e-15, atol=0)
    torch.testing.assert_close(t_kept, t_fresh, rtol=0, atol=1e-15)
    torch.testing.assert_close(g_kept, g_fresh, rtol=1e-12, atol=1e-15)


def test_a_build_after_the_data_change_measures_the_new_data():
    curve = torcharc.CatmullRom(_waypoints(), learnable=True)
    before = torcharc.ArcLengthTable(curve).length
    with torch.no_grad():
        curve.points.mul_(2.0)                  # an optimiser step, in place
    after = torcharc.ArcLengthTable(curve).length
    torch.testing.assert_close(after, 2 * before, rtol=1e-12, atol=0)


def test_values_made_without_gradients_first_still_carry_them():
    """A build asks for the segments without gradients first (its layout): the value kept
    is made with them, so its samples' gradients reach the points."""
    p = _waypoints().requires_grad_(True)
    curve = torcharc.CatmullRom(p)
    with measuring(curve):
        with torch.no_grad():
            first = curve._segments()
        again = curve._segments()
    assert first is again and again.requires_grad
    assert once(curve, "segments", curve.segment_control_points) is not again


def test_inference_mode_builds_and_answers():
    curve = torcharc.CatmullRom(_waypoints())
    with torch.inference_mode():
        table = torcharc.ArcLengthTable(curve)
        t = table.t_of_s(torch.linspace(0, 1, 9, dtype=F64), normalized=True)
    expected = torcharc.ArcLengthTable(curve).t_of_s(torch.linspace(0, 1, 9, dtype=F64),
                                                     normalized=True)
    torch.testing.assert_close(t, expected, rtol=0, atol=1e-15)


def _bspline(seed: int = 3, requires_grad: bool = False) -> torcharc.BSpline:
    g = torch.Generator().manual_seed(seed)
    pts = torch.randn(11, 2, generator=g, dtype=F64).cumsum(0).requires_grad_(requires_grad)
    inner = torch.sort(torch.rand(7, generator=g, dtype=F64)).values
    knots = torch.cat([torch.zeros(4, dtype=F64), inner, torch.ones(4, dtype=F64)])
    return torcharc.BSpline(pts, degree=3, knots=knots)


@pytest.mark.parametrize(("batch", "shape"), [((), (64,)), ((3,), (3, 64)), ((3,), (64,))])
def test_a_bspline_measured_takes_each_interval_from_its_span_as_fitted_alone(batch, shape):
    """Inside a measurement a B-spline fits each knot span's velocity once and shifts it
    onto the intervals: the same polynomials as fitting every interval alone, to rounding,
    for a curve or a batch, with per-curve or shared intervals."""
    curve = _bspline()
    if batch:
        pts = curve.control_points
        curve = torcharc.BSpline(torch.stack([pts, 2 * pts, pts.flip(0)]), degree=3,
                                 knots=curve.knots)
    edges = curve.breakpoints
    g = torch.Generator().manual_seed(0)
    span = torch.randint(0, edges.shape[0] - 1, shape, generator=g)
    a, b = torch.rand(2, *shape, generator=g, dtype=F64).sort(0).values
    w = edges[span + 1] - edges[span]
    lo, hi = edges[span] + a * w, edges[span] + b * w
    alone = curve._velocity_polynomial(lo, hi)
    with measuring(curve):
        shifted = curve._velocity_polynomial(lo, hi)
    y = torch.linspace(0, 1, 7, dtype=F64)
    powers = torch.stack([y ** k for k in range(alone.shape[-1])])
    scale = alone.abs().amax()
    assert shifted.shape == alone.shape == (2, *batch, 64, 3)
    torch.testing.assert_close(shifted @ powers, alone @ powers, rtol=0, atol=1e-13 * scale)


def test_a_bspline_table_and_its_gradients_match_evaluating_afresh(monkeypatch):
    def run():
        curve = _bspline(requires_grad=True)
        table = torcharc.ArcLengthTable(curve)
        t = table.t_of_s(torch.linspace(0, 1, 17, dtype=F64), normalized=True)
        (table.length + t.sum()).backward()
        return table, t.detach(), curve.control_points.grad

    kept, t_kept, g_kept = run()
    _without_measuring(monkeypatch)
    fresh, t_fresh, g_fresh = run()
    assert g_kept is not None and g_kept.abs().sum() > 0
    torch.testing.assert_close(kept.length, fresh.length, rtol=1e-14, atol=0)
    torch.testing.assert_close(t_kept, t_fresh, rtol=0, atol=1e-13)
    torch.testing.assert_close(g_kept, g_fresh, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("degree", [5, 7, 8])
@pytest.mark.parametrize("batch", [(), (3,)])
def test_a_high_degree_bezier_fits_its_velocity_alone_or_measured(degree, batch):
    """Above the power basis's degrees the slow-point search takes a Bezier's velocity
    fitted on every interval (in a measurement too): its velocity from its control points'
    Bernstein form to a few 1e-12 of it (the power form's rounding: ~3e-14 at degree 5,
    ~4e-13 at 7, ~1e-12 at 8), for shared and per-curve intervals."""
    g = torch.Generator().manual_seed(degree)
    curve = torcharc.Bezier(torch.randn(*batch, degree + 1, 3, generator=g, dtype=F64))
    for shape in [(16,), (*batch, 16)]:
        lo, hi = torch.rand(2, *shape, generator=g, dtype=F64).sort(0).values
        y = torch.linspace(0, 1, 5, dtype=F64)
        t = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * y
        expected = curve.velocity(t.reshape(*t.shape[:-2], -1)).reshape(
            *batch, *t.shape[-2:], 3).movedim(-1, 0)
        powers = torch.stack([y ** k for k in range(degree)])
        alone = curve._search_polynomial(lo, hi)
        with measuring(curve):
            shifted = curve._search_polynomial(lo, hi)
        scale = expected.abs().amax()
        for q in (alone, shifted):
            torch.testing.assert_close(q @ powers, expected, rtol=0, atol=4e-12 * scale)
