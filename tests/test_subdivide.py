"""The one-step layout of intervals from their measured errors (``arclength.subdivide``)."""

from __future__ import annotations

import pytest
import torch

from torcharc.arclength.subdivide import parts_needed, subdivide

F64 = torch.float64


def _parts(knots, new):
    """How many of the new intervals each old interval was split into."""
    return torch.searchsorted(new.contiguous(), knots.contiguous()).diff(dim=-1)


def test_fixed_total_gives_spare_parts_to_the_largest_errors():
    """With one spare part it goes to the interval whose error is largest, wherever that is
    (a running-sum rounding would put it where the sum crosses a half instead)."""
    knots = torch.linspace(0, 1, 11, dtype=F64)
    for worst in (0, 3, 9):
        err = torch.ones(10, dtype=F64)
        err[worst] = 16.0
        new = subdivide(knots, err, None, 64, 4, total=11)
        parts = _parts(knots, new)
        assert int(parts.sum()) == 11 and int(parts[worst]) == 2, parts


@pytest.mark.parametrize("order", [2, 4])
def test_fixed_total_equidistributes_the_predicted_error(order):
    """One part each, the rest in proportion to err^(1/order) (which equalises the predicted
    errors err/parts^order), each count within one of its share."""
    g = torch.Generator().manual_seed(3)
    knots = torch.linspace(0, 1, 9, dtype=F64).expand(4, 9)
    err = torch.rand(4, 8, generator=g, dtype=F64) ** 3 + 1e-6
    new = subdivide(knots, err, None, 256, order, total=200)
    assert new.shape == (4, 201)
    assert bool((new.diff(dim=-1) > 0).all())
    parts = _parts(knots, new).to(F64)
    assert bool((parts.sum(-1) == 200).all())
    weight = err ** (1 / order)
    ideal = 1 + weight / weight.sum(-1, keepdim=True) * (200 - 8)
    assert float((parts - ideal).abs().max()) <= 1.0 + 1e-9


def test_fixed_total_keeps_old_knots_and_skips_empty_intervals():
    knots = torch.tensor([[0.0, 0.25, 0.25, 0.5, 1.0]], dtype=F64)   # one zero-width interval
    err = torch.tensor([[1.0, 5.0, 1.0, 1.0]], dtype=F64)
    new = subdivide(knots, err, None, 64, 4, total=12)
    assert new.shape == (1, 13)
    assert bool(torch.isin(knots, new).all())
    assert int((new.diff(dim=-1) == 0).sum()) == 0


def test_budget_mode_meets_the_predicted_parts():
    knots = torch.linspace(0, 1, 5, dtype=F64)
    err = torch.tensor([1e-3, 1e-6, 1e-9, 1e-4], dtype=F64)
    budget = torch.tensor(1e-8, dtype=F64)
    new = subdivide(knots, err, budget, 10_000, 4)
    parts = _parts(knots, new)
    assert bool((parts >= parts_needed(err, budget, 4).long()).all())
