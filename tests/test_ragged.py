"""Ragged batches: curves of one family with different sizes, in one batch, as if alone."""

from __future__ import annotations

import inspect

import pytest
import torch

import torcharc
from torcharc.curves.ragged import RaggedCurve

F64 = torch.float64
SIZES = (3, 5, 3, 8, 1)


def _rand(*shape, seed):
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=F64)


# name: build(per-curve list of point counts m) -> (ragged curve, [curve alone])
def _bezier_spline(sizes, closed=False):
    data = [_rand(2 * m + (0 if closed else 1), 2, seed=i) for i, m in enumerate(sizes)]
    return (torcharc.BezierSpline.ragged(data, degree=2, closed=closed),
            [torcharc.BezierSpline(d, degree=2, closed=closed) for d in data])


def _catmull_rom(sizes):
    data = [_rand(m + 2, 3, seed=i) for i, m in enumerate(sizes)]
    return (torcharc.CatmullRom.ragged(data, alpha=0.5),
            [torcharc.CatmullRom(d, alpha=0.5) for d in data])


def _polyline(sizes):
    data = [_rand(m + 1, 2, seed=i) for i, m in enumerate(sizes)]
    return (torcharc.Polyline.ragged(data, closed=True),
            [torcharc.Polyline(d, closed=True) for d in data])


def _hermite(sizes):
    pts = [_rand(m + 1, 2, seed=i) for i, m in enumerate(sizes)]
    tan = [_rand(m + 1, 2, seed=100 + i) for i, m in enumerate(sizes)]
    return (torcharc.Hermite.ragged(pts, tan),
            [torcharc.Hermite(p, v) for p, v in zip(pts, tan, strict=True)])


def _bspline(sizes):
    data = [_rand(m + 3, 2, seed=i) for i, m in enumerate(sizes)]
    return torcharc.BSpline.ragged(data), [torcharc.BSpline(d) for d in data]


def _rational(sizes):
    data = [_rand(2 * m + 1, 2, seed=i) for i, m in enumerate(sizes)]
    weights = [_rand(2 * m + 1, seed=50 + i).abs() + 0.5 for i, m in enumerate(sizes)]
    return (torcharc.RationalBezierSpline.ragged(data, weights, degree=2),
            [torcharc.RationalBezierSpline(d, w, degree=2)
             for d, w in zip(data, weights, strict=True)])


FAMILIES = {"bezier_spline": _bezier_spline, "closed_bezier_spline":
            lambda s: _bezier_spline(s, closed=True), "catmull_rom": _catmull_rom,
            "polyline": _polyline, "hermite": _hermite, "bspline": _bspline,
            "rational": _rational}


@pytest.fixture(params=list(FAMILIES))
def ragged(request):
    return FAMILIES[request.param](SIZES)


def test_a_list_of_sizes_is_one_batch_evaluated_as_each_curve_alone(ragged):
    curve, alone = ragged
    assert isinstance(curve, RaggedCurve) and curve.batch_shape == (len(SIZES),)
    t = torch.linspace(0, 1, 17, dtype=F64)
    per_curve = torch.rand(len(SIZES), 6, dtype=F64, generator=torch.Generator().manual_seed(9))
    for k, d in enumerate(curve.derivatives(t, 2)):
        torch.testing.assert_close(d, torch.stack([a.derivatives(t, 2)[k] for a in alone]))
    for k, d in enumerate(curve.derivatives(per_curve, 2)):
        rows = [a.derivatives(per_curve[i], 2)[k] for i, a in enumerate(alone)]
        torch.testing.assert_close(d, torch.stack(rows))
    assert curve.closed == alone[0].closed
    torch.testing.assert_close(curve.num_segments,
                               torch.tensor([a.breakpoints.shape[-1] - 1 for a in alone]))


