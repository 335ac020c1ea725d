"""Speeds on table intervals: the piecewise families' one-polynomial-per-interval evaluation
against evaluating every node through the curve's own ``velocity``; the norm's gradient; the
table's gradients written in its knots against finite differences of its answers."""

from __future__ import annotations

import pytest
import torch
from torch.autograd import gradcheck

import torcharc
from torcharc._math import safe_norm
from torcharc.arclength.gauss import gauss_legendre, inside, interval_lengths, speed_at_intervals
from torcharc.arclength.pieces import piece_edges, piece_grid

F64 = torch.float64


def _families(dtype):
    g = torch.Generator().manual_seed(11)

    def r(*shape):
        return torch.randn(*shape, generator=g, dtype=dtype)

    return {
        "bezier_spline_cubic": torcharc.BezierSpline(r(3, 13, 2), degree=3),
        "bezier_spline_quartic_3d": torcharc.BezierSpline(r(2, 9, 3), degree=4),
        "bezier_spline_quadratic_closed": torcharc.BezierSpline(r(2, 8, 2), degree=2,
                                                                closed=True),
        "catmull_rom_centripetal": torcharc.CatmullRom(r(2, 7, 2), alpha=0.5),
        "hermite": torcharc.Hermite(r(2, 5, 3), r(2, 5, 3)),
        "polyline": torcharc.Polyline(r(2, 6, 2)),
    }


def _by_nodes(curve, lo, hi, y):
    """Every node through ``curve.velocity``; ``y = 1`` a few ulps inside the interval."""
    nodes = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * y
    nodes = torch.where(y == 1, inside(lo, hi).unsqueeze(-1), nodes)
    v = curve.velocity(nodes.reshape(*nodes.shape[:-2], -1))
    return v.norm(dim=-1).reshape(nodes.shape)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
@pytest.mark.parametrize("name", list(_families(F64)))
def test_interval_speeds_match_node_by_node_evaluation(name, dtype):
    curve = _families(dtype)[name]
    assert curve._interval_velocity is not None
    knots = piece_grid(piece_edges(curve), 3)
    lo, hi = knots[..., :-1], knots[..., 1:]
    x, _ = gauss_legendre(4, dtype, lo.device)
    y = torch.cat([x.new_zeros(1), x, x.new_ones(1)])
    fast = speed_at_intervals(curve, lo, hi, y)
    assert fast.shape == (*curve.batch_shape, lo.shape[-1], y.numel())
    assert fast.dtype == dtype
    ref = _by_nodes(curve, lo, hi, y)
    eps = torch.finfo(dtype).eps
    scale = ref.amax(-1, keepdim=True).amax(-2, keepdim=True)
    # The nodes differ by roundings of t (y = 1 is the exact end, not 4 ulps before it).
    assert float(((fast - ref).abs() / scale).max()) <= 64 * eps


def test_interval_speeds_at_a_joint_are_the_own_pieces():
    """A polyline's speed jumps at its joints: y = 1 of an interval ending on a joint is the
    speed of the segment it lies on, y = 0 of the next one the speed of the next segment."""
    pts = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]], dtype=F64)   # lengths 1 and 3
    curve = torcharc.Polyline(pts)
    lo = torch.tensor([0.0, 0.5], dtype=F64)
    hi = torch.tensor([0.5, 1.0], dtype=F64)
    v = speed_at_intervals(curve, lo, hi, torch.tensor([0.0, 1.0], dtype=F64))
    torch.testing.assert_close(v, torch.tensor([[2.0, 2.0], [6.0, 6.0]], dtype=F64))


def test_interval_speed_gradients_match_node_by_node():
    curve = _families(F64)["bezier_spline_cubic"]
    ctrl = curve.control_points.clone().requires_grad_(True)
    knots = piece_grid(piece_edges(curve), 2)
    lo, hi = knots[..., :-1], knots[..., 1:]
    y = torch.tensor([0.0, 0.3, 1.0], dtype=F64)
    weights = torch.randn(*lo.shape, 3, generator=torch.Generator().manual_seed(2), dtype=F64)
    grads = []
    for fn in (speed_at_intervals, _by_nodes):
        (g,) = torch.autograd.grad((fn(torcharc.BezierSpline(ctrl), lo, hi, y) * weights).sum(),
                                   ctrl)
        grads.append(g)
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-9, atol=1e-12)


