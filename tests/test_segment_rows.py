"""Piecewise Bezier curves of different segment counts stacked in one batch (the groups a
ragged batch's table is built on): each curve evaluated exactly as alone."""

from __future__ import annotations

import pytest
import torch

import torcharc
from torcharc.arclength.gauss import speed_at_intervals
from torcharc.curves.segment_rows import SegmentRows, merge_key

F64 = torch.float64
COUNTS = (5, 8, 6, 7)


def _rand(*shape, seed, dtype=F64):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=dtype)


FAMILIES = {
    "quadratic": lambda m, i: torcharc.BezierSpline(_rand(2 * m, 2, seed=i), degree=2,
                                                    closed=True),
    "cubic": lambda m, i: torcharc.BezierSpline(_rand(3 * m + 1, 3, seed=i)),
    "catmull_rom": lambda m, i: torcharc.CatmullRom(_rand(m + 2, 2, seed=i), alpha=0.5),
    "hermite": lambda m, i: torcharc.Hermite(_rand(m + 1, 2, seed=i),
                                             _rand(m + 1, 2, seed=50 + i)),
    "polyline": lambda m, i: torcharc.Polyline(_rand(m + 1, 2, seed=i)),
}


def _alone(family):
    return [FAMILIES[family](m, i) for i, m in enumerate(COUNTS)]


def _stacked(curves):
    return SegmentRows.stack([torcharc.BezierSpline(c.control_points.unsqueeze(0),
                                                    degree=c.degree, closed=c.closed)
                              if isinstance(c, torcharc.BezierSpline) else _batched(c)
                              for c in curves])


def _batched(curve):
    """``curve`` as a batch of one (its tensors with a leading axis of 1)."""
    if isinstance(curve, torcharc.CatmullRom):
        return torcharc.CatmullRom(curve.points.unsqueeze(0), alpha=curve.alpha)
    if isinstance(curve, torcharc.Hermite):
        return torcharc.Hermite(curve.points.unsqueeze(0), curve.tangents.unsqueeze(0))
    return torcharc.Polyline(curve.points.unsqueeze(0))