@pytest.mark.parametrize("method", ["quadrature", "table", "ode"])
def test_lengths_are_each_curve_alone(ragged, method):
    curve, alone = ragged
    L = torcharc.arc_length(curve, method=method)
    assert L.shape == (len(SIZES),)
    same = torch.stack([torcharc.arc_length(a, method=method) for a in alone])
    torch.testing.assert_close(L, same, rtol=1e-12, atol=0)
    exact = torch.stack([torcharc.arc_length(a) for a in alone])
    torch.testing.assert_close(L, exact, rtol=1e-8, atol=0)


@pytest.mark.parametrize("method,tol", [("table", 1e-9), ("newton", 1e-12), ("ode", 1e-7)])
def test_inversion_is_each_curve_alone_shared_and_per_curve(ragged, method, tol):
    curve, alone = ragged
    u = torch.linspace(0, 1, 33, dtype=F64)
    t = torcharc.invert(curve, u, normalized=True, method=method)
    assert t.shape == (len(SIZES), 33)
    L = torch.stack([torcharc.arc_length(a) for a in alone])
    s = torch.stack([torcharc.arc_length(a, t[i]) for i, a in enumerate(alone)])
    assert float(((s - u * L[:, None]).abs() / L[:, None]).max()) < tol
    targets = u * L[:, None] * 0.9                         # per-curve absolute distances
    t2 = torcharc.invert(curve, targets, method=method)
    s2 = torch.stack([torcharc.arc_length(a, t2[i]) for i, a in enumerate(alone)])
    assert float(((s2 - targets).abs() / L[:, None]).max()) < tol