def test_length_gradient_in_its_end_on_a_joint_matches_node_by_node(monkeypatch):
    """d/dt of ∫_lo^t ‖P'‖ (by the rule) with t exactly on the segment's far joint: the
    local parameter is clamped to [0, 1] there, which must not stop its gradient."""
    curve = _families(F64)["bezier_spline_cubic"]
    m = curve.num_segments
    lo = torch.full((*curve.batch_shape, 1), 1 / m, dtype=F64)
    grads = []
    for _ in range(2):
        t = torch.full((*curve.batch_shape, 1), 2 / m, dtype=F64, requires_grad=True)
        (g,) = torch.autograd.grad(interval_lengths(curve, lo, t, 8).sum(), t)
        grads.append(g)
        monkeypatch.setattr(curve, "_interval_velocity", lambda lo, hi, y: None)
    assert bool((grads[0] > 0).all())
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-12, atol=0)


def test_safe_norm_gradient_is_finite_at_zero_and_matches_autograd_elsewhere():
    v = torch.randn(4, 3, 2, dtype=F64, requires_grad=True)
    assert gradcheck(lambda x: safe_norm(x, -1), (v,))
    assert gradcheck(lambda x: safe_norm(x, 0), (v,))
    assert torch.autograd.gradgradcheck(lambda x: safe_norm(x, -1), (v,))
    z = torch.zeros(5, 2, dtype=F64, requires_grad=True)
    (g,) = torch.autograd.grad(safe_norm(z).sum(), z)
    assert torch.equal(g, torch.zeros_like(z))
    batched = torch.func.vmap(lambda x: safe_norm(x))(v)
    torch.testing.assert_close(batched, v.norm(dim=-1))


@pytest.mark.parametrize("size", [None, 24])
@pytest.mark.parametrize("interpolation", ["hermite", "linear"])
def test_table_gradients_are_those_of_its_answers(size, interpolation):
    """The table's t(u), t(s) and s(t) carry the gradients of their own values (written in
    the knots' s, L and speeds rather than through the columns), in the curve and in the
    queries, for refined and fixed-size tables."""
    base = torch.tensor([[[0.0, 0.0], [1.0, 2.0], [2.5, -1.0], [4.0, 1.0],
                          [5.0, 0.5], [6.0, 2.0], [7.0, 0.0]]], dtype=F64)
    u = torch.tensor([0.02, 0.13, 0.5, 0.77, 0.99], dtype=F64, requires_grad=True)
    t = torch.tensor([0.0613, 0.4137, 0.6871, 0.9377], dtype=F64, requires_grad=True)
    tol = None if size else 1e-6
    # The gradient is the table's at its knots (their layout carries none), so every call
    # rebuilds on the knots of one layout: finite differences then see the same knots.
    layout = torcharc.ArcLengthTable(torcharc.BezierSpline(base), size=size, tol=tol,
                                     interpolation=interpolation)

    def f(ctrl, u, t):
        table = torcharc.ArcLengthTable(torcharc.BezierSpline(ctrl), size=size, tol=tol,
                                        interpolation=interpolation)
        table._build(layout.t)
        return table.t_of_s(u, normalized=True), table.t_of_s(u * 3.0), table.s_of_t(t)

    ctrl = base.clone().requires_grad_(True)
    assert gradcheck(f, (ctrl, u, t), eps=1e-6, atol=1e-6, rtol=1e-5)


def test_s_columns_are_made_at_first_use_on_the_tables_device_and_dtype():
    curve = _families(F64)["bezier_spline_cubic"]
    # (The Hermite table's s(t) columns; a "gauss" table evaluates its series directly.)
    table = torcharc.ArcLengthTable(curve, interpolation="hermite")
    assert table.s_columns is None
    t = torch.linspace(0, 1, 9, dtype=F64)
    s64 = table.s_of_t(t)
    assert table.s_columns is not None and table.s_columns.dtype == F64
    # A table moved with its curve (before its first s(t)) makes them where it now is.
    q = torcharc.reparametrize(torcharc.BezierSpline(curve.control_points.clone()),
                               interpolation="hermite")
    q.to(torch.float32)
    moved = q.table
    assert moved.s_columns is None
    s32 = moved.s_of_t(t.float())
    assert moved.s_columns.dtype == torch.float32 and s32.dtype == torch.float32
    torch.testing.assert_close(s32.double(), s64, rtol=1e-6, atol=1e-6)
    # The answer equals the arc length by quadrature (an independent path) to the table's tol.
    ref = torcharc.arc_length(curve, t, method="quadrature")
    L = ref[..., -1:]
    assert float(((s64 - ref).abs() / L).max()) <= 1e-9


