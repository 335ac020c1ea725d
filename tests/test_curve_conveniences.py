"""The arc-length shortcuts every curve has (three.js's getLength, getPointAt and
getSpacedPoints): ``arc_length``, ``point_at`` and ``spaced_points``, against closed forms."""

from __future__ import annotations

import math

import pytest
import torch

import torcharc

F64 = torch.float64


def test_arc_length_of_circles_and_a_helix():
    circles = torcharc.Circle(radius=torch.tensor([1.0, 2.5], dtype=F64))
    torch.testing.assert_close(circles.arc_length(),
                               torch.tensor([2 * math.pi, 5 * math.pi], dtype=F64))
    t = torch.tensor([0.0, 0.25, 1.0], dtype=F64)
    torch.testing.assert_close(circles.arc_length(t)[1], 5 * math.pi * t)
    helix = torcharc.Helix(radius=torch.tensor(1.0, dtype=F64), pitch=2.0, turns=3.0)
    expected = 3 * math.sqrt((2 * math.pi) ** 2 + 2.0**2)        # per turn: √((2πr)² + pitch²)
    assert float(helix.arc_length()) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("method", ["table", "newton", "ode"])
def test_point_at_is_the_point_at_that_fraction_of_the_length(method):
    # A circle started at angle 0: the point at u is at angle 2πu, whatever the method.
    circle = torcharc.Circle(radius=torch.tensor(2.0, dtype=F64))
    u = torch.tensor([0.0, 0.1, 0.5, 0.9, 1.0], dtype=F64)
    expected = 2.0 * torch.stack([torch.cos(2 * math.pi * u), torch.sin(2 * math.pi * u)], -1)
    torch.testing.assert_close(circle.point_at(u, method=method), expected, atol=1e-7, rtol=0)


def test_point_at_on_an_unevenly_parametrised_line():
    # Control points bunched at the start: constant t is not constant speed, u is.
    line = torcharc.Bezier(torch.tensor([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [3.0, 0.0]],
                                        dtype=F64))
    assert line(torch.tensor(0.5, dtype=F64))[0] < 1.0           # t = 1/2 is not half way
    torch.testing.assert_close(line.point_at(0.5), torch.tensor([1.5, 0.0], dtype=F64),
                               atol=1e-9, rtol=0)
    torch.testing.assert_close(line.spaced_points(7)[:, 0], torch.linspace(0, 3, 7, dtype=F64),
                               atol=1e-9, rtol=0)


def test_shapes():
    curves = torcharc.Bezier(torch.randn(3, 4, 2, dtype=F64))
    assert curves.arc_length().shape == (3,)
    assert curves.point_at(0.25).shape == (3, 2)                 # a scalar u
    assert curves.point_at(torch.tensor(0.25, dtype=F64)).shape == (3, 2)
    assert curves.point_at(torch.linspace(0, 1, 5, dtype=F64)).shape == (3, 5, 2)
    assert curves.point_at(torch.rand(3, 5, dtype=F64)).shape == (3, 5, 2)
    assert curves.spaced_points(6).shape == (3, 6, 2)
    one = torcharc.Bezier(torch.randn(4, 2, dtype=F64))
    assert one.point_at(0.5).shape == (2,) and one.point_at([0.0, 1.0]).shape == (2, 2)


def test_a_table_is_reused_and_gradients_flow():
    control = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]], dtype=F64, requires_grad=True)
    curve = torcharc.Bezier(control)
    table = torcharc.ArcLengthTable(curve)
    u = torch.linspace(0, 1, 9, dtype=F64)
    torch.testing.assert_close(curve.point_at(u, table=table), curve.point_at(u))
    curve.spaced_points(9, table=table).sum().backward()
    assert torch.isfinite(control.grad).all()


def test_an_arc_length_curve_has_them_too():
    # ArcLengthCurve keeps its ``length`` buffer; the shortcut is a method of another name.
    q = torcharc.reparametrize(torcharc.Circle(radius=torch.tensor(1.5, dtype=F64)))
    torch.testing.assert_close(q.arc_length(), q.length)
    torch.testing.assert_close(q.point_at(0.25), torch.tensor([0.0, 1.5], dtype=F64),
                               atol=1e-7, rtol=0)