def test_constant_speed_samples_table_and_gradients_reach_each_curves_own_points():
    data = [_rand(2 * m + 1, 2, seed=i).requires_grad_(True) for i, m in enumerate(SIZES)]
    curve = torcharc.BezierSpline.ragged(data, degree=2)
    table = torcharc.RaggedArcLengthTable(curve)
    assert table.length.shape == (len(SIZES),) and table.size.shape == (len(SIZES),)
    points, t = torcharc.sample_constant_speed(curve, 16, table=table)
    assert points.shape == (len(SIZES), 16, 2)
    points.square().sum().backward()
    for i, d in enumerate(data):
        alone = d.detach().clone().requires_grad_(True)
        p, _ = torcharc.sample_constant_speed(torcharc.BezierSpline(alone, degree=2), 16,
                                              method="newton")
        p.square().sum().backward()
        torch.testing.assert_close(d.grad, alone.grad, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(points[i], p.detach(), rtol=0, atol=1e-8)


def test_packed_form_equals_the_list_form():
    data = [_rand(2 * m + 1, 2, seed=i) for i, m in enumerate(SIZES)]
    counts = torch.tensor([len(d) for d in data])
    offsets = torch.cat([torch.zeros(1, dtype=torch.int64), counts.cumsum(0)])
    packed = torcharc.BezierSpline.from_packed(torch.cat(data), offsets, degree=2)
    listed = torcharc.BezierSpline.ragged(data, degree=2)
    t = torch.linspace(0, 1, 9, dtype=F64)
    torch.testing.assert_close(packed(t), listed(t))
    torch.testing.assert_close(packed.curve(3)(t), torcharc.BezierSpline(data[3], degree=2)(t))


def test_per_curve_closed_flags_and_motion_on_a_ragged_batch():
    data = [_rand(2 * m + (0 if c else 1), 3, seed=i)
            for i, (m, c) in enumerate(zip(SIZES, (True, False, True, True, False),
                                           strict=True))]
    flags = [len(d) % 2 == 0 for d in data]
    curve = torcharc.BezierSpline.ragged(data, degree=2, closed=flags)
    assert not curve.closed
    for i, flag in enumerate(flags):
        assert curve.curve(i).closed == flag
    anim = torcharc.animate(curve, torcharc.Ease(1.0), fps=4)
    assert anim.positions.shape == (len(SIZES), 5, 3)
    frame = torcharc.geometry.rotation_minimizing_frame(curve, torch.linspace(0, 1, 5,
                                                                              dtype=F64))
    assert torch.isfinite(frame.normal).all()
    closest = torcharc.geometry.closest_point(curve, _rand(len(SIZES), 2, 3, seed=7))
    assert closest.t.shape == (len(SIZES), 2)


def test_ragged_errors():
    with pytest.raises(ValueError, match=r"control_points\[1\] has rows of shape \(3,\), but "
                                         r"control_points\[0\] has \(2,\)"):
        torcharc.BezierSpline.ragged([torch.zeros(3, 2), torch.zeros(5, 3)], degree=2)
    with pytest.raises(ValueError, match=r"control_points\[0\] must have 2 dimension"):
        torcharc.BezierSpline.ragged([torch.zeros(2, 3, 2)], degree=2)
    with pytest.raises(ValueError, match="curve 1 of the ragged batch: .*must number degree·m"):
        torcharc.BezierSpline.ragged([torch.zeros(3, 2), torch.zeros(4, 2)], degree=2)
    # A curve's own error names it and its own shape, not its bucket's stacked one.
    with pytest.raises(ValueError, match=r"curve 2 of the ragged batch: points needs at least 2 "
                                         r"points .* got shape \(1, 2\)"):
        torcharc.CatmullRom.ragged([torch.zeros(4, 2), torch.rand(3, 2), torch.zeros(1, 2)])
    with pytest.raises(ValueError, match=r"offsets of control_points must rise from 0 to"):
        torcharc.BezierSpline.from_packed(torch.zeros(6, 2), torch.tensor([0, 3, 7]), degree=2)
    with pytest.raises(TypeError, match="offsets of control_points must be an integer tensor"):
        torcharc.BezierSpline.from_packed(torch.zeros(6, 2), [0, 3, 6], degree=2)
    with pytest.raises(ValueError, match=r"closed must be a bool or a list of 2 bools"):
        torcharc.BezierSpline.ragged([torch.zeros(4, 2), torch.zeros(6, 2)], degree=2,
                                     closed=[True])
    with pytest.raises(TypeError, match="tangents must be a list of per-curve tensors"):
        torcharc.Hermite.ragged([torch.zeros(3, 2), torch.zeros(4, 2)], torch.zeros(3, 2))
    other = torcharc.BezierSpline.ragged([torch.rand(3, 2), torch.rand(5, 2)], degree=2)
    curve = torcharc.BezierSpline.ragged([torch.rand(3, 2), torch.rand(5, 2)], degree=2)
    with pytest.raises(ValueError, match="built for another curve"):
        torcharc.invert(curve, [0.5], table=torcharc.RaggedArcLengthTable(other))


def test_spacing_on_a_ragged_batch_gives_each_curve_its_own_count_packed():
    data = [_rand(2 * m + 1, 2, seed=i) for i, m in enumerate(SIZES)]
    curve = torcharc.BezierSpline.ragged(data, degree=2)
    samples = torcharc.sample_constant_speed(curve, spacing=0.25, method="newton")
    assert isinstance(samples, torcharc.PackedSamples)
    L = torcharc.arc_length(curve)
    counts = torch.floor(L / 0.25).long() + 1
    torch.testing.assert_close(samples.offsets.diff(), counts)
    for (points, t), d, n in zip(samples.split(), data, counts.tolist(), strict=True):
        alone = torcharc.BezierSpline(d, degree=2)
        assert points.shape == (n, 2)
        s = torcharc.arc_length(alone, t)
        torch.testing.assert_close(s, 0.25 * torch.arange(n, dtype=F64), rtol=0, atol=1e-11)
        torch.testing.assert_close(points, alone(t))


def test_bspline_knots_per_curve_split_buckets_and_keep_closed_flags():
    """Regression: a ragged BSpline with per-curve knots failed (the bucket passed a (B_k, K)
    knot matrix to a family that takes one knot vector); curves of one size with different
    knots now get buckets of their own, and per-curve closed flags stay with the right
    bucket."""
    pts = [_rand(n, 2, seed=i) for i, n in enumerate((5, 6, 5, 5))]
    knots = [torch.tensor(k, dtype=F64) for k in (
        [0, 0, 0, 0, .3, 1, 1, 1, 1], [0, 0, 0, 0, .2, .5, 1, 1, 1, 1],
        [0, 0, 0, 0, .6, 1, 1, 1, 1], [0, 0, 0, 0, .3, 1, 1, 1, 1])]
    for closed in (False, [False] * 4):
        curve = torcharc.BSpline.ragged(pts, knots=knots, closed=closed)
        assert len(curve.bucket_rows()) == 3            # curves 0 and 3 share their knots
        alone = [torcharc.BSpline(p, knots=k) for p, k in zip(pts, knots, strict=True)]
        t = torch.linspace(0, 1, 9, dtype=F64)
        torch.testing.assert_close(curve(t), torch.stack([a(t) for a in alone]))
        torch.testing.assert_close(torcharc.arc_length(curve),
                                   torch.stack([torcharc.arc_length(a) for a in alone]),
                                   rtol=1e-13, atol=0)
        torch.testing.assert_close(curve[2].knots, knots[2], rtol=0, atol=0)
    values, offsets = torch.cat(knots), torch.tensor([0, 9, 19, 28, 37])
    packed = torcharc.BSpline.from_packed(torch.cat(pts), torch.tensor([0, 5, 11, 16, 21]),
                                          knots=(values, offsets))
    torch.testing.assert_close(packed(t), curve(t), rtol=0, atol=0)
    # per-curve flags with buckets split by value: each bucket keeps its own flag
    mixed = torcharc.BSpline.ragged(pts, weights=[torch.ones(len(p), dtype=F64) for p in pts],
                                    closed=[True, False, True, False])
    assert [mixed[i].closed for i in range(4)] == [True, False, True, False]
    torch.testing.assert_close(mixed(t)[[0, 2], 0], mixed(t)[[0, 2], -1])   # closed: P(0) = P(1)


@pytest.mark.parametrize("method", ["table", "newton", "ode"])
def test_wrap_on_per_curve_closed_flags_wraps_only_the_closed_curves(method):
    """wrap=True on a batch of closed and open curves: each curve as alone (the closed one
    takes targets modulo its length, the open one clamps), shared and per-curve targets."""
    pts = [_rand(4, 2, seed=0), _rand(5, 2, seed=1)]
    curve = torcharc.Polyline.ragged(pts, closed=[True, False])
    alone = [torcharc.Polyline(p, closed=c) for p, c in zip(pts, (True, False), strict=True)]
    u = torch.tensor([0.25, 1.25, -0.5], dtype=F64)
    t = torcharc.invert(curve, u, normalized=True, wrap=True, method=method)
    same = torch.stack([torcharc.invert(a, u, normalized=True, wrap=True, method=method)
                        for a in alone])
    torch.testing.assert_close(t, same, rtol=0, atol=1e-9)
    assert float(same[0, 1]) < 1.0 and float(same[1, 1]) == 1.0       # wraps / clamps
    L = torch.stack([torcharc.arc_length(a) for a in alone])
    s = torch.stack([L * 0.3, L * 1.3], -1)                            # per-curve distances
    t = torcharc.invert(curve, s, wrap=True, method=method)
    same = torch.stack([torcharc.invert(a, s[i], wrap=True, method=method)
                        for i, a in enumerate(alone)])
    torch.testing.assert_close(t, same, rtol=0, atol=1e-9)


def test_packed_samples_csv_rows_and_mismatched_offsets():
    """Packed samples of a ragged batch write one CSV row per sample, numbered per curve;
    regression: points or t that do not match the offsets raised torch's RuntimeError from
    split, not the documented ValueError."""
    import csv
    import io

    from torcharc.io import write_samples_csv

    curve = torcharc.Polyline.ragged([_rand(3, 2, seed=0), _rand(6, 2, seed=1)])
    samples = torcharc.sample_constant_speed(curve, spacing=0.3, method="newton")
    out = io.StringIO()
    write_samples_csv(out, samples.points, samples.t, offsets=samples.offsets)
    rows = list(csv.reader(io.StringIO(out.getvalue())))[1:]
    counts = samples.offsets.diff().tolist()
    assert [(int(r[0]), int(r[1])) for r in rows] == [
        (b, i) for b, n in enumerate(counts) for i in range(n)]
    torch.testing.assert_close(torch.tensor([[float(v) for v in r[3:]] for r in rows],
                                            dtype=F64), samples.points, rtol=0, atol=0)
    for points, t in ((samples.points[:-1], samples.t[:-1]), (samples.points, samples.t[:-1]),
                      (samples.points[None], samples.t)):
        with pytest.raises(ValueError, match=r"packed points \(Σ n_b, D\), t and s \(Σ n_b,\) "
                                             r"must agree with offsets"):
            write_samples_csv(io.StringIO(), points, t, offsets=samples.offsets)


def test_ragged_indexing_takes_any_integer_scalar():
    """``ragged[i]`` takes NumPy integers and 0-d integer tensors (as from ``argmax``) as
    well as ints; bools, floats, slices and non-scalar tensors are TypeErrors."""
    import numpy as np

    pts = [_rand(3, 2, seed=0), _rand(5, 2, seed=1), _rand(4, 2, seed=2)]
    curve = torcharc.Polyline.ragged(pts)
    lengths = torcharc.arc_length(curve)
    for i in (np.int64(1), torch.tensor(1), lengths.argmax(), -2):
        torch.testing.assert_close(curve[i].points, pts[int(i)], rtol=0, atol=0)
    for bad in (True, np.bool_(False), torch.tensor(True), torch.tensor([1]), torch.tensor(1.0),
                1.0, slice(0, 2)):
        with pytest.raises(TypeError, match="a ragged batch is indexed by an int"):
            curve[bad]
    with pytest.raises(IndexError, match="curve index 3 out of range for a batch of 3"):
        curve[np.int64(3)]


def _mixed_difficulty_quadratics() -> list[torch.Tensor]:
    """Twelve closed 3-segment quadratic contours: straight-sided triangles (each control
    point the midpoint of its side: constant speed), gentle bulges, and contours whose
    control points sit close to a corner (a slow turn, many knots)."""
    corners = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.3, 0.8]], dtype=torch.float64)
    out = []
    for k in range(12):
        a, b = corners, corners.roll(-1, 0)
        if k % 3 == 0:
            ctrl = 0.5 * (a + b)                                  # straight sides
        elif k % 3 == 1:
            ctrl = 0.5 * (a + b) + 0.1 * torch.tensor([0.2, -0.3], dtype=torch.float64)
        else:
            ctrl = b + 1e-3 * (k + 1) * (a - b)                   # next to the corner
        out.append(torch.stack([a, ctrl], 1).reshape(-1, 2) * (1 + 0.1 * k))
    return out


