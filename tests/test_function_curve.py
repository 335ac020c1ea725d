"""FunctionCurve: forward-mode derivatives against closed forms, batching, gradients, errors."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

import torcharc
from torcharc import FunctionCurve
from torcharc.curves.function import forward_mode_derivatives

F64 = torch.float64
TWO_PI = 2 * math.pi
TOL = {torch.float32: {"rtol": 1e-5, "atol": 2e-4}, torch.float64: {"rtol": 1e-12, "atol": 1e-11}}
CUDA = torch.cuda.is_available()


def circle(t: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(TWO_PI * t), torch.sin(TWO_PI * t)], dim=-1)


def circle_derivative(t: torch.Tensor, k: int) -> torch.Tensor:
    """``d^k/dt^k (cos 2πt, sin 2πt) = (2π)^k (cos(2πt + kπ/2), sin(2πt + kπ/2))``."""
    phase = TWO_PI * t + k * math.pi / 2
    return TWO_PI**k * torch.stack([torch.cos(phase), torch.sin(phase)], dim=-1)


@pytest.mark.parametrize("dtype", [torch.float32, F64], ids=["float32", "float64"])
def test_circle_derivatives_match_closed_form(dtype):
    curve = FunctionCurve(circle, dtype=dtype)
    assert curve.dim == 2 and curve.batch_shape == () and curve.dtype == dtype
    t = torch.linspace(0.0, 1.0, 50, dtype=dtype)
    got = curve.derivatives(t, 3)
    for k in range(4):
        assert got[k].dtype == dtype
        torch.testing.assert_close(got[k], circle_derivative(t, k), **{
            key: v * TWO_PI**k for key, v in TOL[dtype].items()})
    torch.testing.assert_close(curve.speed(t), torch.full_like(t, TWO_PI), **TOL[dtype])
    assert curve.velocity(torch.tensor(0.25, dtype=dtype)).shape == (2,)


@pytest.mark.skipif(not hasattr(torcharc, "arc_length"), reason="arc-length API not present")
def test_circle_has_length_two_pi():
    radii = torch.tensor([1.0, 0.5], dtype=F64)
    curve = FunctionCurve(lambda t: radii[:, None, None] * circle(t), batch_shape=(2,))
    torch.testing.assert_close(torcharc.arc_length(curve), TWO_PI * radii, rtol=1e-8, atol=0)


def test_dtype_inferred_from_the_function():
    scale = torch.tensor([2.0, 3.0], dtype=F64)
    curve = FunctionCurve(lambda t: scale * circle(t))           # float32 probe -> float64
    assert curve.dtype == F64 and curve.device == torch.device("cpu")
    torch.testing.assert_close(curve(torch.tensor([0.0], dtype=F64)),
                               torch.tensor([[2.0, 0.0]], dtype=F64))
    assert curve(torch.tensor([0.25], dtype=F64))[0, 1] == 3.0


def test_polynomial_derivatives_end_in_zeros():
    def cubic(t):
        return torch.stack([t**3, 2 * t**2 - t, torch.ones_like(t)], dim=-1)

    t = torch.linspace(0.0, 1.0, 7, dtype=F64)
    d = FunctionCurve(cubic, dtype=F64).derivatives(t, 4)
    z = torch.zeros_like(t)
    want = [cubic(t), torch.stack([3 * t**2, 4 * t - 1, z], -1),
            torch.stack([6 * t, 4 + z, z], -1), torch.stack([6 + z, z, z], -1),
            torch.zeros(7, 3, dtype=F64)]
    for got, exp in zip(d, want, strict=True):
        torch.testing.assert_close(got, exp, rtol=1e-13, atol=1e-13)


def test_batched_function_shared_and_batched_t():
    radii = torch.tensor([1.0, 2.0, 0.5], dtype=F64)

    def circles(t):                                 # t (N,) or (3, N) -> (3, N, 2)
        return radii[:, None, None] * circle(t)

    curve = FunctionCurve(circles, batch_shape=(3,))
    assert curve.batch_shape == (3,) and curve.dim == 2
    t = torch.linspace(0.0, 1.0, 9, dtype=F64)
    v = curve.velocity(t)
    assert v.shape == (3, 9, 2)
    torch.testing.assert_close(v, radii[:, None, None] * circle_derivative(t, 1))
    tb = torch.rand(3, 5, dtype=F64)
    a = curve.acceleration(tb)
    torch.testing.assert_close(a, radii[:, None, None] * circle_derivative(tb, 2))
    torch.testing.assert_close(curve.speed(tb), TWO_PI * radii[:, None].expand(3, 5))


def test_unbatched_function_broadcasts_to_batch_shape():
    curve = FunctionCurve(circle, batch_shape=(2, 4))
    t = torch.linspace(0.0, 1.0, 6)
    assert curve(t).shape == (2, 4, 6, 2)
    assert curve.velocity(torch.rand(4, 6)).shape == (2, 4, 6, 2)


def test_gradient_reaches_parameters_through_positions_and_derivatives():
    radius = nn.Parameter(torch.tensor(1.5, dtype=F64))
    freq = nn.Parameter(torch.tensor(3.0, dtype=F64))

    def fn(t):
        a = freq * t
        return radius * torch.stack([torch.cos(a), torch.sin(a)], dim=-1)

    curve = FunctionCurve(fn)
    t = torch.linspace(0.0, 1.0, 11, dtype=F64)
    # Position: x-coordinates sum  Σ r cos(ωt)  -> d/dr = Σ cos ωt, d/dω = -Σ r t sin ωt.
    curve(t)[..., 0].sum().backward()
    w, r = 3.0, 1.5
    torch.testing.assert_close(radius.grad, torch.cos(w * t).sum())
    torch.testing.assert_close(freq.grad, -(r * t * torch.sin(w * t)).sum())
    # Speed r·ω and acceleration magnitude r·ω²: gradients of their sums.
    radius.grad = freq.grad = None
    curve.speed(t).sum().backward()
    torch.testing.assert_close(radius.grad, torch.tensor(11 * w, dtype=F64))
    torch.testing.assert_close(freq.grad, torch.tensor(11 * r, dtype=F64))
    radius.grad = freq.grad = None
    acc = curve.acceleration(t)
    (acc * acc).sum(-1).sqrt().sum().backward()
    torch.testing.assert_close(radius.grad, torch.tensor(11 * w**2, dtype=F64))
    torch.testing.assert_close(freq.grad, torch.tensor(11 * 2 * r * w, dtype=F64))


class Wave(nn.Module):
    def __init__(self):
        super().__init__()
        self.amplitude = nn.Parameter(torch.tensor([0.3, 0.1]))

    def forward(self, t):
        return torch.stack([t, t * 0], dim=-1) + self.amplitude * torch.sin(TWO_PI * t)[..., None]


def test_module_is_registered_and_moves_with_the_curve():
    wave = Wave()
    curve = FunctionCurve(wave)
    assert [p is wave.amplitude for p in curve.parameters()] == [True]
    assert curve.dtype == torch.float32
    curve = curve.double()
    assert curve.dtype == F64 and wave.amplitude.dtype == F64
    t = torch.linspace(0, 1, 5, dtype=F64)
    v = curve.velocity(t)
    want = torch.stack([torch.ones_like(t), torch.zeros_like(t)], -1) + \
        torch.tensor([0.3, 0.1], dtype=F64) * (TWO_PI * torch.cos(TWO_PI * t))[:, None]
    torch.testing.assert_close(v, want)
    v.sum().backward()
    assert wave.amplitude.grad is not None


def test_forward_mode_helper_on_any_shape():
    t = torch.rand(2, 3, 4, dtype=F64)
    d = forward_mode_derivatives(lambda x: torch.exp(2 * x)[..., None], t, 3)
    for k in range(4):
        torch.testing.assert_close(d[k], (2.0**k * torch.exp(2 * t))[..., None])


@pytest.mark.skipif(not CUDA, reason="needs a CUDA device")
def test_cuda_function():
    curve = FunctionCurve(circle, device="cuda")
    assert curve.device.type == "cuda"
    t = torch.linspace(0, 1, 5, device="cuda")
    torch.testing.assert_close(curve.velocity(t).cpu(), circle_derivative(t.cpu(), 1))


def test_errors():
    with pytest.raises(ValueError, match=r"must return shape \(\*batch, N, D\).*returned shape "
                                         r"\(3,\)"):
        FunctionCurve(lambda t: torch.cos(t))
    with pytest.raises(ValueError, match=r"returned shape \(2, 3\)"):
        FunctionCurve(lambda t: torch.stack([t, t], dim=0))
    with pytest.raises(ValueError, match="dimension D = 2, but dim = 3"):
        FunctionCurve(circle, dim=3)
    with pytest.raises(ValueError, match=r"batch shape \(4,\).*batch_shape=\(3,\)"):
        FunctionCurve(lambda t: circle(t).expand(4, -1, -1), batch_shape=(3,))
    with pytest.raises(TypeError, match="fn must return a floating-point tensor"):
        FunctionCurve(lambda t: [t, t])
    with pytest.raises(TypeError, match="fn must be callable"):
        FunctionCurve(3.0)
    with pytest.raises(ValueError, match="fn returned dtype torch.float64 for t of dtype "
                                         "torch.float32"):
        FunctionCurve(lambda t: circle(t).double(), dtype=torch.float32)
    with pytest.raises(ValueError, match="fn failed on a probe t"):
        FunctionCurve(lambda t: t @ torch.ones(5, 2))
    with pytest.raises(TypeError, match="batch_shape must be a tuple of ints"):
        FunctionCurve(circle, batch_shape="abc")
    with pytest.raises(ValueError, match="dim must be >= 1"):
        FunctionCurve(circle, dim=0)
