"""Every curve, ragged batch, table and ArcLengthCurve survives pickle, deepcopy,
torch.save/torch.load and a state_dict round trip, with identical outputs.

Regression (bug 1): ``pickle.dumps(BezierSpline(P, degree=3))`` raised ``TypeError: missing a
required argument: 'control_points'`` because ``ControlPointCurve.__new__`` ran the ragged
dispatch again when pickle rebuilt the object with no arguments.
"""

from __future__ import annotations

import copy
import io
import math
import pickle

import pytest
import torch

import torcharc

F64 = torch.float64


def _rand(*shape, seed: int) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=F64)


def lissajous(t: torch.Tensor) -> torch.Tensor:
    """A module-level function (pickle stores it by name)."""
    return torch.stack([torch.sin(3 * t), torch.cos(2 * t)], -1)


def _nurbs(seed):
    return torcharc.BSpline(_rand(6, 2, seed=seed), degree=3,
                            weights=_rand(6, seed=seed + 1).abs() + 0.5)


def _mlp(seed):
    torch.manual_seed(seed)
    return torcharc.MLPCurve(2, hidden=8, layers=2, dtype=F64)


# name: seed -> curve (a fresh module of the same structure for another seed)
CURVES = {
    "Bezier": lambda k: torcharc.Bezier(_rand(4, 2, seed=k)),
    "BezierSpline": lambda k: torcharc.BezierSpline(_rand(7, 2, seed=k), degree=3),
    "BezierSpline-closed": lambda k: torcharc.BezierSpline(_rand(6, 2, seed=k), degree=2,
                                                           closed=True),
    "CatmullRom-0": lambda k: torcharc.CatmullRom(_rand(5, 3, seed=k), alpha=0.0),
    "CatmullRom-0.5": lambda k: torcharc.CatmullRom(_rand(5, 3, seed=k)),
    "CatmullRom-1-closed": lambda k: torcharc.CatmullRom(_rand(5, 3, seed=k), alpha=1.0,
                                                         closed=True),
    "Hermite": lambda k: torcharc.Hermite(_rand(4, 2, seed=k), _rand(4, 2, seed=k + 1)),
    "BSpline": lambda k: torcharc.BSpline(_rand(6, 2, seed=k), degree=3),
    "NURBS": _nurbs,
    "RationalBezierSpline": lambda k: torcharc.RationalBezierSpline(
        _rand(5, 2, seed=k), _rand(5, seed=k + 1).abs() + 0.5, degree=2),
    "Polyline": lambda k: torcharc.Polyline(_rand(5, 2, seed=k), closed=True),
    "Circle": lambda k: torcharc.Circle(torch.tensor(1.0 + k, dtype=F64)),
    "Arc": lambda k: torcharc.Arc(torch.tensor(2.0, dtype=F64), sweep=1.0 + k / 10),
    "Helix": lambda k: torcharc.Helix(torch.tensor(1.0 + k, dtype=F64)),
    "FunctionCurve": lambda k: torcharc.FunctionCurve(lissajous, dim=2, dtype=F64),
    "MLPCurve": _mlp,
    "batched-BezierSpline": lambda k: torcharc.BezierSpline(_rand(3, 7, 2, seed=k)),
    "ragged-BezierSpline": lambda k: torcharc.BezierSpline.ragged(
        [_rand(5, 2, seed=k), _rand(9, 2, seed=k + 1), _rand(5, 2, seed=k + 2)], degree=2),
    # 3 and 4 segments: one group of stacked segments in a default table
    "ragged-BezierSpline-stacked": lambda k: torcharc.BezierSpline.ragged(
        [_rand(7, 2, seed=k), _rand(9, 2, seed=k + 1), _rand(7, 2, seed=k + 2)], degree=2),
    "ragged-Hermite-flags": lambda k: torcharc.Hermite.ragged(
        [_rand(3, 2, seed=k), _rand(5, 2, seed=k + 1)],
        [_rand(3, 2, seed=k + 2), _rand(5, 2, seed=k + 3)], closed=[True, False]),
    "ragged-BSpline-packed": lambda k: torcharc.BSpline.from_packed(
        _rand(11, 2, seed=k), torch.tensor([0, 5, 11]), degree=3),
}
T = torch.linspace(0.0, 1.0, 7, dtype=F64)


