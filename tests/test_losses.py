"""torcharc.losses against closed forms and an independent scipy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate, optimize

import torcharc
from torcharc.losses import arc_length_distance, constant_speed_loss, length_loss

F64 = torch.float64


def _t(data, dtype=F64, **kw) -> torch.Tensor:
    return torch.tensor(data, dtype=dtype, **kw)


# ------------------------------------------------------------------ constant_speed_loss
def test_constant_speed_loss_quadratic_closed_form(dtype, tol):
    """``x = t + t²``: ``v = 1 + 2t``, ``L = 2``, ``∫(v - L)² = 1/3``, ``R = 1/12``."""
    curve = torcharc.Bezier(_t([[0.0, 0.0], [0.5, 0.0], [2.0, 0.0]], dtype))
    torch.testing.assert_close(constant_speed_loss(curve), _t(1 / 12, dtype), **tol)
    torch.testing.assert_close(constant_speed_loss(curve, normalized=False),
                               _t(1 / 3, dtype), **tol)


def test_constant_speed_loss_polyline_closed_form():
    """Segment ``k`` takes ``1/m`` of ``t`` at speed ``m·ℓ_k``: ``R = (1/m) Σ (m ℓ_k - L)²/L²``."""
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [5.0, 1.0], [5.0, 5.0]])
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    m, L = len(lengths), lengths.sum()
    expected = ((m * lengths - L) ** 2).mean() / L**2
    got = constant_speed_loss(torcharc.Polyline(torch.from_numpy(pts)), nodes=2, intervals=1)
    assert float(got) == pytest.approx(expected, rel=1e-13)


def test_constant_speed_loss_against_scipy():
    """A cubic Bezier whose speed is written out by hand and integrated by scipy.quad."""
    c = np.array([[0.0, 0.0], [0.2, 2.0], [3.0, 1.5], [4.0, -0.5]])

    def speed(t):
        d = 3 * ((1 - t) ** 2 * (c[1] - c[0]) + 2 * t * (1 - t) * (c[2] - c[1])
                 + t**2 * (c[3] - c[2]))
        return float(np.hypot(*d))

    L = integrate.quad(speed, 0, 1, epsabs=1e-13, epsrel=1e-13, limit=200)[0]
    var = integrate.quad(lambda t: (speed(t) - L) ** 2, 0, 1, epsabs=1e-13, epsrel=1e-13,
                         limit=200)[0]
    got = constant_speed_loss(torcharc.Bezier(torch.from_numpy(c)), nodes=12, intervals=8)
    assert float(got) == pytest.approx(var / L**2, rel=1e-10)


def test_constant_speed_loss_zero_at_constant_speed(dtype):
    circle = torcharc.Circle(_t([1.0, 2.5], dtype))
    line = torcharc.Polyline(_t([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], dtype))
    atol = 1e-12 if dtype == F64 else 1e-6
    assert float(constant_speed_loss(circle).abs().max()) < atol
    assert float(constant_speed_loss(line)) < atol


def test_constant_speed_loss_is_scale_free_and_batched():
    torch.manual_seed(0)
    ctrl = torch.randn(3, 2, 5, 2, dtype=F64)
    batch = constant_speed_loss(torcharc.Bezier(ctrl))
    assert batch.shape == (3, 2)
    alone = torch.stack([constant_speed_loss(torcharc.Bezier(c)) for c in ctrl.flatten(0, 1)])
    torch.testing.assert_close(batch.flatten(), alone, rtol=1e-13, atol=0)
    torch.testing.assert_close(constant_speed_loss(torcharc.Bezier(7.0 * ctrl + 1.0)), batch,
                               rtol=1e-12, atol=0)
    raw = constant_speed_loss(torcharc.Bezier(7.0 * ctrl), normalized=False)
    torch.testing.assert_close(raw, 49.0 * constant_speed_loss(torcharc.Bezier(ctrl),
                                                               normalized=False), rtol=1e-12,
                               atol=0)


def test_constant_speed_loss_of_reparametrized_curve_is_small():
    """``Q(u)`` moves at constant speed: the regulariser is ~0 for it, not for the base."""
    base = torcharc.Bezier(_t([[0.0, 0.0], [0.2, 2.0], [3.0, 1.5], [4.0, -0.5]]))
    assert float(constant_speed_loss(base)) > 1e-2
    assert float(constant_speed_loss(torcharc.reparametrize(base))) < 1e-12


def test_constant_speed_loss_zero_length_curve_has_finite_gradient():
    ctrl = torch.zeros(4, 2, dtype=F64, requires_grad=True)
    loss = constant_speed_loss(torcharc.Bezier(ctrl))
    (g,) = torch.autograd.grad(loss, ctrl)
    assert float(loss.detach()) == 0.0 and bool(torch.isfinite(g).all())


def test_constant_speed_loss_gradcheck():
    ctrl = _t([[0.0, 0.0], [0.2, 2.0], [3.0, 1.5], [4.0, -0.5]], requires_grad=True)
    for normalized in (True, False):
        assert torch.autograd.gradcheck(
            lambda c, n=normalized: constant_speed_loss(torcharc.Bezier(c), normalized=n),
            (ctrl,))


def test_constant_speed_loss_errors():
    curve = torcharc.Bezier(_t([[0.0, 0.0], [1.0, 0.0]]))
    with pytest.raises(TypeError, match="curve must be a torcharc.Curve"):
        constant_speed_loss(torch.zeros(2, 2))
    with pytest.raises(TypeError, match="nodes must be an int"):
        constant_speed_loss(curve, nodes=2.5)
    with pytest.raises(ValueError, match="intervals must be >= 1"):
        constant_speed_loss(curve, intervals=0)


# ------------------------------------------------------------------ length_loss
def test_length_loss_closed_forms(dtype, tol):
    seg = torcharc.Bezier(_t([[0.0, 0.0], [3.0, 4.0]], dtype))
    torch.testing.assert_close(length_loss(seg), _t(5.0, dtype), **tol)
    torch.testing.assert_close(length_loss(seg, 4.0), _t(1.0, dtype), **tol)
    torch.testing.assert_close(length_loss(seg, 4.0, relative=True), _t(1 / 16, dtype), **tol)
    torch.testing.assert_close(length_loss(seg, 0.0), _t(25.0, dtype), **tol)


def test_length_loss_per_curve_targets_and_methods():
    radius = _t([1.0, 2.0, 0.5])
    circles = torcharc.Circle(radius)
    target = _t([6.0, 12.0, 4.0])
    expected = (2 * math.pi * radius - target) ** 2
    for method, opts in (("quadrature", {}), ("table", {}), ("ode", {"rtol": 1e-12})):
        torch.testing.assert_close(length_loss(circles, target, method=method, **opts),
                                   expected, rtol=1e-9, atol=1e-12)


def test_length_loss_gradient_closed_form():
    """``∂(L - L*)²/∂r = 2 (2πr - L*) 2π`` for a circle with a learnable radius."""
    circle = torcharc.Circle(_t(1.5), learnable=True)
    (g,) = torch.autograd.grad(length_loss(circle, 10.0), circle.radius)
    assert float(g) == pytest.approx(2 * (2 * math.pi * 1.5 - 10.0) * 2 * math.pi, rel=1e-12)


def test_length_loss_errors():
    seg = torcharc.Bezier(torch.zeros(3, 2, 2))
    with pytest.raises(TypeError, match="curve must be a torcharc.Curve"):
        length_loss("curve")
    with pytest.raises(ValueError, match=r"target must be a finite length > 0 with relative"):
        length_loss(seg, 0.0, relative=True)
    with pytest.raises(ValueError, match=r"target must be a finite length >= 0, got -1.0"):
        length_loss(seg, -1.0)
    with pytest.raises(ValueError, match=r"target must be a finite length"):
        length_loss(seg, math.inf)
    with pytest.raises(ValueError, match=r"broadcast against the batch shape \(3,\), got "
                       r"shape \(4,\)"):
        length_loss(seg, torch.ones(4))
    with pytest.raises(TypeError, match="target must be a floating-point tensor"):
        length_loss(seg, torch.ones(3, dtype=torch.int64))
    with pytest.raises(TypeError, match="unknown option"):
        length_loss(seg, 1.0, rtol=1e-3)


# ------------------------------------------------------------------ arc_length_distance
def test_distance_ignores_the_pace():
    """One path, two parametrisations: ``D = 0``, while the distance at equal ``t`` is not."""
    even = torcharc.Bezier(_t([[0.0, 0.0], [2.0, 0.0]]))                    # x = 2t
    eager = torcharc.Bezier(_t([[0.0, 0.0], [0.5, 0.0], [2.0, 0.0]]))       # x = t + t²
    assert float(arc_length_distance(even, eager)) < 1e-12
    t = torch.linspace(0, 1, 64, dtype=F64)
    assert float(((even(t) - eager(t)) ** 2).sum(-1).mean()) > 0.01


def test_distance_of_concentric_circles():
    """``Q_A(u) - Q_B(u) = (r_A - r_B)(cos 2πu, sin 2πu)``: ``D = |r_A - r_B|``, any ``n``."""
    a = torcharc.Circle(_t([1.0, 2.0]))
    b = torcharc.Circle(_t(3.5))
    for n in (2, 7, 50):
        torch.testing.assert_close(arc_length_distance(a, b, n, squared=False),
                                   _t([2.5, 1.5]), rtol=1e-10, atol=1e-12)


def test_distance_segments_trapezoid_closed_form(dtype):
    """``Q_A = (u, 0)``, ``Q_B = (2u, 0)``: ``Σ_k w_k u_k² = 1/3 + h²/6`` with ``h = 1/(n-1)``."""
    a = torcharc.Polyline(_t([[0.0, 0.0], [0.25, 0.0], [1.0, 0.0]], dtype))
    b = torcharc.Bezier(_t([[0.0, 0.0], [0.1, 0.0], [2.0, 0.0]], dtype))
    n = 11
    h = 1 / (n - 1)
    rtol = 1e-10 if dtype == F64 else 1e-5
    assert float(arc_length_distance(a, b, n)) == pytest.approx(1 / 3 + h * h / 6, rel=rtol)


def _scipy_constant_speed_points(c: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points of a cubic Bezier at fractions ``u`` of its length, by scipy quad + brentq."""
    def point(t):
        b = np.array([(1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t**2 * (1 - t), t**3])
        return b @ c

    def speed(t):
        d = 3 * ((1 - t) ** 2 * (c[1] - c[0]) + 2 * t * (1 - t) * (c[2] - c[1])
                 + t**2 * (c[3] - c[2]))
        return float(np.hypot(*d))

    def s(t):
        return integrate.quad(speed, 0, t, epsabs=1e-13, epsrel=1e-13, limit=200)[0]

    L = s(1.0)
    ts = [0.0 if x == 0 else 1.0 if x == 1 else
          optimize.brentq(lambda t, x=x: s(t) - x * L, 0, 1, xtol=1e-15) for x in u]
    return np.array([point(t) for t in ts])


def test_distance_against_scipy():
    ca = np.array([[0.0, 0.0], [0.2, 2.0], [3.0, 1.5], [4.0, -0.5]])
    cb = np.array([[0.5, 0.0], [1.0, -1.0], [2.0, 3.0], [4.0, 0.0]])
    n = 9
    u = np.linspace(0, 1, n)
    gap = _scipy_constant_speed_points(ca, u) - _scipy_constant_speed_points(cb, u)
    w = np.full(n, 1 / (n - 1))
    w[[0, -1]] /= 2
    expected = float((w * (gap**2).sum(1)).sum())
    a, b = torcharc.Bezier(torch.from_numpy(ca)), torcharc.Bezier(torch.from_numpy(cb))
    for method in ("table", "newton"):
        got = float(arc_length_distance(a, b, n, method=method))
        assert got == pytest.approx(expected, rel=1e-9), method


def test_distance_broadcasts_batches_and_keeps_dtype(dtype):
    torch.manual_seed(1)
    a = torcharc.Bezier(torch.randn(4, 1, 3, 2, dtype=dtype))
    b = torcharc.Bezier(torch.randn(5, 3, 2, dtype=dtype))
    d = arc_length_distance(a, b, 16)
    assert d.shape == (4, 5) and d.dtype == dtype
    single = arc_length_distance(torcharc.Bezier(a.control_points[2, 0]),
                                 torcharc.Bezier(b.control_points[3]), 16)
    torch.testing.assert_close(d[2, 3], single, rtol=1e-4 if dtype == torch.float32 else 1e-10,
                               atol=1e-6)


def test_distance_gradients():
    ca = _t([[0.0, 0.0], [0.2, 2.0], [3.0, 1.5], [4.0, -0.5]], requires_grad=True)
    cb = _t([[0.5, 0.0], [1.0, -1.0], [2.0, 3.0], [4.0, 0.0]], requires_grad=True)

    def f(x, y):
        return arc_length_distance(torcharc.Bezier(x), torcharc.Bezier(y), 8, size=16)

    assert torch.autograd.gradcheck(f, (ca, cb), fast_mode=True)
    # D (not squared) at D = 0: finite gradient
    same = arc_length_distance(torcharc.Bezier(ca), torcharc.Bezier(ca), squared=False)
    (g,) = torch.autograd.grad(same, ca)
    assert float(same.detach()) == 0.0 and bool(torch.isfinite(g).all())


def test_distance_errors():
    a = torcharc.Bezier(torch.zeros(3, 2, 2))
    with pytest.raises(TypeError, match="curve must be a torcharc.Curve"):
        arc_length_distance(a, torch.zeros(3, 2, 2))
    with pytest.raises(ValueError, match="same space, got dim 2 and 3"):
        arc_length_distance(a, torcharc.Bezier(torch.zeros(2, 3)))
    with pytest.raises(TypeError, match="same dtype, got torch.float32 and torch.float64"):
        arc_length_distance(a, torcharc.Bezier(torch.zeros(2, 2, dtype=F64)))
    with pytest.raises(ValueError, match=r"batch shapes do not broadcast: curve_a has batch "
                       r"shape \(3,\) and curve_b \(4,\)"):
        arc_length_distance(a, torcharc.Bezier(torch.zeros(4, 2, 2)))
    with pytest.raises(ValueError, match="n must be >= 2"):
        arc_length_distance(a, a, 1)
    with pytest.raises(TypeError, match="n must be an int"):
        arc_length_distance(a, a, 8.0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_losses_on_cuda_and_device_mismatch():
    ctrl = torch.randn(3, 4, 2, device="cuda")
    a, b = torcharc.Bezier(ctrl), torcharc.Bezier(ctrl.flip(-2))
    assert constant_speed_loss(a).device.type == "cuda"
    assert length_loss(a, torch.ones(3, device="cuda")).device.type == "cuda"
    assert arc_length_distance(a, b).device.type == "cuda"
    with pytest.raises(ValueError, match="curve_a is on cuda:0 but curve_b is on cpu"):
        arc_length_distance(a, torcharc.Bezier(ctrl.cpu()))
    with pytest.raises(ValueError, match="target is on cpu but the curve is on cuda"):
        length_loss(a, torch.ones(3))
