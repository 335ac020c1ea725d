"""Polylines against NumPy's linear interpolation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torcharc import Polyline

F64 = torch.float64
POINTS = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 3.0, 0.0], [0.0, 3.0, 4.0]],
                      dtype=F64)


def interp_reference(p: np.ndarray, t: np.ndarray, closed: bool) -> np.ndarray:
    q = np.concatenate([p, p[:1]]) if closed else p
    knots = np.linspace(0.0, 1.0, len(q))
    return np.stack([np.interp(t, knots, q[:, j]) for j in range(q.shape[1])], axis=-1)


@pytest.mark.parametrize("closed", [False, True])
def test_positions_match_linear_interpolation(closed, dtype, tol):
    t = np.linspace(0.0, 1.0, 61)
    curve = Polyline(POINTS.to(dtype), closed=closed)
    got = curve(torch.from_numpy(t).to(dtype))
    assert got.dtype == dtype
    want = torch.from_numpy(interp_reference(POINTS.numpy(), t, closed)).to(dtype)
    torch.testing.assert_close(got, want, **tol)


@pytest.mark.parametrize("closed", [False, True])
def test_derivatives_are_piecewise_constant(closed):
    curve = Polyline(POINTS, closed=closed)
    m = curve.num_segments
    assert m == (4 if closed else 3)
    q = torch.cat([POINTS, POINTS[:1]]) if closed else POINTS
    k = torch.arange(m)
    t = (k + 0.37) / m
    out = curve.derivatives(t, 3)
    torch.testing.assert_close(out[1], m * (q[k + 1] - q[k]))
    assert torch.count_nonzero(out[2]) == 0 and torch.count_nonzero(out[3]) == 0
    torch.testing.assert_close(curve.speed(t), m * (q[1:] - q[:-1]).norm(dim=-1))


def test_closed_and_breakpoints():
    open_, loop = Polyline(POINTS), Polyline(POINTS, closed=True)
    assert not open_.closed and loop.closed
    torch.testing.assert_close(loop(1.0), loop(0.0))
    torch.testing.assert_close(open_(1.0), POINTS[-1])
    torch.testing.assert_close(open_.breakpoints, torch.linspace(0, 1, 4, dtype=F64))
    torch.testing.assert_close(loop.breakpoints, torch.linspace(0, 1, 5, dtype=F64))
    # The velocity jumps at every joint: uniform mapping, unequal segments.
    joints = open_.breakpoints[1:-1]
    h = 1e-9
    assert ((open_.velocity(joints - h) - open_.velocity(joints)).norm(dim=-1) > 1).all()


def test_segment_control_points_and_gradients():
    pts = POINTS.clone()
    curve = Polyline(pts, closed=True, learnable=True)
    segs = curve.segment_control_points()
    assert segs.shape == (4, 2, 3) and curve.degree == 1
    torch.testing.assert_close(segs[-1], torch.stack([POINTS[-1], POINTS[0]]))
    curve(torch.linspace(0, 1, 9, dtype=F64)).sum().backward()
    assert torch.isfinite(curve.points.grad).all() and curve.points.grad.abs().sum() > 0
    assert "closed=True" in repr(curve)


@settings(max_examples=10, deadline=None)
@given(n=st.integers(2, 8), closed=st.booleans(), seed=st.integers(0, 2**31 - 1))
def test_batched_matches_interp(n, closed, seed):
    g = torch.Generator().manual_seed(seed)
    pts = torch.randn(3, n, 2, generator=g, dtype=F64)
    t = torch.rand(3, 11, generator=g, dtype=F64)
    got = Polyline(pts, closed=closed)(t)
    for b in range(3):
        np.testing.assert_allclose(got[b].numpy(),
                                   interp_reference(pts[b].numpy(), t[b].numpy(), closed),
                                   atol=1e-12)


def test_errors():
    with pytest.raises(ValueError, match=r"points needs at least 2 points.*\(n = 1\)"):
        Polyline(POINTS[:1])
    with pytest.raises(TypeError, match="closed must be a bool"):
        Polyline(POINTS, closed="yes")
    with pytest.raises(ValueError, match="points must be finite"):
        Polyline(torch.tensor([[0.0, 0.0], [float("inf"), 1.0]]))


def test_gradcheck_points_and_t():
    t = torch.tensor([0.1, 0.4, 0.6, 0.9], dtype=F64, requires_grad=True)
    pts = POINTS.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p, s: Polyline(p, closed=True)(s), (pts, t))