def _copies(obj):
    """``(how, copy)`` for each way of shipping ``obj`` whole to another process or file."""
    yield "pickle", pickle.loads(pickle.dumps(obj))
    yield "deepcopy", copy.deepcopy(obj)
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    buffer.seek(0)
    yield "torch.save", torch.load(buffer, weights_only=False)


def _outputs(curve) -> list[torch.Tensor]:
    return [*curve.derivatives(T, 2), torcharc.arc_length(curve)]


def _same(got, want):
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype and torch.equal(g, w)


@pytest.mark.parametrize("name", sorted(CURVES))
def test_curves_survive_pickle_deepcopy_torch_save_and_state_dict(name):
    curve = CURVES[name](0)
    want = _outputs(curve)
    for how, twin in _copies(curve):
        assert type(twin) is type(curve), how
        _same(_outputs(twin), want)
    fresh = CURVES[name](10)
    if name != "FunctionCurve":                   # a function curve has no tensors
        assert not torch.equal(fresh(T), curve(T))
    fresh.load_state_dict(curve.state_dict())
    _same(_outputs(fresh), want)


def test_bezier_spline_and_catmull_rom_pickle():
    """The two reported cases, exactly."""
    P = _rand(7, 2, seed=0)
    for curve in (torcharc.BezierSpline(P, degree=3), torcharc.CatmullRom(P)):
        twin = pickle.loads(pickle.dumps(curve))
        assert type(twin) is type(curve) and torch.equal(twin(T), curve(T))


@pytest.mark.parametrize("name", ["BezierSpline", "CatmullRom-1-closed", "NURBS",
                                  "ragged-BezierSpline", "ragged-BezierSpline-stacked",
                                  "ragged-Hermite-flags"])
@pytest.mark.parametrize("options", [{}, {"size": 32}], ids=["tol", "size"])
def test_tables_survive_and_answer_for_their_copied_curve(name, options):
    curve = CURVES[name](0)
    table = torcharc.methods.Table(**options).build(curve)
    u = torch.linspace(0.0, 1.0, 11, dtype=F64)
    want = [table.length, table.t_of_s(u, normalized=True), table.s_of_t(T)]
    for how, twin in _copies(table):
        assert type(twin) is type(table), how
        _same([twin.length, twin.t_of_s(u, normalized=True), twin.s_of_t(T)], want)
        # The copy's curve is copied with it, and the copy answers for it.
        t = torcharc.invert(twin.curve, u, normalized=True, table=twin)
        _same([t], [want[1]])
    for _how, (twin_curve, twin_table) in _copies((curve, table)):
        twin_table.check_for(twin_curve)          # one object graph: still its curve
    if options:                                   # a fixed size: same buffers in a fresh one
        fresh = torcharc.methods.Table(**options).build(CURVES[name](10))
        fresh.load_state_dict(table.state_dict())
        _same([fresh.length, fresh.t_of_s(u, normalized=True)], want[:2])


def _with_graph(kind: str):
    """A curve whose tensors carry an autograd graph, and the leaf it depends on."""
    P = _rand(9, 2, seed=3).requires_grad_(True)
    if kind == "learnable":
        return torcharc.BezierSpline(P.detach(), degree=2, learnable=True), None
    if kind == "network output":                  # a buffer that is a function of P
        return torcharc.BezierSpline(2 * P, degree=2), P
    data = [_rand(7, 2, seed=4), _rand(9, 2, seed=5), _rand(5, 2, seed=6)]
    return torcharc.BezierSpline.ragged(data, degree=2, learnable=True), None


@pytest.mark.parametrize("kind", ["learnable", "network output", "ragged learnable"])
def test_tables_built_with_gradients_survive_as_snapshots(kind):
    """A table built with gradients on holds distances with an autograd graph (and a curve
    made from a network's output holds that output), which torch does not deep-copy: every
    copy holds their values, answers for its own copied curve, and the original keeps its
    graph."""
    curve, leaf = _with_graph(kind)
    table = torcharc.methods.Table().build(curve)
    assert table.length.grad_fn is not None
    u = torch.linspace(0.0, 1.0, 11, dtype=F64)
    want = [table.length.detach(), table.t_of_s(u, normalized=True).detach()]
    for how, (twin_curve, twin) in _copies((curve, table)):
        assert twin.length.grad_fn is None, how
        _same([twin.length, twin.t_of_s(u, normalized=True)], want)
        twin.check_for(twin_curve)
        _same([torcharc.invert(twin_curve, u, normalized=True, table=twin)], [want[1]])
    table.length.sum().backward()
    grads = [leaf.grad] if leaf is not None else [p.grad for p in curve.parameters()]
    assert all(g is not None and g.abs().sum() > 0 for g in grads)