@pytest.mark.parametrize("family", list(FAMILIES))
def test_each_curve_is_evaluated_exactly_as_alone(family):
    alone = _alone(family)
    rows = _stacked(alone)
    assert rows.batch_shape == (len(COUNTS),)
    assert rows.counts.tolist() == [a.num_segments for a in alone]
    # Breakpoints: each curve's own k/m, then 1.0 (zero-width pieces).
    for b, a in zip(rows.breakpoints, alone, strict=True):
        m = a.num_segments
        torch.testing.assert_close(b[: m + 1], a.breakpoints, rtol=0, atol=0)
        assert (b[m + 1:] == 1).all()
    # Per-curve parameters, joints and ends included: the very values of each curve alone.
    t = torch.rand(len(COUNTS), 40, generator=torch.Generator().manual_seed(1), dtype=F64)
    t = torch.cat([t, torch.stack([a.breakpoints[[0, 1, -2, -1]] for a in alone])], -1)
    for k, d in enumerate(rows.derivatives(t, 3)):
        for i, a in enumerate(alone):
            torch.testing.assert_close(d[i], a.derivatives(t[i:i + 1], 3)[k][0], rtol=0,
                                       atol=0)
    # Shared parameters: the same to rounding.
    shared = torch.linspace(0, 1, 33, dtype=F64)
    for k, d in enumerate(rows.derivatives(shared, 2)):
        torch.testing.assert_close(d, torch.stack([a.derivatives(shared, 2)[k] for a in alone]),
                                   rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_interval_speeds_of_rows_and_of_the_batch_agree_with_each_curve_alone(family):
    alone = _alone(family)
    rows = _stacked(alone)
    edges = rows.breakpoints
    lo, hi = edges[..., :-1], edges[..., 1:]
    nodes = torch.tensor([0.0, 0.3, 1.0], dtype=F64)
    speeds = speed_at_intervals(rows, lo, hi, nodes)
    for i, a in enumerate(alone):
        m = a.num_segments
        own = speed_at_intervals(_batched(a) if not isinstance(a, torcharc.BezierSpline) else
                                 torcharc.BezierSpline(a.control_points.unsqueeze(0),
                                                       degree=a.degree, closed=a.closed),
                                 lo[i:i + 1, :m], hi[i:i + 1, :m], nodes)
        torch.testing.assert_close(speeds[i, :m], own[0], rtol=0, atol=0)
    # A batch of some rows (and rows of those) reads the same coefficients.
    index = torch.tensor([3, 0, 3])
    picked = rows.rows(index)
    torch.testing.assert_close(speed_at_intervals(picked, lo[index], hi[index], nodes),
                               speeds[index], rtol=0, atol=0)
    again = picked.rows(torch.tensor([1]))
    torch.testing.assert_close(again.derivatives(lo[[0]], 1)[1][0],
                               rows.derivatives(lo, 1)[1][0], rtol=0, atol=0)


def test_velocity_coefficients_made_without_gradients_still_carry_them():
    """A table lays out its knots without gradients first: the coefficients it keeps must
    not lose the gradient of the later, differentiable speed samples."""
    alone = _alone("cubic")
    data = [a.control_points.detach().clone().requires_grad_(True) for a in alone]
    rows = SegmentRows.stack([torcharc.BezierSpline(d.unsqueeze(0)) for d in data])
    edges = rows.breakpoints
    nodes = torch.tensor([0.5], dtype=F64)
    with torch.no_grad():
        speed_at_intervals(rows, edges[..., :-1], edges[..., 1:], nodes)
    real = edges[..., 1:] > edges[..., :-1]               # the padded pieces are zero-width
    speeds = speed_at_intervals(rows, edges[..., :-1], edges[..., 1:], nodes)
    (speeds * real.unsqueeze(-1)).sum().backward()
    for d, a in zip(data, alone, strict=True):
        ref = a.control_points.detach().clone().requires_grad_(True)
        e = a.breakpoints
        speed_at_intervals(torcharc.BezierSpline(ref), e[:-1], e[1:], nodes).sum().backward()
        torch.testing.assert_close(d.grad, ref.grad, rtol=1e-14, atol=1e-14)


def test_merge_keys_group_one_family_degree_and_factor_of_two():
    def spline(m, degree=2, closed=True, dtype=F64):
        n = degree * m + (0 if closed else 1)
        return torcharc.BezierSpline(_rand(2, n, 2, seed=m, dtype=dtype), degree=degree,
                                     closed=closed)

    assert merge_key(spline(5)) == merge_key(spline(8)) != merge_key(spline(9))
    assert merge_key(spline(4)) != merge_key(spline(5))
    assert merge_key(spline(5)) != merge_key(spline(6, closed=False))
    assert merge_key(spline(6, degree=3)) != merge_key(spline(6))
    assert merge_key(spline(6, dtype=torch.float16)) is None
    rational = torcharc.RationalBezierSpline(_rand(2, 6, 2, seed=0), torch.ones(2, 6,
                                                                                dtype=F64),
                                             degree=2, closed=True)
    assert merge_key(rational) is None
    assert merge_key(torcharc.BSpline(_rand(2, 6, 2, seed=0))) is None


def test_a_ragged_table_measures_buckets_of_like_sizes_together():
    sizes = (5, 6, 7, 8, 8, 3, 17)
    data = [_rand(2 * m, 2, seed=i) for i, m in enumerate(sizes)]
    curve = torcharc.BezierSpline.ragged(data, degree=2, closed=True)
    table = torcharc.RaggedArcLengthTable(curve)
    # Buckets {5, 6, 7, 8} in one part, {3} and {17} alone.
    assert curve.extra_repr().endswith("buckets=6")
    assert len(table.parts) == 3
    stacked = [p.curve for p in table.parts if isinstance(p.curve, SegmentRows)]
    assert len(stacked) == 1 and stacked[0].counts.sort().values.tolist() == [5, 6, 7, 8, 8]
    u = torch.linspace(0, 1, 101, dtype=F64)
    t = table.t_of_s(u, normalized=True)
    for i, d in enumerate(data):
        alone = torcharc.ArcLengthTable(torcharc.BezierSpline(d, degree=2, closed=True))
        torch.testing.assert_close(table.length[i], alone.length, rtol=1e-14, atol=0)
        torch.testing.assert_close(t[i], alone.t_of_s(u, normalized=True), rtol=0, atol=1e-14)
    # The parts' curves are gathered again after a move, and the table still answers.
    moved = table.to(torch.float32)
    curve32 = curve.to(torch.float32)
    torcharc.methods.check_table(moved, curve32)
    assert moved.t_of_s(u.float(), normalized=True).dtype == torch.float32


def test_inference_mode_builds_the_stacked_table():
    data = [_rand(2 * m, 2, seed=i) for i, m in enumerate((5, 7))]
    curve = torcharc.BezierSpline.ragged(data, degree=2, closed=True)
    with torch.inference_mode():
        points, t = torcharc.sample_constant_speed(curve, 9)
    ref = torcharc.sample_constant_speed(torcharc.BezierSpline(data[1], degree=2,
                                                               closed=True), 9)
    torch.testing.assert_close(t[1], ref.t, rtol=0, atol=1e-14)


def test_a_ragged_table_reports_each_curves_error_ratio_as_alone():
    data = [_rand(2 * m, 2, seed=i) for i, m in enumerate((5, 7, 3, 12))]
    curve = torcharc.BezierSpline.ragged(data, degree=2, closed=True)
    table = torcharc.RaggedArcLengthTable(curve)
    alone = torch.stack([torcharc.ArcLengthTable(torcharc.BezierSpline(
        d, degree=2, closed=True)).error_ratio for d in data])
    assert table.error_ratio.shape == (4,) and (table.error_ratio <= 1).all()
    torch.testing.assert_close(table.error_ratio, alone, rtol=1e-12, atol=0)
    assert torcharc.RaggedArcLengthTable(curve, size=16).error_ratio is None


@pytest.mark.parametrize("options", [{"size": 16}, {"size": 24, "tol": 1e-6},
                                     {"mode": "chord", "size": 40}])
def test_a_table_from_a_given_size_keeps_buckets_apart(options):
    """A fixed-size (or size-started) table spreads its intervals over the batch's pieces:
    stacked with longer curves, a curve would get fewer of its own. Each curve's knots are
    the ones it has alone."""
    data = [_rand(2 * m, 2, seed=i) for i, m in enumerate((5, 6, 8))]
    curve = torcharc.BezierSpline.ragged(data, degree=2, closed=True)
    table = torcharc.RaggedArcLengthTable(curve, **options)
    assert len(table.parts) == 3
    u = torch.linspace(0, 1, 51, dtype=F64)
    t = table.t_of_s(u, normalized=True)
    for i, d in enumerate(data):
        alone = torcharc.ArcLengthTable(torcharc.BezierSpline(d, degree=2, closed=True),
                                        **options)
        torch.testing.assert_close(t[i], alone.t_of_s(u, normalized=True), rtol=0,
                                   atol=1e-14)
