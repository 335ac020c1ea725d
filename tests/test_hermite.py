"""Hermite splines against the cubic Hermite basis written out."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torcharc import Hermite

F64 = torch.float64


def hermite_reference(p: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``h00 P_k + h10 T_k + h01 P_k+1 + h11 T_k+1`` on segment ``k`` of the uniform mapping."""
    m = p.shape[0] - 1
    out = []
    for tj in t:
        k = min(int(math.floor(tj * m)), m - 1)
        u = tj * m - k
        h00 = 2 * u**3 - 3 * u**2 + 1
        h10 = u**3 - 2 * u**2 + u
        h01 = -2 * u**3 + 3 * u**2
        h11 = u**3 - u**2
        out.append(h00 * p[k] + h10 * v[k] + h01 * p[k + 1] + h11 * v[k + 1])
    return np.stack(out)


def data(n=5, dim=3, seed=0, batch=()):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(*batch, n, dim, generator=g, dtype=F64),
            torch.randn(*batch, n, dim, generator=g, dtype=F64))


def test_matches_hermite_basis():
    p, v = data()
    t = np.linspace(0.0, 1.0, 57)
    got = Hermite(p, v)(torch.from_numpy(t)).numpy()
    np.testing.assert_allclose(got, hermite_reference(p.numpy(), v.numpy(), t), atol=1e-12)


def test_interpolates_points_and_tangents(tol, dtype):
    p, v = data(6, 2, seed=1)
    p, v = p.to(dtype), v.to(dtype)
    curve = Hermite(p, v)
    m = 5
    knots = torch.arange(m + 1, dtype=dtype) / m
    pos, vel = curve.derivatives(knots, 1)
    torch.testing.assert_close(pos, p, **tol)
    # dP/dt = m·T at every knot (t = 1 included, from the last segment).
    torch.testing.assert_close(vel, m * v, rtol=tol["rtol"], atol=10 * m * tol["atol"])


def test_is_c1_at_joints():
    p, v = data(5, 3, seed=2)
    curve = Hermite(p, v)
    m = 4
    knots = torch.arange(1, m, dtype=F64) / m
    h = 1e-9
    v_left, v_right = curve.velocity(knots - h), curve.velocity(knots)
    torch.testing.assert_close(v_left, v_right, rtol=0, atol=1e-6)
    torch.testing.assert_close(v_right, m * v[1:-1])


def test_derivatives_are_exact():
    p, v = data(4, 2, seed=3)
    curve = Hermite(p, v)
    t = torch.linspace(0.02, 0.98, 13, dtype=F64).requires_grad_(True)
    out = curve.derivatives(t, 3)
    # Reference: autograd of the position through t (t-derivative of the same mapping).
    for k in range(3):
        cols = [torch.autograd.grad(out[k][:, j].sum(), t, retain_graph=True)[0]
                for j in range(2)]
        torch.testing.assert_close(torch.stack(cols, -1), out[k + 1], rtol=1e-10, atol=1e-10)


def test_segment_control_points_and_gradients():
    p, v = data(3, 2, seed=4)
    curve = Hermite(p, v, learnable=True)
    assert {n for n, _ in curve.named_parameters()} == {"points", "tangents"}
    segs = curve.segment_control_points()
    assert segs.shape == (2, 4, 2) and curve.degree == 3 and curve.num_segments == 2
    torch.testing.assert_close(segs[1, 1], p[1] + v[1] / 3)
    torch.testing.assert_close(segs[1, 2], p[2] - v[2] / 3)
    loss = curve(torch.linspace(0, 1, 11, dtype=F64)).square().sum() + segs.sum()
    loss.backward()
    for param in (curve.points, curve.tangents):
        assert param.grad is not None and torch.isfinite(param.grad).all()
        assert param.grad.abs().sum() > 0


@settings(max_examples=10, deadline=None)
@given(n=st.integers(2, 6), batch=st.integers(1, 3), seed=st.integers(0, 2**31 - 1))
def test_batched_equals_per_curve(n, batch, seed):
    p, v = data(n, 2, seed=seed, batch=(batch,))
    t = torch.linspace(0, 1, 9, dtype=F64)
    got = Hermite(p, v)(t)
    for b in range(batch):
        np.testing.assert_allclose(got[b].numpy(),
                                   hermite_reference(p[b].numpy(), v[b].numpy(), t.numpy()),
                                   atol=1e-12)


def test_dtype_promotion():
    p, v = data(3, 2)
    curve = Hermite(p.float(), v)
    assert curve.dtype == F64 and curve.points.dtype == curve.tangents.dtype == F64


def test_errors():
    p, v = data(4, 2)
    with pytest.raises(ValueError, match=r"points of shape \(4, 2\) and tangents of shape "
                                         r"\(3, 2\)"):
        Hermite(p, v[:3])
    with pytest.raises(ValueError, match=r"points needs at least 2 points"):
        Hermite(p[:1], v[:1])
    with pytest.raises(TypeError, match="tangents must be a floating-point tensor"):
        Hermite(p, v.long())
    with pytest.raises(ValueError, match="tangents must be finite"):
        Hermite(p, torch.full_like(v, math.nan))
    with pytest.raises(ValueError, match=r"tangents must have shape \(\*batch, n, D\)"):
        Hermite(p, v[0])


def test_gradcheck_points_tangents():
    p, v = data(3, 2, seed=5)
    t = torch.tensor([0.0, 0.3, 0.5, 0.8, 1.0], dtype=F64)

    def f(points, tangents):
        return Hermite(points, tangents).derivatives(t, 2)[0:3]

    assert torch.autograd.gradcheck(f, (p.requires_grad_(True), v.requires_grad_(True)))
