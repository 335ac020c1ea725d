"""MLPCurve: shapes, derivatives against finite differences and a hand-written chain rule."""

from __future__ import annotations

import math

import pytest
import torch

import torcharc
from torcharc import MLPCurve

F64 = torch.float64
CUDA = torch.cuda.is_available()


def make(seed: int = 0, **kwargs) -> MLPCurve:
    torch.manual_seed(seed)
    return MLPCurve(**kwargs)


def central_difference(f, t: torch.Tensor, h: float) -> torch.Tensor:
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("batch", [(), (3,), (2, 3)])
def test_shapes(batch):
    curve = make(dim=3, hidden=8, layers=3, batch_shape=batch, fourier_features=2)
    assert curve.batch_shape == batch and curve.dim == 3 and curve.fourier_features == 2
    assert curve.weights[0].shape == (*batch, 5, 8) and curve.weights[-1].shape == (*batch, 8, 3)
    t = torch.linspace(0.0, 1.0, 7)
    d = curve.derivatives(t, 2)
    assert [x.shape for x in d] == [(*batch, 7, 3)] * 3
    tb = torch.rand(*batch, 7)
    assert curve.velocity(tb).shape == (*batch, 7, 3)
    assert curve.speed(tb).shape == (*batch, 7)
    assert curve(torch.tensor(0.5)).shape == (*batch, 3)
    if batch:                                           # independent curves differ
        flat = curve(t).detach().reshape(-1, 7, 3)
        assert float((flat[0] - flat[1]).abs().max()) > 1e-4


@pytest.mark.parametrize("fourier", [0, 3])
def test_velocity_and_acceleration_match_finite_differences(fourier):
    curve = make(dim=2, hidden=16, layers=3, batch_shape=(2,), fourier_features=fourier,
                 dtype=F64)
    t = torch.linspace(0.05, 0.95, 19, dtype=F64)
    p, v, a = curve.derivatives(t, 2)
    h = 1e-5
    torch.testing.assert_close(v, central_difference(curve, t, h), rtol=1e-8, atol=1e-8)
    torch.testing.assert_close(a, central_difference(curve.velocity, t, h), rtol=1e-8,
                               atol=1e-8)
    # Per-sample t of shape (*batch, N) agrees with the shared evaluation.
    torch.testing.assert_close(curve.velocity(t.expand(2, -1)), v)


