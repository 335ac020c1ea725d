"""The Curve contract shared by every family: shapes, clamping, validation, dtype, device."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import torcharc
from torcharc import (
    Arc,
    Bezier,
    BezierSpline,
    CatmullRom,
    Curve,
    Helix,
    Hermite,
    Polyline,
)

F64 = torch.float64


def _randn(g, *shape, dtype):
    return torch.randn(shape, generator=g, dtype=F64).to(dtype)


def _rand(g, *shape, dtype):
    return torch.rand(shape, generator=g, dtype=F64).to(dtype)


class _Closed(torch.nn.Module):
    """``P(t) = c0 + c1 t + c2 t² + c3 sin 3t`` for a FunctionCurve of stored coefficients."""

    def __init__(self, coef, learnable=False):
        super().__init__()
        if learnable:
            self.coef = torch.nn.Parameter(coef)
        else:
            self.register_buffer("coef", coef)

    def forward(self, t):
        basis = torch.stack([torch.ones_like(t), t, t * t, torch.sin(3 * t)], -1)
        return basis @ self.coef


def _function_curve(coef, learnable=False):
    return torcharc.FunctionCurve(_Closed(coef, learnable), batch_shape=coef.shape[:-2])


_MLP = {"dim": 3, "hidden": 8, "layers": 2, "fourier_features": 1}


def _mlp_tensors(g, batch, dtype):
    torch.manual_seed(int(torch.randint(0, 2**31, (1,), generator=g)))
    curve = torcharc.MLPCurve(batch_shape=batch, dtype=dtype, **_MLP)
    return tuple(p.detach() for p in curve.parameters())


def _mlp_curve(*params, learnable=True):
    """An MLPCurve (always learnable) carrying the given parameters."""
    batch = params[0].shape[:-1] if params[0].ndim else ()
    curve = torcharc.MLPCurve(batch_shape=batch, dtype=params[0].dtype, **_MLP)
    with torch.no_grad():
        for mine, given in zip(curve.parameters(), params, strict=True):
            mine.copy_(given)
    return curve


# name: (tensors(g, batch, dtype) -> tuple, build(*tensors, learnable) -> Curve)
FAMILIES = {
    "bezier": (lambda g, b, dt: (_randn(g, *b, 4, 3, dtype=dt),),
               lambda p, learnable=False: Bezier(p, learnable=learnable)),
    "bezier_spline": (lambda g, b, dt: (_randn(g, *b, 7, 3, dtype=dt),),
                      lambda p, learnable=False: BezierSpline(p, learnable=learnable)),
    "hermite": (lambda g, b, dt: (_randn(g, *b, 4, 3, dtype=dt), _randn(g, *b, 4, 3, dtype=dt)),
                lambda p, v, learnable=False: Hermite(p, v, learnable=learnable)),
    "catmull_rom": (lambda g, b, dt: (_randn(g, *b, 5, 3, dtype=dt),),
                    lambda p, learnable=False: CatmullRom(p, 0.5, learnable=learnable)),
    "catmull_rom_closed": (lambda g, b, dt: (_randn(g, *b, 5, 3, dtype=dt),),
                           lambda p, learnable=False: CatmullRom(p, 1.0, closed=True,
                                                                 learnable=learnable)),
    "polyline": (lambda g, b, dt: (_randn(g, *b, 4, 3, dtype=dt),),
                 lambda p, learnable=False: Polyline(p, learnable=learnable)),
    "arc": (lambda g, b, dt: (_rand(g, *b, dtype=dt) + 0.5, _randn(g, *b, 2, dtype=dt),
                              _randn(g, *b, dtype=dt), 4 * _randn(g, *b, dtype=dt)),
            lambda r, c, a, s, learnable=False: Arc(r, c, a, s, learnable=learnable)),
    "helix": (lambda g, b, dt: (_rand(g, *b, dtype=dt) + 0.5, _randn(g, *b, dtype=dt),
                                _rand(g, *b, dtype=dt) + 1),
              lambda r, p, n, learnable=False: Helix(r, p, n, learnable=learnable)),
    "bspline": (lambda g, b, dt: (_randn(g, *b, 6, 3, dtype=dt),),
                lambda p, learnable=False: torcharc.BSpline(p, learnable=learnable)),
    "nurbs": (lambda g, b, dt: (_randn(g, *b, 5, 3, dtype=dt), _rand(g, *b, 5, dtype=dt) + 0.5),
              lambda p, w, learnable=False: torcharc.BSpline(p, degree=2, weights=w,
                                                             learnable=learnable)),
    "rational_bezier_spline": (
        lambda g, b, dt: (_randn(g, *b, 5, 3, dtype=dt), _rand(g, *b, 5, dtype=dt) + 0.5),
        lambda p, w, learnable=False: torcharc.RationalBezierSpline(p, w, degree=2,
                                                                    learnable=learnable)),
    "function": (lambda g, b, dt: (_randn(g, *b, 4, 3, dtype=dt),), _function_curve),
    "mlp": (_mlp_tensors, _mlp_curve),
    # Newton inverts exactly and differentiates by the implicit function, so the
    # reparametrised curve's derivatives are exact too (a table's are its interpolant's).
    "arc_length_curve": (lambda g, b, dt: (_randn(g, *b, 4, 3, dtype=dt),),
                         lambda p, learnable=False: torcharc.reparametrize(
                             Bezier(p, learnable=learnable), method="newton")),
}


@pytest.fixture(params=list(FAMILIES))
def family(request):
    return FAMILIES[request.param]


def make(family, batch=(), dtype=F64, *, seed=0, learnable=False):
    tensors_of, build = family
    tensors = tensors_of(torch.Generator().manual_seed(seed), batch, dtype)
    return build(*tensors, learnable=learnable), tensors


# ---------------------------------------------------------------------------- t shapes
def test_t_shapes(family):
    curve, _ = make(family, (2, 3))
    D = curve.dim
    assert curve.batch_shape == (2, 3)
    assert curve(0.25).shape == (2, 3, D)
    assert curve(torch.tensor(0.25, dtype=F64)).shape == (2, 3, D)
    assert curve(torch.linspace(0, 1, 7, dtype=F64)).shape == (2, 3, 7, D)
    assert curve(torch.rand(2, 3, 7, dtype=F64)).shape == (2, 3, 7, D)
    assert curve(torch.rand(1, 3, 7, dtype=F64)).shape == (2, 3, 7, D)     # broadcast
    assert curve(torch.rand(5, 2, 3, 7, dtype=F64)).shape == (5, 2, 3, 7, D)
    assert curve([0.0, 0.5, 1.0]).shape == (2, 3, 3, D)
    assert curve(np.linspace(0.0, 1.0, 4)).shape == (2, 3, 4, D)
    assert [d.shape for d in curve.derivatives(0.5, 3)] == [(2, 3, D)] * 4
    assert curve.speed(torch.rand(3, 4, dtype=F64)).shape == (2, 3, 4)
    with pytest.raises(ValueError, match=r"batch shapes do not broadcast: the curve has batch "
                                         r"shape \(2, 3\) and t has batch shape \(4,\)"):
        curve(torch.rand(4, 7, dtype=F64))


def test_shared_t_equals_batched_t(family):
    """Shared ``(N,)`` and per-curve ``(*batch, N)`` parameters take different code paths
    (one basis for the batch, or per-query evaluation); they must agree, joints included."""
    curve, _ = make(family, (3,))
    joints = torch.linspace(0, 1, 13, dtype=F64)            # every joint of these families
    t = torch.cat([joints, torch.rand(20, generator=torch.Generator().manual_seed(5),
                                      dtype=F64)])
    shared = curve.derivatives(t, 3)
    for a, b in zip(shared, curve.derivatives(t.expand(3, -1), 3), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    # A batch of parameters wider than the curve's, broadcast against it.
    for a, b in zip(shared, curve.derivatives(t.expand(2, 3, -1), 3), strict=True):
        torch.testing.assert_close(a.expand(2, *a.shape), b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("degree", [1, 2, 3, 5])
def test_bezier_paths_agree_on_shared_and_batched_t(degree):
    """Power basis (degree <= 3) and Bernstein basis, for one segment and for paths."""
    g = torch.Generator().manual_seed(degree)
    t = torch.rand(2, 50, generator=g, dtype=F64)
    for curve in (Bezier(torch.randn(2, degree + 1, 2, generator=g, dtype=F64)),
                  BezierSpline(torch.randn(2, 3 * degree + 1, 2, generator=g, dtype=F64),
                               degree=degree)):
        for k, batched in enumerate(curve.derivatives(t, 3)):
            rows = [curve.derivatives(t[i], 3)[k][i] for i in range(2)]
            torch.testing.assert_close(batched, torch.stack(rows), rtol=1e-12, atol=1e-11)


def test_t_is_clamped(family):
    curve, _ = make(family, (2,))
    out = curve.derivatives(torch.tensor([-0.5, 0.0, 1.0, 1.5], dtype=F64), 2)
    for d in out:
        torch.testing.assert_close(d[:, 0], d[:, 1])
        torch.testing.assert_close(d[:, 3], d[:, 2])


def test_t_float32_is_converted_to_the_curve_dtype(family):
    curve, _ = make(family)
    t = torch.linspace(0, 1, 5)
    assert curve(t).dtype == F64
    torch.testing.assert_close(curve(t), curve(t.double()))


# ---------------------------------------------------------------------------- results
def test_batch_equals_per_curve(family):
    curve, tensors = make(family, (2, 3), seed=1)
    t = torch.rand(2, 3, 6, dtype=F64, generator=torch.Generator().manual_seed(2))
    out = curve.derivatives(t, 3)
    _, build = family
    # A reparametrised curve inverts to Newton's tolerance (1e-13 of L), alone or batched:
    # its derivatives agree to that, amplified by the curve's derivatives.
    tol = 1e-9 if family is FAMILIES["arc_length_curve"] else 1e-12
    for i in range(2):
        for j in range(3):
            single = build(*(x[i, j] for x in tensors)).derivatives(t[i, j], 3)
            for k in range(4):
                torch.testing.assert_close(out[k][i, j], single[k], rtol=tol, atol=tol)


def test_derivatives_match_autograd_in_t(family):
    curve, _ = make(family, (2,), seed=3)
    # Sample away from the joints of the piecewise families (breakpoints are multiples of 1/6,
    # 1/5, 1/4, 1/3 or 1/2 here).
    t = torch.tensor([0.07, 0.29, 0.41, 0.62, 0.91], dtype=F64).expand(2, 5)
    t = t.clone().requires_grad_(True)
    out = curve.derivatives(t, 3)
    for k in range(3):
        if not out[k].requires_grad:            # constant in t (a polyline's velocity)
            assert torch.count_nonzero(out[k + 1]) == 0
            continue
        cols = [torch.autograd.grad(out[k][..., j].sum(), t, retain_graph=True,
                                    allow_unused=True, materialize_grads=True)[0]
                for j in range(curve.dim)]
        torch.testing.assert_close(torch.stack(cols, -1), out[k + 1], rtol=1e-9, atol=1e-9)


def test_dtype_and_device_are_kept(family, dtype, device):
    curve, _ = make(family, (2,), dtype)
    curve = curve.to(device)
    assert curve.dtype == dtype and curve.device.type == device.type
    t = torch.linspace(0, 1, 5, dtype=dtype, device=device)
    for d in curve.derivatives(t, 3):
        assert d.dtype == dtype and d.device.type == device.type
        assert torch.isfinite(d).all()
    assert curve(0.5).device.type == device.type                 # numbers follow the curve
    assert curve.speed(t).dtype == dtype
    assert curve.breakpoints.dtype == dtype and curve.breakpoints.device.type == device.type


@pytest.mark.parametrize("learnable", [False, True])
def test_to_float64_moves_the_stored_tensors(family, learnable):
    if family[1] is _mlp_curve and not learnable:
        pytest.skip("an MLPCurve's weights are always parameters")
    curve, _ = make(family, (2,), torch.float32, learnable=learnable)
    stored = list(curve.parameters() if learnable else curve.buffers())
    assert stored and all(x.dtype == torch.float32 for x in stored)
    if not learnable:
        assert not list(curve.parameters())
    curve = curve.to(torch.float64)
    stored = list(curve.parameters() if learnable else curve.buffers())
    assert all(x.dtype == F64 for x in stored)
    assert curve.dtype == F64 and curve(0.3).dtype == F64
    assert "batch_shape=(2,)" in repr(curve)


def test_learnable_gradients_flow(family):
    curve, _ = make(family, (2,), learnable=True)
    params = list(curve.parameters())
    assert params and all(isinstance(p, torch.nn.Parameter) for p in params)
    t = torch.linspace(0, 1, 11, dtype=F64)
    pos, vel, acc = curve.derivatives(t, 2)
    loss = pos.square().sum() + curve.speed(t).sum() + acc.abs().sum()
    loss.backward()
    for p in params:
        assert p.grad is not None and torch.isfinite(p.grad).all()
    assert sum(float(p.grad.abs().sum()) for p in params) > 0


def test_speed_gradient_is_finite_at_a_cusp():
    ctrl = torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]], dtype=F64, requires_grad=True)
    speed = Bezier(ctrl).speed(torch.tensor([0.0, 0.5], dtype=F64))
    assert speed[0] == 0
    speed.sum().backward()
    assert torch.isfinite(ctrl.grad).all()


# ---------------------------------------------------------------------------- validation
CONTROL_FAMILIES = {
    "bezier": (Bezier, 2), "bezier_spline": (BezierSpline, 4),
    "catmull_rom": (CatmullRom, 2), "polyline": (Polyline, 2),
}


@pytest.mark.parametrize("name", list(CONTROL_FAMILIES))
def test_control_point_validation(name):
    cls, minimum = CONTROL_FAMILIES[name]
    arg = "control_points" if cls in (Bezier, BezierSpline) else "points"
    with pytest.raises(TypeError, match=rf"{arg} must be a floating-point tensor, got dtype "
                                        r"torch.int64"):
        cls(torch.zeros(4, 2, dtype=torch.int64))
    with pytest.raises(TypeError, match=rf"{arg} must hold floating-point numbers"):
        cls(np.zeros((4, 2), dtype=np.int32))
    with pytest.raises(TypeError, match=rf"{arg} must be a torch.Tensor"):
        cls("points")
    bad = torch.zeros(4, 2)
    bad[1, 0] = math.nan
    with pytest.raises(ValueError, match=rf"{arg} must be finite, but 1 entries"):
        cls(bad)
    with pytest.raises(ValueError, match=rf"{arg} must have shape \(\*batch, n, D\), got "
                                         r"shape \(4,\)"):
        cls(torch.zeros(4))
    with pytest.raises(ValueError, match=rf"{arg} needs at least {minimum} points"):
        cls(torch.zeros(minimum - 1, 2))
    with pytest.raises(ValueError, match="at least one coordinate"):
        cls(torch.zeros(4, 0))


def test_nested_lists_are_accepted():
    curve = Polyline([[0.0, 0.0], [2.0, 0.0]])
    assert curve.dtype == torch.get_default_dtype()
    torch.testing.assert_close(curve(0.5), torch.tensor([1.0, 0.0]))


def test_t_validation():
    curve = Bezier(torch.zeros(3, 2, dtype=F64))
    with pytest.raises(TypeError, match="t must be a floating-point tensor"):
        curve(torch.arange(3))
    with pytest.raises(TypeError, match="t must be a torch.Tensor"):
        curve("0.5")
    with pytest.raises(ValueError, match=r"t is on meta but the curve is on cpu; move it with "
                                         r"t.to\('cpu'\)"):
        curve(torch.zeros(3, dtype=F64, device="meta"))


def test_order_validation():
    curve = Bezier(torch.zeros(3, 2))
    with pytest.raises(ValueError, match="order must be a non-negative int, got -1"):
        curve.derivatives(0.5, -1)
    with pytest.raises(TypeError, match="order must be a non-negative int, got float"):
        curve.derivatives(0.5, 1.0)
    with pytest.raises(TypeError, match="order must be a non-negative int, got bool"):
        curve.derivatives(0.5, True)
    assert len(curve.derivatives(0.5, 0)) == 1


def test_abstract_curve_needs_a_family():
    with pytest.raises(TypeError, match="abstract"):
        Curve()
    with pytest.raises(TypeError, match="abstract"):
        torcharc.PiecewiseBezier()

    class Incomplete(Curve):            # a family that forgot _derivatives
        batch_shape = torch.Size()
        dim, dtype, device = 2, torch.float64, torch.device("cpu")

    with pytest.raises(TypeError, match="_derivatives"):
        Incomplete()


def test_device_mismatch_between_inputs():
    with pytest.raises(ValueError, match=r"tangents is on meta but the curve is on cpu"):
        Hermite(torch.zeros(3, 2), torch.zeros(3, 2, device="meta"))


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_curve_rejects_cpu_tensor_t():
    curve = Bezier(torch.zeros(3, 2, device="cuda"))
    with pytest.raises(ValueError, match=r"t is on cpu but the curve is on cuda"):
        curve(torch.zeros(3))
    assert curve([0.0, 1.0]).device.type == "cuda"
