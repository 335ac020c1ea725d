"""A "gauss" table's Gauss–Legendre nodes per interval: the choice by dtype and query count,
the ``nodes=`` option, and its checks."""

from __future__ import annotations

import pytest
import torch

import torcharc
from torcharc import methods
from torcharc.arclength import interpolant

F32, F64 = torch.float32, torch.float64


def _spline(dtype, batch=3, segments=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(batch, 3 * segments + 1, 2, generator=g, dtype=F64).cumsum(-2)
    return torcharc.BezierSpline(points.to(dtype), degree=3)


@pytest.mark.parametrize("dtype, queries, nodes", [
    (F32, None, 8), (F32, 2, 12), (F32, interpolant.FEW_QUERIES, 12),
    (F32, interpolant.FEW_QUERIES + 1, 8), (F32, 1001, 8),
    (F64, None, 12), (F64, 2, 16), (F64, interpolant.FEW_QUERIES, 16),
    (F64, interpolant.FEW_QUERIES + 1, 12), (F64, 1001, 12)])
def test_the_node_count_follows_the_dtype_and_the_queries(dtype, queries, nodes):
    table = methods.Table().build(_spline(dtype), queries)
    assert table._nodes == nodes
    assert table.series.shape[0] == nodes + 1


def test_an_explicit_node_count_wins_and_a_default_table_keeps_its_own():
    assert methods.Table(nodes=8).build(_spline(F32), 16)._nodes == 8
    assert methods.Table(nodes=8).build(_spline(F64))._nodes == 8
    assert torcharc.ArcLengthTable(_spline(F32), nodes=12)._nodes == 12
    assert torcharc.ArcLengthTable(_spline(F32))._nodes == 8
    # A half-precision curve is measured in float32: its few-queries table has 12 nodes.
    half = _spline(F32).to(torch.float16)
    assert methods.Table().build(half, 33)._nodes == 12


@pytest.mark.parametrize("dtype, few, usual", [(F32, 12, 8), (F64, 16, 12)])
def test_sample_constant_speed_with_few_points_uses_the_few_queries_table(dtype, few, usual):
    """The default path at N <= 64 is the table with more nodes, to the bit."""
    curve = _spline(dtype)
    u = torch.linspace(0, 1, 64, dtype=dtype)
    alone = torcharc.invert(curve, u, normalized=True,
                            table=torcharc.ArcLengthTable(curve, nodes=few))
    assert torch.equal(torcharc.sample_constant_speed(curve, 64).t, alone)
    other = torcharc.invert(curve, u, normalized=True,
                            table=torcharc.ArcLengthTable(curve, nodes=usual))
    assert not torch.equal(alone, other)          # (the two tables are different ones)


@pytest.mark.parametrize("dtype", [F32, F64])
@pytest.mark.parametrize("nodes", interpolant.NODE_CHOICES)
def test_either_node_count_meets_the_default_tolerance(dtype, nodes):
    """Against float64 adaptive quadrature (its own accuracy checked elsewhere against
    mpmath): within the default table tolerance in float64, a few float32 roundings in
    float32."""
    curve = _spline(dtype, batch=6, segments=8, seed=3)
    u = torch.linspace(0, 1, 257, dtype=dtype)
    t = torcharc.invert(curve, u, normalized=True, method=methods.Table(nodes=nodes))
    exact = _spline(F64, batch=6, segments=8, seed=3)
    s = torcharc.arc_length(exact, t.double(), method="quadrature")
    L = torcharc.arc_length(exact, method="quadrature").unsqueeze(-1)
    err = float(((s - u.double() * L).abs() / L).max())
    assert err <= (1e-10 if dtype == F64 else 1e-6), err


def test_a_ragged_batch_with_few_points_is_each_curve_alone():
    data = [torch.randn(3 * m + 1, 2, generator=torch.Generator().manual_seed(m)).cumsum(0)
            for m in (1, 3, 6, 2)]
    ragged = torcharc.BezierSpline.ragged(data, degree=3)
    t = torcharc.sample_constant_speed(ragged, 48).t
    for i, d in enumerate(data):
        alone = torcharc.sample_constant_speed(torcharc.BezierSpline(d, degree=3), 48).t
        torch.testing.assert_close(t[i], alone, rtol=0, atol=4e-7)
    assert all(part._nodes == 12 for part in methods.Table().build(ragged, 48).parts)
    assert all(part._nodes == 8 for part in methods.Table().build(ragged, 65).parts)


@pytest.mark.parametrize("options", [dict(nodes=7), dict(nodes=32), dict(nodes=True),
                                     dict(nodes=12.0), dict(nodes="12")])
def test_an_unknown_node_count_is_a_clear_error(options):
    with pytest.raises(ValueError, match=r"nodes must be one of \(8, 12, 16\).*got"):
        methods.Table(**options)
    with pytest.raises(ValueError, match="nodes must be one of"):
        torcharc.ArcLengthTable(_spline(F64), **options)
    with pytest.raises(ValueError, match="nodes must be one of"):
        torcharc.invert(_spline(F64), torch.linspace(0, 1, 5, dtype=F64), method="table",
                        **options)


@pytest.mark.parametrize("options", [dict(size=64), dict(mode="chord"),
                                     dict(interpolation="hermite", tol=1e-8)])
def test_nodes_without_a_gauss_table_is_a_clear_error(options):
    with pytest.raises(ValueError, match="nodes applies to interpolation='gauss' only"):
        methods.Table(nodes=12, **options)
    with pytest.raises(ValueError, match="nodes applies to interpolation='gauss' only"):
        torcharc.ArcLengthTable(_spline(F64), nodes=12, **options)
