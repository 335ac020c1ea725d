"""The tolerance-driven table's layout follows each curve's needs (issue 16, target 4): a
curve's intervals in a rectangular batch are the ones it gets alone, whatever the other
curves need, and a near-cusp is refined geometrically towards its slow end in few rounds."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import reference
import torch

import torcharc
from torcharc.arclength import table as table_module

F64 = torch.float64
NEAR_CUSP = [[0.0, 0.0, 0.0], [1.0, 1e-3, 0.0], [-1.0, 1e-3, 0.0], [0.0, 1e-6, 0.0]]


def _real_knots(t: torch.Tensor) -> torch.Tensor:
    """A row's knots without the repeats that zero-width intervals leave."""
    return torch.unique_consecutive(t)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_a_curve_gets_the_same_intervals_in_a_batch_as_alone(dtype):
    """One near-cusp cubic among easy ones: every curve's knots are its knots alone (the
    hard curve's rounds do not add intervals to the easy ones, and the easy ones' layout
    is not stretched to the widest)."""
    g = torch.Generator().manual_seed(0)
    easy = torch.randn(15, 4, 3, generator=g, dtype=F64)
    batch = torch.cat([easy, torch.tensor(NEAR_CUSP, dtype=F64)[None]]).to(dtype)
    table = torcharc.ArcLengthTable(torcharc.Bezier(batch))
    for b in range(batch.shape[0]):
        alone = torcharc.ArcLengthTable(torcharc.Bezier(batch[b]))
        assert torch.equal(_real_knots(table.t[b]), _real_knots(alone.t)), b
    easy_counts = [_real_knots(table.t[b]).numel() for b in range(15)]
    hard_count = _real_knots(table.t[15]).numel()
    assert max(easy_counts) < hard_count
    # The width is the hardest curve's, not a sum of every curve's rounds.
    assert table.size <= hard_count + 8


def test_the_near_cusp_is_refined_in_few_rounds(monkeypatch):
    """Geometric splits towards the slow end: the near-cusp cubic, whose speed's complex
    zeros lie ~1e-3 of its parameter from the real axis, meets the tolerance in at most
    four rounds after the layout (halving one interval per round took about twenty)."""
    rounds = []
    original = table_module.ArcLengthTable._split_missed

    def counting(self, *args, **kwargs):
        done = original(self, *args, **kwargs)
        rounds.append(done)
        return done

    monkeypatch.setattr(table_module.ArcLengthTable, "_split_missed", counting)
    ctrl = torch.tensor(NEAR_CUSP, dtype=F64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = torcharc.sample_constant_speed(torcharc.Bezier(ctrl), 1001).t
    assert len(rounds) <= 5 and rounds[-1] is True
    ref = reference.bezier(ctrl.numpy())
    u = np.linspace(0.0, 1.0, 1001)
    assert float(np.abs(ref.s(t.numpy()) - u * ref.length).max() / ref.length) <= 1e-10


def test_refinement_keeps_its_samples_for_the_build(monkeypatch):
    """The build of a refined Gauss table samples no speeds of its own: the refinement's
    samples (taken with gradients when they are on) are its samples, and gradients reach
    the control points through them."""
    builds = []
    original = table_module.ArcLengthTable._build_gauss

    def spy(self, t, quadrature, v=None):
        builds.append(v is not None)
        return original(self, t, quadrature, v)

    monkeypatch.setattr(table_module.ArcLengthTable, "_build_gauss", spy)
    g = torch.Generator().manual_seed(1)
    ctrl = torch.randn(3, 7, 2, generator=g, dtype=F64).requires_grad_()
    table = torcharc.ArcLengthTable(torcharc.BezierSpline(ctrl, degree=3))
    assert builds == [True]
    table.length.sum().backward()
    assert ctrl.grad is not None and bool(ctrl.grad.abs().sum() > 0)
    # The gradient of L is the one the quadrature gives.
    ctrl2 = ctrl.detach().clone().requires_grad_()
    torcharc.arc_length(torcharc.BezierSpline(ctrl2, degree=3),
                        method="quadrature").sum().backward()
    assert torch.allclose(ctrl.grad, ctrl2.grad, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_a_ragged_bucket_measures_only_the_rows_it_splits(dtype, monkeypatch):
    """In a ragged batch a refinement round measures only the parts it makes (each on a row
    of the curve gathered from the packed tensors), with the very knots and lengths of a
    table that measures every row: one near-cusp among 40 easy curves of its bucket costs
    its own parts, not 40 times them."""
    g = torch.Generator().manual_seed(1)
    easy = [torch.randn(7, 2, generator=g, dtype=F64) for _ in range(40)]
    hard = torch.tensor([[0.0, 0.0], [1.0, 1e-3], [-1.0, 1e-3], [0.0, 1e-6], [1.0, 1.0],
                         [2.0, 0.0], [3.0, 1.0]], dtype=F64)
    curve = torcharc.BezierSpline.ragged([p.to(dtype) for p in [*easy, hard]], degree=3)
    measured_rows = []
    original = table_module.ArcLengthTable._measure_kept

    def spy(self, lo, hi, curve=None):
        measured_rows.append(tuple(lo.shape))
        return original(self, lo, hi, curve)

    monkeypatch.setattr(table_module.ArcLengthTable, "_measure_kept", spy)
    # (Without the layout from the speed's zeros, which lays out even the near-cusp in
    # one go: here the rounds are what is tested.)
    monkeypatch.setattr(table_module.ArcLengthTable, "_first_layout", lambda *a: None)
    table = torcharc.RaggedArcLengthTable(curve)
    (_, sub), = table.bucket_curves()
    whole = torcharc.ArcLengthTable(sub)                     # no row selection
    part = table.parts[0]
    assert torch.equal(part.t, whole.t)
    assert torch.equal(part.length, whole.length)
    assert torch.equal(part.lookup_columns, whole.lookup_columns)
    # The first measurement takes every row; a later round split the near-cusp and a few
    # others, and measured only their parts (one part a row of a gathered curve).
    assert measured_rows[0][0] == 41
    assert any(rows < 41 and parts == 1 for rows, parts in measured_rows[1:])
    # And the answers are each curve's alone.
    u = torch.linspace(0, 1, 33, dtype=dtype)
    got = table.t_of_s(u, normalized=True)
    alone = torcharc.ArcLengthTable(torcharc.BezierSpline(hard.to(dtype), degree=3))
    assert torch.equal(got[-1], alone.t_of_s(u, normalized=True))


def test_with_rows_needs_a_function():
    curve = torcharc.Bezier(torch.tensor(NEAR_CUSP, dtype=F64))
    with pytest.raises(TypeError, match="select_rows must be a function"):
        torcharc.ArcLengthTable.with_rows(curve, [0, 1])
    # A rectangular batch built with a row function is the table built without one (its
    # rounds measure the near-cusp's parts on that row alone).
    easy = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0], [3.0, 0.0, 0.0]],
                        dtype=F64)
    batch = torcharc.Bezier(torch.stack([easy, easy, easy, torch.tensor(NEAR_CUSP,
                                                                          dtype=F64)]))
    rows = torcharc.ArcLengthTable.with_rows(
        batch, lambda index: torcharc.Bezier(batch.control_points[index]))
    plain = torcharc.ArcLengthTable(batch)
    assert torch.equal(rows.t, plain.t) and torch.equal(rows.length, plain.length)
    assert "_select_rows" not in rows.__dict__                       # not kept