@pytest.mark.parametrize(("name", "method"), [
    ("BezierSpline", "table"), ("BezierSpline", "newton"), ("Bezier", "ode"),
    ("ragged-BezierSpline", "table"), ("ragged-BezierSpline", "newton")])
def test_arc_length_curves_survive(name, method):
    q = torcharc.reparametrize(CURVES[name](0), method)
    u = torch.linspace(0.0, 1.0, 9, dtype=F64)
    want = [q(u), q.velocity(u), q.length]
    for how, twin in _copies(q):
        assert type(twin) is torcharc.ArcLengthCurve, how
        _same([twin(u), twin.velocity(u), twin.length], want)
    # A fresh one of the same structure: fixed-size tables have the same buffers.
    options = {"table": {"size": 32}} if method == "newton" else {}
    options = {"size": 32} if method == "table" else options
    fresh = torcharc.reparametrize(CURVES[name](10), method, **options)
    q = torcharc.reparametrize(CURVES[name](0), method, **options)
    fresh.load_state_dict(q.state_dict())
    # Regression: a ragged table's parts kept copies of the buckets' curves, made when it was
    # built, so Newton in the fresh one refined its t on the old data. They are gathered from
    # the ragged curve's packed tensors at use.
    _same([fresh.parameter_at(u), fresh(u), fresh.length], [q.parameter_at(u), q(u), q.length])


@pytest.mark.parametrize("method", ["table", "newton"])
def test_a_ragged_arc_length_curve_moves_with_to(method):
    """Regression: ``.to(float32)`` moved a ragged table's parts but not the copies of their
    curves, so Newton's parts refused the moved curve (a dtype mismatch)."""
    q = torcharc.reparametrize(CURVES["ragged-BezierSpline"](0), method)
    u = torch.linspace(0.0, 1.0, 9, dtype=F64)
    want = [q.parameter_at(u), q(u)]
    moved = copy.deepcopy(q).to(torch.float32)
    got = [moved.parameter_at(u.float()), moved(u.float())]
    for g, w in zip(got, want, strict=True):       # float32 answers of the float64 table
        assert g.dtype == torch.float32
        torch.testing.assert_close(g.double(), w, rtol=0.0, atol=1e-4)
    back = moved.to(F64)                                  # and back again
    assert back.parameter_at(u).dtype == F64


def test_half_precision_curve_and_its_reparametrisation_survive():
    curve = torcharc.BezierSpline(_rand(7, 2, seed=0).half())
    q = torcharc.reparametrize(curve)
    u = torch.linspace(0.0, 1.0, 9, dtype=torch.float16)
    want = [q(u), curve(u), torcharc.arc_length(curve)]
    for _how, twin in _copies(q):
        _same([twin(u), twin.base(u), torcharc.arc_length(twin.base)], want)
        torcharc.invert(twin.base, u, normalized=True, table=twin.table)   # answers for it


@pytest.mark.slow
def test_dataloader_with_spawned_workers_returns_curve_samples():
    """Two workers started with ``spawn`` unpickle a data set that holds a curve (rectangular
    and ragged) and return its constant-speed samples, equal to those made here."""
    from _spawn_data import CurveSamples

    curves = CURVES["batched-BezierSpline"](0), CURVES["ragged-BezierSpline"](0)
    loader = torch.utils.data.DataLoader(CurveSamples(*curves, n=8), batch_size=None,
                                         num_workers=2, multiprocessing_context="spawn",
                                         timeout=20)
    items = list(loader)
    for k, curve in enumerate(curves):
        got = torch.stack([item[k] for item in items])
        want = torcharc.sample_constant_speed(curve, 8).points
        assert got.shape == want.shape and torch.equal(got, want)


def test_unpickled_curves_keep_pickling():
    """A copy is an ordinary instance: it copies again (no state lost on the way)."""
    curve = CURVES["ragged-BezierSpline"](0)
    twice = pickle.loads(pickle.dumps(pickle.loads(pickle.dumps(curve))))
    assert torch.equal(twice(T), curve(T))
    assert math.isfinite(float(torcharc.arc_length(twice).sum()))