@pytest.mark.parametrize("method", ["table", "newton"])
def test_a_bucket_of_mixed_difficulty_is_split_and_each_curve_answers_as_alone(method):
    """A bucket of equal-size curves whose tables need very different sizes is built in
    groups: the easy curves get small tables (not the hardest curve's), and every answer is
    that of the curve alone to the method's tolerance."""
    data = _mixed_difficulty_quadratics()
    curve = torcharc.BezierSpline.ragged(data, degree=2, closed=True)
    assert len(curve.bucket_rows()) == 1                       # one bucket of 12 curves
    # (Hermite tables: the slow turns cost them many knots; a "gauss" table resolves every
    # one of these contours with one interval per segment, so they are all alike to it.)
    hermite = torcharc.methods.Table(interpolation="hermite")
    config = hermite if method == "table" else torcharc.methods.Newton(
        table=torcharc.methods.Table(tol=1e-6, interpolation="hermite"))
    table = config.table_for(curve)
    assert len(table.parts) > 1
    alone = [torcharc.ArcLengthTable(torcharc.BezierSpline(c, degree=2, closed=True),
                                     interpolation="hermite").size for c in data]
    sizes = table.size if method == "table" else None
    if sizes is not None:
        # within the factor of two of a group (and the rounding of its refinement)
        assert all(int(s) <= 2.5 * a + 8 for s, a in zip(sizes.tolist(), alone, strict=True))
        assert int(sizes.min()) < int(sizes.max()) // 4
    u = torch.linspace(0.0, 1.0, 101, dtype=torch.float64)
    t = torcharc.invert(curve, u, method=config, normalized=True, table=table)
    L = torcharc.arc_length(curve)
    tol = 1e-10 if method == "table" else 1e-12
    for i, c in enumerate(data):
        lone = torcharc.BezierSpline(c, degree=2, closed=True)
        s = torcharc.arc_length(lone, t[i])
        assert float((s - u * L[i]).abs().max() / L[i]) <= tol
        assert float(t[i, 0]) == 0.0 and float(t[i, -1]) == 1.0
    # and the lengths are each curve's own, in the batch's order
    torch.testing.assert_close(table.length, L, rtol=1e-13, atol=0)


