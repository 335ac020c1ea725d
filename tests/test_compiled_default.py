"""The default table under ``torch.compile`` (issue 16, target 6): one graph, no recompile as
the curves change, and still the default tolerance.

Under ``torch.compile`` a tolerance-driven table takes a fixed-capacity layout whose shapes
follow from the curve's alone (`TableLayout._refine_fixed`). Its accuracy is checked
here without inductor: the same code runs eagerly when ``torch.compiler.is_compiling()``
says ``True`` (every branch that a compiled call takes is then taken), against references
that do not use torcharc (``tests/reference.py``). The graph counts come from dynamo.
"""

from __future__ import annotations

import logging
import warnings
from unittest import mock

import numpy as np
import pytest
import reference
import torch
from test_exactness import FAMILIES, U, _random_curve, _spacing

import torcharc
from torcharc.arclength import layout as layout_module
from torcharc.arclength.pieces import piece_edges

F64, F32 = torch.float64, torch.float32
NEAR_CUSP = [[0.0, 0.0, 0.0], [1.0, 1e-3, 0.0], [-1.0, 1e-3, 0.0], [0.0, 1e-6, 0.0]]


def compiled_branches():
    """Every ``torch.compiler.is_compiling()`` of the library says ``True``."""
    return mock.patch("torch.compiler.is_compiling", return_value=True)


def _splines(count: int, dtype=F64, seed: int = 0) -> torch.Tensor:
    """Control points of ``count`` random cubic 8-segment 2-D splines (the training
    benchmark's curves: near-cusps and loops among them)."""
    g = torch.Generator().manual_seed(seed)
    return torch.randn(count, 25, 2, generator=g, dtype=F64).to(dtype)


@pytest.mark.parametrize("family", FAMILIES)
def test_compiled_layout_keeps_its_promise_on_random_curves(family):
    """Random curves of every family (cusps, repeated and collinear points, control points on
    end points, empty pieces, scales 1e-3..1e3): where the fixed-capacity table's
    ``error_ratio`` is at most 1 its spacing error is within the default tolerance, and most
    curves are (a curve that needs more than the capacity, such as a Hermite segment with
    three slow points, is reported: ``error_ratio > 1``)."""
    g = np.random.default_rng(21)
    worst, flagged = [], 0
    for _ in range(8):
        curve, ref = _random_curve(family, g)
        if ref.length == 0:
            continue
        with compiled_branches():
            table = torcharc.ArcLengthTable(curve)
            t = table.t_of_s(U, normalized=True)
        if float(table.error_ratio) > 1.0:
            flagged += 1
            continue
        worst.append(_spacing(ref, t) / table.tol)
    assert max(worst) <= 1.0, worst
    assert flagged <= 2, flagged


def test_compiled_layout_meets_the_tolerance_at_a_near_cusp():
    """The near-cusp cubic (its speed's complex zeros ~1e-3 of its parameter from the real
    axis) within the fixed capacity: parts graded towards the slow end reach it."""
    ctrl = torch.tensor(NEAR_CUSP, dtype=F64)
    with compiled_branches():
        table = torcharc.ArcLengthTable(torcharc.Bezier(ctrl))
        t = table.t_of_s(U, normalized=True)
    assert float(table.error_ratio) <= 1.0
    assert _spacing(reference.bezier(ctrl.numpy()), t) <= table.tol


@pytest.mark.parametrize("dtype", [F32, F64])
def test_compiled_layout_meets_the_tolerance_on_training_splines(dtype):
    """64 random 8-segment splines: every curve within its budget (``error_ratio <= 1``),
    and the worst eight measured against the reference: within the default tolerance (in
    float32, within a few roundings of the returned ``t``: 1e-6 of ``L``)."""
    control = _splines(64, dtype)
    with compiled_branches():
        table = torcharc.ArcLengthTable(torcharc.BezierSpline(control, degree=3))
        t = table.t_of_s(U.to(dtype), normalized=True)
    assert float(table.error_ratio.max()) <= 1.0
    bound = table.tol if dtype == F64 else 1e-6
    for b in torch.argsort(table.error_ratio, descending=True)[:8].tolist():
        ref = reference.bezier_spline(control[b].to(F64).numpy(), 3)
        assert _spacing(ref, t[b]) <= bound, b


def test_the_width_follows_from_the_shapes_alone():
    """Two batches of different curves (easy ones, and the same with a near-cusp among them)
    get tables of one width: the compiled graph does not change as the curves do."""
    easy = torch.randn(8, 4, 3, generator=torch.Generator().manual_seed(3), dtype=F64)
    hard = easy.clone()
    hard[5] = torch.tensor(NEAR_CUSP, dtype=F64)
    with compiled_branches():
        widths = {torcharc.ArcLengthTable(torcharc.Bezier(c)).t.shape for c in (easy, hard)}
        edges = {piece_edges(torcharc.Bezier(c)).shape for c in (easy, hard)}
    assert len(widths) == 1 and len(edges) == 1