def test_derivatives_match_hand_written_chain_rule():
    """Two layers, ``P = p0 + t v + W2ᵀ tanh(W1ᵀ x(t) + b1) + b2`` differentiated by hand."""
    fourier = 2
    curve = make(dim=3, hidden=5, layers=2, fourier_features=fourier, dtype=F64)
    t = torch.rand(13, dtype=F64)
    k = torch.arange(1, fourier + 1, dtype=F64)
    x = torch.cat([2 * t[:, None] - 1, torch.sin(math.pi * k * t[:, None]),
                   torch.cos(math.pi * k * t[:, None])], dim=-1)
    dx = torch.cat([2 * torch.ones(13, 1, dtype=F64),
                    math.pi * k * torch.cos(math.pi * k * t[:, None]),
                    -math.pi * k * torch.sin(math.pi * k * t[:, None])], dim=-1)
    w1, w2 = (w.detach() for w in curve.weights)
    b1, b2 = (b.detach() for b in curve.biases)
    z = x @ w1 + b1
    p0, v0 = curve.origin.detach(), curve.direction.detach()
    want_p = p0 + t[:, None] * v0 + torch.tanh(z) @ w2 + b2
    sech2 = 1 - torch.tanh(z) ** 2
    want_v = v0 + (sech2 * (dx @ w1)) @ w2
    got_p, got_v = curve.derivatives(t, 1)
    torch.testing.assert_close(got_p, want_p, rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(got_v, want_v, rtol=1e-12, atol=1e-12)


def test_float32_works_and_matches_float64():
    curve32 = make(dim=2, hidden=12, batch_shape=(3,), fourier_features=1)
    assert curve32.dtype == torch.float32
    t = torch.linspace(0.0, 1.0, 11)
    d32 = curve32.derivatives(t, 2)
    assert all(x.dtype == torch.float32 for x in d32)
    curve64 = curve32.double()
    d64 = curve64.derivatives(t.double(), 2)
    for a, b in zip(d32, d64, strict=True):
        torch.testing.assert_close(a.double(), b, rtol=1e-5, atol=1e-5)


def test_initialisation_is_a_perturbed_unit_segment():
    curve = make(dim=3, batch_shape=(8,), fourier_features=4)
    t = torch.linspace(0.0, 1.0, 50)
    pts = curve(t).detach()
    line = t[:, None] * torch.tensor([1.0, 0.0, 0.0])
    assert float((pts - line).abs().max()) < 0.3
    speed = curve.speed(t).detach()
    assert 0.5 < float(speed.min()) and float(speed.max()) < 1.5
    straight = make(dim=2, layers=1)                    # affine in 2t - 1: a straight line
    assert float(straight.acceleration(t).detach().abs().max()) < 1e-6


def test_gradients_flow_to_parameters_through_velocity():
    curve = make(dim=2, hidden=6, layers=3, batch_shape=(2,), fourier_features=1, dtype=F64)
    t = torch.linspace(0.0, 1.0, 9, dtype=F64)
    curve.speed(t).sum().backward()
    named = dict(curve.named_parameters())
    no_effect = {"origin", f"biases.{len(curve.biases) - 1}"}     # constants drop out of P'
    for name, param in named.items():
        if name in no_effect:
            assert param.grad is None or float(param.grad.abs().max()) == 0.0
        else:
            assert param.grad is not None and float(param.grad.abs().max()) > 0, name
    # The gradient of a velocity loss equals its finite difference in one weight entry.
    w = curve.weights[1]
    analytic = float(w.grad[1, 2, 3])

    def loss() -> float:
        with torch.no_grad():
            return float(curve.speed(t).sum())

    h = 1e-6
    with torch.no_grad():
        w[1, 2, 3] += h
    up = loss()
    with torch.no_grad():
        w[1, 2, 3] -= 2 * h
    down = loss()
    assert abs((up - down) / (2 * h) - analytic) < 1e-7 * max(1.0, abs(analytic))
    curve.zero_grad()
    curve(t).sum().backward()
    assert float(curve.origin.grad.abs().min()) > 0


@pytest.mark.skipif(not hasattr(torcharc, "arc_length"), reason="arc-length API not present")
def test_single_layer_is_a_line_with_closed_form_length_and_gradient():
    # layers=1, no Fourier features: P = p0 + t v + W^T (2t - 1) + b, a segment of velocity
    # v + 2 W^T, so L = |v + 2 W^T| and dL/dv = (v + 2 W^T) / L.
    curve = make(dim=3, layers=1, batch_shape=(2,), dtype=F64)
    velocity = curve.direction.detach() + 2 * curve.weights[0].detach()[..., 0, :]
    want = velocity.norm(dim=-1)
    length = torcharc.arc_length(curve)
    torch.testing.assert_close(length, want, rtol=1e-10, atol=0)
    length.sum().backward()
    torch.testing.assert_close(curve.direction.grad, velocity / want[:, None], rtol=1e-8,
                               atol=1e-10)


def test_dtype_and_device_kept():
    curve = MLPCurve(2, hidden=4, dtype=F64, device="cpu")
    assert curve.dtype == F64 and curve.device == torch.device("cpu")
    assert all(p.dtype == F64 for p in curve.parameters())
    assert curve(torch.linspace(0, 1, 3, dtype=F64)).dtype == F64
    assert curve.float().dtype == torch.float32
    with pytest.raises(ValueError, match="is on"):
        curve(torch.zeros(3, device="meta"))


@pytest.mark.skipif(not CUDA, reason="needs a CUDA device")
def test_cuda():
    curve = make(dim=2, hidden=8, batch_shape=(4,), device="cuda")
    t = torch.linspace(0, 1, 5, device="cuda")
    v = curve.velocity(t)
    assert v.device.type == "cuda"
    torch.testing.assert_close(v.cpu(), curve.cpu().velocity(t.cpu()))


def test_errors():
    with pytest.raises(ValueError, match="dim must be >= 1"):
        MLPCurve(0)
    with pytest.raises(TypeError, match="dim must be an int"):
        MLPCurve(2.0)
    with pytest.raises(ValueError, match="layers must be >= 1"):
        MLPCurve(2, layers=0)
    with pytest.raises(ValueError, match="hidden must be >= 1"):
        MLPCurve(2, hidden=0)
    with pytest.raises(ValueError, match="fourier_features must be >= 0"):
        MLPCurve(2, fourier_features=-1)
    with pytest.raises(TypeError, match="dtype must be a floating torch.dtype"):
        MLPCurve(2, dtype=torch.int64)
    with pytest.raises(ValueError, match="batch_shape must hold non-negative sizes"):
        MLPCurve(2, batch_shape=(-1,))