def test_constructors_return_what_they_name_and_ragged_batches_come_from_classmethods():
    """Regression: ``BezierSpline([c0, c1])`` returned a RaggedCurve from ``__new__`` (so
    ``isinstance(..., BezierSpline)`` was False and pickle could not rebuild the family).
    The constructor now always returns its family; a list of tensors there is a TypeError
    that points to ``ragged``; ``ragged`` and ``from_packed`` return a RaggedCurve, and its
    table is a RaggedArcLengthTable, picked by the method config."""
    data = [_rand(5, 2, seed=0), _rand(7, 2, seed=1)]
    for family, extra in ((torcharc.BezierSpline, {"degree": 2}), (torcharc.Polyline, {}),
                          (torcharc.CatmullRom, {}), (torcharc.BSpline, {"degree": 2})):
        assert type(family(data[0], **extra)) is family
        with pytest.raises(TypeError, match=rf"{family.__name__}\.ragged\(\[\.\.\.\], \.\.\.\)"):
            family(data, **extra)
        batch = family.ragged(data, **extra)
        assert isinstance(batch, torcharc.RaggedCurve) and batch.family is family
    with pytest.raises(TypeError, match=r"control_points of BezierSpline\.ragged\(\.\.\.\) "
                                        r"must be a list of per-curve tensors"):
        torcharc.BezierSpline.ragged(data[0], degree=2)
    with pytest.raises(TypeError, match="Bezier does not take ragged batches"):
        torcharc.Bezier.ragged(data)
    curve = torcharc.BezierSpline.ragged(data, degree=2)
    with pytest.raises(TypeError, match=r"the table of a ragged batch \(a RaggedCurve\) is a "
                                        r"torcharc.RaggedArcLengthTable"):
        torcharc.ArcLengthTable(curve)
    with pytest.raises(TypeError, match="RaggedArcLengthTable takes a ragged batch"):
        torcharc.RaggedArcLengthTable(curve.curve(0))
    table = torcharc.methods.Table().build(curve)
    assert type(table) is torcharc.RaggedArcLengthTable
    assert not isinstance(table, torcharc.ArcLengthTable)         # a sibling, not a subclass
    assert type(torcharc.methods.Table().build(curve.curve(0))) is torcharc.ArcLengthTable
    assert "curve" in inspect.signature(torcharc.ArcLengthTable).parameters
    with pytest.raises(TypeError, match="table must be an ArcLengthTable"):
        torcharc.invert(curve, [0.5], table=object())


def test_one_loop_over_buckets():
    """Every per-bucket computation goes through ``over_buckets`` (one helper)."""
    from torcharc.curves.ragged import over_buckets

    buckets = [(torch.tensor([0, 2]), "a"), (torch.tensor([1]), "b")]
    x = torch.arange(6.0).reshape(3, 2)
    assert [p.tolist() for p in over_buckets(buckets, lambda i, xk: xk, x)] == [
        [[0.0, 1.0], [4.0, 5.0]], [[2.0, 3.0]]]
    shared = torch.arange(2.0)
    assert all(p is shared for p in over_buckets(buckets, lambda i, xk: xk, shared))
    assert over_buckets(buckets, lambda i, xk: (i, xk)) == [("a", None), ("b", None)]