def test_compiled_edges_are_the_eager_ones_with_zero_width_pieces():
    """The slow-point search that reads nothing back finds eager's edges (its extra pieces
    have zero width), on splines with cusps and near-cusps."""
    control = _splines(256)
    control[:8, 1] = control[:8, 0]                      # control points on end points
    curve = torcharc.BezierSpline(control, degree=3)
    eager = piece_edges(curve)
    with compiled_branches():
        fixed = piece_edges(curve)
    assert fixed.shape[-1] == 3 * 8 + 1                   # (cubic pieces: two per piece)
    for b in range(control.shape[0]):
        mine, theirs = torch.unique_consecutive(fixed[b]), torch.unique_consecutive(eager[b])
        assert mine.shape == theirs.shape, b
        torch.testing.assert_close(mine, theirs, rtol=0, atol=1e-14)


def test_error_ratio_reports_a_capacity_too_small(monkeypatch):
    """The ratio is a measurement, not a constant: with one interval per piece and no
    rounds, curves over their budget show a ratio above 1, and their spacing error is
    indeed above the tolerance."""
    monkeypatch.setattr(layout_module, "_COMPILED_PER_PIECE", 1)
    monkeypatch.setattr(layout_module, "_COMPILED_ROUNDS", 0)
    control = _splines(4)
    with compiled_branches():
        table = torcharc.ArcLengthTable(torcharc.BezierSpline(control, degree=3))
        t = table.t_of_s(U, normalized=True)
    assert table.size == 8 * 3                       # capacity: at least a piece each
    over = table.error_ratio > 1
    assert bool(over.any())
    for b in torch.nonzero(over).flatten().tolist():
        ref = reference.bezier_spline(control[b].numpy(), 3)
        assert _spacing(ref, t[b]) > table.tol, b


def test_eager_tables_report_their_error_ratio():
    """An eager table refined to its tolerance ends within its budget; a fixed-size one has
    no ratio (it is not held to a tolerance)."""
    curve = torcharc.BezierSpline(_splines(16), degree=3)
    assert float(torcharc.ArcLengthTable(curve).error_ratio.max()) <= 1.0
    assert torcharc.ArcLengthTable(curve, size=64).error_ratio is None


def _default_loss(control: torch.Tensor) -> torch.Tensor:
    curve = torcharc.BezierSpline(control, degree=3)
    return torcharc.sample_constant_speed(curve, 16).points.square().sum()


@pytest.mark.parametrize("dtype", [F32, F64])
def test_default_training_step_is_one_graph(dtype):
    """The default path (``sample_constant_speed(curve, N)`` with no options, with gradients)
    is one graph for dynamo, with no break: nothing in it reads a value back."""
    import torch._dynamo as dynamo

    torch._dynamo.reset()
    control = _splines(4, dtype).requires_grad_()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        explained = dynamo.explain(_default_loss)(control)
    torch._dynamo.reset()
    reasons = [br.reason.splitlines()[0] for br in explained.break_reasons]
    assert (explained.graph_count, explained.graph_break_count) == (1, 0), reasons


def test_default_training_step_does_not_recompile():
    """New curves of the same shapes at every step (an optimiser's): the graph is compiled
    once (a backend that only counts, so no C++ compiler is needed)."""
    compiled = []

    def counting(gm, example_inputs):
        compiled.append(gm)
        return gm.forward

    torch._dynamo.reset()
    logging.getLogger("torch._dynamo").setLevel(logging.ERROR)
    step = torch.compile(_default_loss, backend=counting)
    for seed in range(3):
        control = _splines(4, seed=seed)
        control[0, 1] = control[0, 0] if seed == 1 else control[0, 1]   # a cusp, once
        control.requires_grad_()
        loss = step(control)
        loss.backward()
        # The compiled step computes what the eager one does (both at the tolerance).
        eager = _default_loss(control.detach())
        torch.testing.assert_close(loss.detach(), eager, rtol=1e-9, atol=0)
    torch._dynamo.reset()
    assert len(compiled) == 1


def test_compiled_default_step_warns_of_nothing():
    """Tracing the default training step raises no warning from the library's cached
    constants (dynamo warns at every call of an ``lru_cache``-wrapped function it traces;
    there were five): a user's compiled step stays quiet. Eager calls still take the cache."""
    from torcharc._math import _power_matrix

    torch._dynamo.reset()
    step = torch.compile(_default_loss, backend=lambda gm, example_inputs: gm.forward)
    control = _splines(4).requires_grad_()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        step(control).backward()
    torch._dynamo.reset()
    cached = [str(w.message)[:120] for w in caught if "lru_cache" in str(w.message)]
    assert cached == []
    assert _power_matrix(3, F64, torch.device("cpu"), False) is _power_matrix(
        3, F64, torch.device("cpu"), False)