@pytest.mark.parametrize("batch", [(), (3,)])
@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_single_bezier_interval_speeds_match_node_by_node(degree, batch):
    g = torch.Generator().manual_seed(degree)
    curve = torcharc.Bezier(torch.randn(*batch, degree + 1, 2, generator=g, dtype=F64))
    assert curve._interval_velocity(torch.zeros(*batch, 1, dtype=F64),
                                    torch.ones(*batch, 1, dtype=F64),
                                    torch.zeros(1, dtype=F64)) is not None
    knots = piece_grid(piece_edges(curve), 5)
    lo, hi = knots[..., :-1], knots[..., 1:]
    y = torch.tensor([0.0, 0.25, 0.8, 1.0], dtype=F64)
    fast = speed_at_intervals(curve, lo, hi, y)
    ref = _by_nodes(curve, lo, hi, y)
    assert fast.shape == ref.shape == (*batch, lo.shape[-1], 4)
    torch.testing.assert_close(fast, ref, rtol=1e-12, atol=1e-12)


def test_degree_5_bezier_falls_back_to_node_by_node():
    """Above degree 4 the power basis is not used for speeds (its conversion loses digits):
    the generic path evaluates every node. Only the slow-point search takes a fit (float64,
    up to degree 8), which holds the velocity to ~1e-12 of it."""
    curve = torcharc.Bezier(torch.randn(2, 6, 2, dtype=F64))
    lo, hi = torch.zeros(2, 1, dtype=F64), torch.ones(2, 1, dtype=F64)
    assert curve._interval_velocity(lo, hi, torch.zeros(1, dtype=F64)) is None
    y = torch.tensor([0.0, 0.5, 1.0], dtype=F64)
    torch.testing.assert_close(speed_at_intervals(curve, lo, hi, y), _by_nodes(curve, lo, hi, y))
    assert curve._search_polynomial(lo, hi) is not None
    assert torcharc.Bezier(torch.randn(2, 6, 2))._search_polynomial(lo.float(), hi.float()) is None
    assert torcharc.Bezier(torch.randn(2, 10, 2, dtype=F64))._search_polynomial(lo, hi) is None


def test_a_table_built_under_inference_mode_does_not_spoil_later_gradients():
    """The small constant tensors torcharc caches (power-basis matrix, the table's sample
    weights) must not be inference tensors when a later call differentiates through them."""
    curve = _families(F64)["bezier_spline_cubic"]
    with torch.inference_mode():
        torcharc.sample_constant_speed(curve, 16, method=torcharc.methods.Table(size=32))
        torcharc.ArcLengthTable(curve)
    ctrl = curve.control_points.clone().requires_grad_(True)
    for method in (torcharc.methods.Table(size=32), torcharc.methods.Table()):
        pts = torcharc.sample_constant_speed(torcharc.BezierSpline(ctrl), 16,
                                             method=method).points
        (g,) = torch.autograd.grad(pts.sum(), ctrl)
        assert bool(torch.isfinite(g).all()) and float(g.abs().sum()) > 0


@pytest.mark.parametrize("make", [
    lambda g: torcharc.Bezier(torch.randn(4, 3, generator=g, dtype=F64)),
    lambda g: torcharc.BezierSpline(torch.randn(10, 3, generator=g, dtype=F64)),
])
def test_one_curve_with_a_batch_of_intervals(make):
    """A curve without batch dimensions and intervals with one (each row its own set, all on
    one segment), with as many coordinates as rows: no broadcast may mix them up."""
    g = torch.Generator().manual_seed(4)
    curve = make(g)
    lo = torch.rand(3, 5, generator=g, dtype=F64) * 0.05
    hi = lo + 0.01
    y = torch.tensor([0.0, 0.5, 1.0], dtype=F64)
    fast = speed_at_intervals(curve, lo, hi, y)
    nodes = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * y
    ref = curve.speed(nodes.reshape(3, -1)).reshape(nodes.shape)
    torch.testing.assert_close(fast, ref, rtol=1e-12, atol=1e-12)


