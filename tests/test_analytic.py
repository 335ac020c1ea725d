"""Arcs, circles and helices against their closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torcharc import Arc, Circle, Helix

F64 = torch.float64


def chord_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def richardson_length(curve, n: int = 4000) -> np.ndarray:
    """Inscribed-polygon length extrapolated from n and 2n chords (error O(n^-4))."""
    out = []
    for k in (n, 2 * n):
        pts = curve(torch.linspace(0, 1, k + 1, dtype=F64)).detach().numpy()
        out.append(np.linalg.norm(np.diff(pts, axis=-2), axis=-1).sum(-1))
    return (4 * out[1] - out[0]) / 3


# ---------------------------------------------------------------------------- arcs, circles
def test_arc_matches_cos_sin(dtype, tol):
    r, c, a0, sweep = 2.0, (1.0, -3.0), 0.3, -4.0
    curve = Arc(torch.tensor(r, dtype=dtype), torch.tensor(c, dtype=dtype), a0, sweep)
    assert curve.dtype == dtype and curve.dim == 2 and curve.batch_shape == ()
    t = np.linspace(0.0, 1.0, 25)
    th = a0 + sweep * t
    want = [
        np.stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)], -1),
        r * sweep * np.stack([-np.sin(th), np.cos(th)], -1),
        -r * sweep**2 * np.stack([np.cos(th), np.sin(th)], -1),
        r * sweep**3 * np.stack([np.sin(th), -np.cos(th)], -1),
    ]
    got = curve.derivatives(torch.from_numpy(t).to(dtype), 3)
    for k in range(4):
        scale = r * abs(sweep) ** k + (abs(c[1]) if k == 0 else 0)
        torch.testing.assert_close(got[k], torch.from_numpy(want[k]).to(dtype),
                                   rtol=tol["rtol"], atol=tol["atol"] * 10 * scale)
    torch.testing.assert_close(curve.speed(torch.tensor([0.5], dtype=dtype)),
                               torch.tensor([r * abs(sweep)], dtype=dtype), **tol)


def test_circle_is_closed_with_exact_length():
    circle = Circle(torch.tensor([1.0, 2.5], dtype=F64), center=torch.zeros(2, 2, dtype=F64))
    assert circle.closed and circle.batch_shape == (2,)
    torch.testing.assert_close(circle(1.0), circle(0.0))
    torch.testing.assert_close(circle.exact_length(),
                               torch.tensor([2 * math.pi, 5 * math.pi], dtype=F64))
    np.testing.assert_allclose(richardson_length(circle), circle.exact_length().numpy(),
                               rtol=1e-10)


def test_arc_closed_only_for_full_turn():
    assert not Arc(sweep=math.pi).closed
    assert Arc(sweep=-2 * math.pi).closed
    assert not Arc(sweep=torch.tensor([2 * math.pi, 1.0])).closed


def test_arc_exact_length_and_gradient():
    radius = torch.tensor([0.5, 3.0], dtype=F64)
    sweep = torch.tensor([1.0, -2.5], dtype=F64)
    arc = Arc(radius, sweep=sweep, learnable=True)
    assert {n for n, _ in arc.named_parameters()} == {"radius", "center", "start_angle",
                                                      "sweep"}
    length = arc.exact_length()
    torch.testing.assert_close(length, radius * sweep.abs())
    np.testing.assert_allclose(richardson_length(arc), length.detach().numpy(), rtol=1e-10)
    length.sum().backward()
    torch.testing.assert_close(arc.radius.grad, sweep.abs())
    torch.testing.assert_close(arc.sweep.grad, radius * sweep.sign())


def test_arc_batch_from_any_parameter():
    # Only the center carries the batch: every derivative still has the full batch shape.
    arc = Arc(1.0, center=torch.randn(3, 2, dtype=F64))
    t = torch.linspace(0, 1, 5, dtype=F64)
    for d in arc.derivatives(t, 3):
        assert d.shape == (3, 5, 2)
    torch.testing.assert_close(arc.velocity(t)[0], arc.velocity(t)[2])
    assert arc.derivatives(torch.rand(4, 1, 5, dtype=F64), 2)[2].shape == (4, 3, 5, 2)


def test_zero_radius_has_finite_speed_gradient():
    arc = Arc(torch.tensor(0.0, dtype=F64), learnable=True)
    speed = arc.speed(torch.linspace(0, 1, 5, dtype=F64))
    assert torch.count_nonzero(speed) == 0
    speed.sum().backward()
    assert torch.isfinite(arc.radius.grad)


def test_arc_errors():
    with pytest.raises(ValueError, match=r"center must have shape \(\*batch, 2\), got \(3,\)"):
        Arc(center=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="radius must be >= 0"):
        Arc(radius=-1.0)
    with pytest.raises(ValueError, match="radius must be finite"):
        Arc(radius=math.nan)
    with pytest.raises(TypeError, match="radius must be a floating-point tensor"):
        Arc(radius=torch.tensor(2))
    with pytest.raises(ValueError, match=r"batch shapes do not broadcast.*\(2,\).*\(3,\)"):
        Arc(radius=torch.ones(2), center=torch.zeros(3, 2))


# ---------------------------------------------------------------------------- helices
def helix_closed_forms(r, pitch, turns, t):
    w = 2 * math.pi * turns
    h = pitch * turns
    th = w * t
    c, s, one, zero = np.cos(th), np.sin(th), np.ones_like(t), np.zeros_like(t)
    return [
        np.stack([r * c, r * s, h * t], -1),
        np.stack([-r * w * s, r * w * c, h * one], -1),
        np.stack([-r * w**2 * c, -r * w**2 * s, zero], -1),
        np.stack([r * w**3 * s, -r * w**3 * c, zero], -1),
    ]


def test_helix_derivatives_match_closed_forms():
    r, pitch, turns = 1.5, 0.7, 2.5
    helix = Helix(torch.tensor(r, dtype=F64), pitch, turns)
    t = np.linspace(0.0, 1.0, 31)
    got = helix.derivatives(torch.from_numpy(t), 3)
    for k, want in enumerate(helix_closed_forms(r, pitch, turns, t)):
        np.testing.assert_allclose(got[k].numpy(), want, rtol=1e-12,
                                   atol=1e-12 * (2 * math.pi * turns) ** k)


def test_helix_exact_length():
    helix = Helix(torch.tensor([1.0, 0.2], dtype=F64), torch.tensor([0.5, 3.0], dtype=F64),
                  torch.tensor([3.0, 1.0], dtype=F64))
    want = np.array([3.0 * math.hypot(2 * math.pi * 1.0, 0.5),
                     1.0 * math.hypot(2 * math.pi * 0.2, 3.0)])
    np.testing.assert_allclose(helix.exact_length().numpy(), want, rtol=1e-14)
    np.testing.assert_allclose(richardson_length(helix), want, rtol=1e-10)


def test_helix_curvature_torsion_from_derivatives():
    radius = torch.tensor([1.0, 2.0, 0.5], dtype=F64)
    pitch = torch.tensor([0.3, -1.0, 4.0], dtype=F64)
    helix = Helix(radius, pitch, 1.5)
    kappa, tau = helix.curvature_torsion()
    _, d1, d2, d3 = helix.derivatives(torch.linspace(0, 1, 7, dtype=F64), 3)
    cross = torch.linalg.cross(d1, d2)
    kappa_num = cross.norm(dim=-1) / d1.norm(dim=-1) ** 3
    tau_num = (cross * d3).sum(-1) / cross.norm(dim=-1) ** 2
    torch.testing.assert_close(kappa_num, kappa[:, None].expand(3, 7))
    torch.testing.assert_close(tau_num, tau[:, None].expand(3, 7))


@pytest.mark.parametrize("batched", ["radius", "pitch", "turns"])
def test_helix_batch_from_any_parameter(batched):
    params = {"radius": 1.0, "pitch": 0.5, "turns": 2.0}
    params[batched] = torch.tensor([1.0, 2.0, 3.0])
    helix = Helix(**params)
    assert helix.batch_shape == (3,) and helix.dim == 3
    t = torch.linspace(0, 1, 4)
    for d in helix.derivatives(t, 3):
        assert d.shape == (3, 4, 3)
    assert helix(0.5).shape == (3, 3)


def test_helix_dtype_and_learnable(dtype):
    helix = Helix(torch.tensor(1.0, dtype=dtype), learnable=True)
    assert helix.dtype == dtype
    assert all(p.dtype == dtype for p in helix.parameters())
    helix.exact_length().backward()
    assert torch.isfinite(helix.radius.grad) and torch.isfinite(helix.pitch.grad)


def test_helix_errors():
    with pytest.raises(ValueError, match="pitch must be finite"):
        Helix(pitch=math.inf)
    with pytest.raises(TypeError, match="turns must be a torch.Tensor"):
        Helix(turns="two")
