"""Closest point on curves against closed forms (circle, helix) and brute-force sampling."""

from __future__ import annotations

import math

import pytest
import torch

from torcharc import ArcLengthTable, CatmullRom, Circle, Helix
from torcharc.geometry import closest_point

F64 = torch.float64


def test_circle_closed_form():
    r = 2.0
    curve = Circle(torch.tensor(r, dtype=F64))
    gen = torch.Generator().manual_seed(0)
    q = torch.randn(200, 2, generator=gen, dtype=F64) * 3
    q = q[q.norm(dim=-1) > 0.1]                              # the centre is equidistant
    hit = closest_point(curve, q, table=ArcLengthTable(curve, size=64))
    radius = q.norm(dim=-1, keepdim=True)
    assert torch.allclose(hit.point, r * q / radius, atol=1e-12)
    assert torch.allclose(hit.distance, (radius[:, 0] - r).abs(), atol=1e-12)
    angle = torch.remainder(torch.atan2(q[:, 1], q[:, 0]), 2 * math.pi)
    # t and s are measured from angle 0; at the seam t = 0 and t = 1 are the same point
    dt = torch.remainder(hit.t - angle / (2 * math.pi) + 0.5, 1.0) - 0.5
    assert dt.abs().max() < 1e-12
    assert torch.allclose(hit.s, r * 2 * math.pi * hit.t, atol=1e-9)


def test_seam_of_closed_curve():
    curve = Circle(torch.tensor(1.0, dtype=F64))
    q = torch.tensor([[2 * math.cos(-0.01), 2 * math.sin(-0.01)]], dtype=F64)
    hit = closest_point(curve, q, table=ArcLengthTable(curve, size=64))
    assert math.isclose(float(hit.t), 1 - 0.01 / (2 * math.pi), rel_tol=1e-12)
    assert math.isclose(float(hit.distance), 1.0, rel_tol=1e-12)


def test_points_on_helix_recover_their_parameter():
    curve = Helix(1.0, 0.7, 3.0).double()
    t = torch.rand(300, generator=torch.Generator().manual_seed(1), dtype=F64)
    hit = closest_point(curve, curve(t))                     # s by quadrature, no table
    assert torch.allclose(hit.t, t, atol=1e-10)
    assert hit.distance.max() < 1e-9
    assert torch.allclose(hit.s, curve.exact_length() * t, atol=1e-8)


def test_matches_brute_force_on_random_splines():
    gen = torch.Generator().manual_seed(2)
    curve = CatmullRom(torch.randn(3, 5, 3, generator=gen, dtype=F64))
    q = torch.randn(3, 100, 3, generator=gen, dtype=F64)
    hit = closest_point(curve, q, table=ArcLengthTable(curve, size=32))
    dense = curve(torch.linspace(0, 1, 40001, dtype=F64))
    brute = torch.cdist(q, dense).min(-1).values
    assert bool((hit.distance <= brute + 1e-12).all())        # never worse than dense sampling
    assert (brute - hit.distance).max() < 1e-6                 # and as good up to its spacing
    assert torch.allclose((hit.point - q).norm(dim=-1), hit.distance, atol=1e-14)


def test_shared_queries_and_single_point_shapes():
    curve = Helix(torch.tensor([1.0, 2.0], dtype=F64), 1.0, 1.0)
    table = ArcLengthTable(curve, size=32)
    hit = closest_point(curve, torch.zeros(5, 3, dtype=F64) + 0.3, table=table)
    assert hit.point.shape == (2, 5, 3) and hit.t.shape == (2, 5)
    one = closest_point(curve, torch.tensor([3.0, 0.0, 0.0], dtype=F64), table=table)
    assert one.t.shape == (2,) and one.point.shape == (2, 3)


def test_gradients_closed_form():
    r = torch.tensor(1.5, dtype=F64, requires_grad=True)
    curve = Circle(r, learnable=False)
    q = torch.tensor([[3.0, 1.0], [0.2, -0.4]], dtype=F64, requires_grad=True)
    hit = closest_point(curve, q, table=ArcLengthTable(curve, size=32))
    weights = torch.tensor([1.0, 2.0], dtype=F64)
    (hit.distance * weights).sum().backward()
    radius = q.detach().norm(dim=-1, keepdim=True)
    sign = torch.sign(radius - 1.5)                          # outside: +1, inside: -1
    expected = weights[:, None] * sign * q.detach() / radius   # ∇_q |‖q‖ - r|
    assert torch.allclose(q.grad, expected, atol=1e-12)
    assert math.isclose(float(r.grad), -float((weights * sign[:, 0]).sum()), rel_tol=1e-12)


def test_float32():
    curve = Circle(torch.tensor(1.0))
    hit = closest_point(curve, torch.tensor([[0.0, 3.0]]), table=ArcLengthTable(curve, size=16))
    assert hit.t.dtype == torch.float32
    assert abs(float(hit.t) - 0.25) < 1e-6 and abs(float(hit.distance) - 2.0) < 1e-6


def test_closest_point_errors():
    curve = Circle(torch.tensor(1.0, dtype=F64))
    with pytest.raises(ValueError, match="D = 2"):
        closest_point(curve, torch.zeros(4, 3, dtype=F64))
    with pytest.raises(ValueError, match="batch shape broadcasting to the curve's"):
        closest_point(curve, torch.zeros(3, 4, 2, dtype=F64))
    with pytest.raises(ValueError, match="samples must be >= 1"):
        closest_point(curve, torch.zeros(1, 2, dtype=F64), samples=0)
    with pytest.raises(TypeError, match="curve must be a torcharc Curve"):
        closest_point(None, torch.zeros(1, 2))
    with pytest.raises(ValueError, match="must be finite"):
        closest_point(curve, torch.tensor([[float("nan"), 0.0]], dtype=F64))