def test_state_saved_after_an_s_lookup_loads_into_a_fresh_table():
    """s(t)'s columns are a cache, not state: a reparametrised curve saved after an s(t)
    lookup loads into a fresh one (strictly), which answers the same."""
    curve = _families(F64)["bezier_spline_cubic"]
    q = torcharc.reparametrize(curve)
    t = torch.linspace(0, 1, 9, dtype=F64)
    s = q.table.s_of_t(t)
    state = q.state_dict()
    assert not any("s_columns" in key for key in state)
    fresh = torcharc.reparametrize(torcharc.BezierSpline(curve.control_points.clone()))
    fresh.load_state_dict(state)
    torch.testing.assert_close(fresh.table.s_of_t(t), s, rtol=0, atol=0)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
@pytest.mark.parametrize("name", list(_families(F64)))
def test_speeds_of_real_intervals_alone_are_those_of_every_interval(name, dtype):
    """`speed_at_real_intervals` samples only the real intervals of rows that end in free
    slots (zero-width intervals at t = 1), each on its own row: bitwise the speeds
    `speed_at_intervals` gives them, 0 in the free slots, and the same gradient."""
    from torcharc.arclength.gauss import speed_at_real_intervals

    curve = _families(dtype)[name]
    knots = piece_grid(piece_edges(curve), 3)
    if knots.ndim == 1:
        knots = knots.expand(*curve.batch_shape, -1)
    # The second row keeps a third of its intervals, the rest become free slots.
    width = knots.shape[-1]
    keep = torch.ones_like(knots, dtype=torch.bool)
    keep[1, width // 3:] = False
    knots = torch.where(keep, knots, torch.ones_like(knots))
    lo, hi = knots[..., :-1], knots[..., 1:]
    x, _ = gauss_legendre(6, dtype, lo.device)
    every = speed_at_intervals(curve, lo, hi, x)
    real = speed_at_real_intervals(curve, lo, hi, x)
    width_ok = hi > lo
    assert torch.equal(real[width_ok], every[width_ok])
    rows = curve._row_velocity_polynomial(lo[:1, :1].reshape(-1), hi[:1, :1].reshape(-1),
                                          torch.zeros(1, dtype=torch.long))
    if name.startswith("bezier_spline") or name in ("polyline", "catmull_rom_centripetal"):
        assert rows is not None                   # (the piecewise Beziers take the packed path)
    if rows is not None:
        assert bool((real[~width_ok] == 0).all())
    if name.startswith("bezier_spline") and dtype == F64:
        p = curve.control_points.detach().clone().requires_grad_()
        c = type(curve)(p, degree=curve.degree, closed=curve.closed)
        grads = [torch.autograd.grad((fn(c, lo, hi, x)[width_ok] ** 2).sum(), p)[0]
                 for fn in (speed_at_intervals, speed_at_real_intervals)]
        torch.testing.assert_close(grads[0], grads[1], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rows_gathered_as_numbers_equal_index_select_with_its_gradient(dtype):
    """`rows_at` (the rows of speed samples a table keeps, picked by one gather) gives
    ``index_select``'s values and gradient to the bit, repeated and unsorted rows too."""
    from torcharc._math import rows_at

    g = torch.Generator().manual_seed(3)
    x = torch.randn(50, 8, generator=g, dtype=dtype, requires_grad=True)
    index = torch.tensor([7, 3, 3, 49, 0, 7, 12])
    w = torch.randn(index.numel(), 8, generator=g, dtype=dtype)
    got = rows_at(x, index)
    (grad_got,) = torch.autograd.grad((got * w).sum(), x)
    want = x.index_select(0, index)
    (grad_want,) = torch.autograd.grad((want * w).sum(), x)
    assert got.shape == (7, 8) and torch.equal(got, want)
    assert torch.equal(grad_got, grad_want)
    assert rows_at(x, index[:0]).shape == (0, 8)
