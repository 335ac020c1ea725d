"""float16 and bfloat16 curves: stored as given, computed in float32, answered in their dtype.

The reference for a half curve is the float32 curve of the same (exactly widened) data: its
evaluation must be that curve's, rounded once to the half dtype; lengths, inversions and
samples must be the float32 results rounded, and their accuracy against a float64 reference
is that rounding. Inside ``torch.autocast`` the internal maths must stay in float32.
"""

from __future__ import annotations

import pytest
import torch

import torcharc
from torcharc.losses import arc_length_distance, constant_speed_loss, length_loss

F32, F64 = torch.float32, torch.float64
HALF = [pytest.param(torch.float16, id="float16"), pytest.param(torch.bfloat16, id="bfloat16")]


def _data(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"points": torch.randn(3, 7, 2, generator=g),
            "tangents": torch.randn(3, 7, 2, generator=g),
            "weights": torch.rand(3, 7, generator=g) + 0.5,
            "long": torch.randn(2, 9, 2, generator=g)}


#: Each family from a dict of tensors (all of one dtype): the half curve and its float32
#: reference are made by the same maker from the half data and its float32 widening.
FAMILIES = {
    "Bezier": lambda d: torcharc.Bezier(d["points"][..., :4, :]),
    "Bezier-degree8": lambda d: torcharc.Bezier(d["long"]),
    "BezierSpline": lambda d: torcharc.BezierSpline(d["points"], degree=3),
    "BezierSpline-closed": lambda d: torcharc.BezierSpline(d["points"][..., :6, :], degree=2,
                                                           closed=True),
    "CatmullRom": lambda d: torcharc.CatmullRom(d["points"]),
    "BSpline": lambda d: torcharc.BSpline(d["points"], degree=3),
    "BSpline-closed": lambda d: torcharc.BSpline(d["points"], degree=2, closed=True),
    "NURBS": lambda d: torcharc.BSpline(d["points"], degree=3, weights=d["weights"]),
    "RationalBezierSpline": lambda d: torcharc.RationalBezierSpline(
        d["points"], d["weights"], degree=3),
    "Polyline": lambda d: torcharc.Polyline(d["points"]),
    "Hermite": lambda d: torcharc.Hermite(d["points"], d["tangents"]),
}


def _pair(name: str, dtype: torch.dtype, seed: int = 0):
    """The half curve and the float32 curve of the same (widened) data."""
    half = {k: v.to(dtype) for k, v in _data(seed).items()}
    return FAMILIES[name](half), FAMILIES[name]({k: v.to(F32) for k, v in half.items()})


def _ulps(x: torch.Tensor, ref: torch.Tensor, dtype: torch.dtype) -> float:
    """``max |x - ref|`` in units of ``eps(dtype) · max |ref|``."""
    scale = ref.abs().max().clamp_min(torch.finfo(F32).tiny)
    return float((x.to(F64) - ref.to(F64)).abs().max() / (torch.finfo(dtype).eps * scale))


# ------------------------------------------------------------------------------ evaluation
@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("name", list(FAMILIES))
def test_evaluation_is_the_float32_curve_rounded(name, dtype):
    curve, ref = _pair(name, dtype)
    assert curve.dtype == dtype
    t = torch.linspace(0, 1, 101)
    got, want = curve.derivatives(t, 2), ref.derivatives(t, 2)
    for k in range(3):
        assert got[k].dtype == dtype
        # The same float32 arithmetic, rounded once: equal to the last bit.
        assert torch.equal(got[k], want[k].to(dtype)), (name, k)
    assert torch.equal(curve(t), want[0].to(dtype))
    assert torch.equal(curve.velocity(t), want[1].to(dtype))


@pytest.mark.parametrize("dtype", HALF)
def test_parameters_are_not_rounded_to_half(dtype):
    curve, ref = _pair("BezierSpline", dtype)
    t = torch.tensor([0.123456789, 0.987654321])          # not representable in half
    assert torch.equal(curve(t), ref(t).to(dtype))
    # A half t is widened exactly, a scalar keeps its shape.
    th = t.to(dtype)
    assert torch.equal(curve(th), ref(th.to(F32)).to(dtype))
    assert curve(0.5).shape == (3, 2)


def test_speed_is_taken_in_float32():
    # |P'| ~ 1e4: its square overflows float16 (max 65504), the float32 norm does not.
    pts = (torch.randn(7, 2, generator=torch.Generator().manual_seed(1)) * 1000).half()
    curve, ref = torcharc.BezierSpline(pts), torcharc.BezierSpline(pts.float())
    t = torch.linspace(0, 1, 33)
    speed = curve.speed(t)
    assert speed.dtype == torch.float16 and bool(torch.isfinite(speed).all())
    assert torch.equal(speed, ref.speed(t).half())


@pytest.mark.parametrize("dtype", HALF)
def test_other_curves_evaluate(dtype):
    t = torch.linspace(0, 1, 9)
    mlp = torcharc.MLPCurve(2, hidden=8, layers=2)
    ref = torcharc.MLPCurve(2, hidden=8, layers=2)
    ref.load_state_dict({k: v.to(dtype).float() for k, v in mlp.state_dict().items()})
    mlp = mlp.to(dtype)
    assert torch.equal(mlp(t), ref(t).to(dtype))
    circle = torcharc.Circle(torch.tensor(2.0, dtype=dtype))
    assert circle(t).dtype == dtype
    parts = [torch.randn(4, 2).to(dtype), torch.randn(7, 2).to(dtype)]
    ragged = torcharc.BezierSpline.ragged(parts)
    ragged32 = torcharc.BezierSpline.ragged([p.float() for p in parts])
    assert ragged(t).dtype == dtype
    assert torch.equal(ragged(t), ragged32(t).to(dtype))


# ------------------------------------------------------------------------------ arc length
LENGTH_METHODS = ["quadrature", "table", "ode"]


@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("method", LENGTH_METHODS)
def test_arc_length_in_float32_rounded(method, dtype):
    curve, ref = _pair("BezierSpline", dtype)
    exact = torcharc.arc_length(torcharc.BezierSpline(curve.control_points.double()))
    L = torcharc.arc_length(curve, method=method)
    assert L.dtype == dtype
    # The float32 result rounded once (the two are the same computation) ...
    assert torch.equal(L, torcharc.arc_length(ref, method=method).to(dtype))
    # ... so within half a unit in the last place of the float64 length (plus float32 error).
    assert float(((L.double() - exact).abs() / exact).max()) <= torch.finfo(dtype).eps / 2 + 1e-6
    t = torch.linspace(0, 1, 7, dtype=dtype)
    s = torcharc.arc_length(curve, t, method=method)
    assert s.dtype == dtype
    assert torch.equal(s, torcharc.arc_length(ref, t.float(), method=method).to(dtype))


# ------------------------------------------------------------------------ inversion, sampling
INVERSION_METHODS = ["table", "newton", "ode"]
#: Method and dtype pairs for the slower checks: every method and every dtype, not every pair.
SOME_PAIRS = [pytest.param("table", torch.float16, id="table-float16"),
              pytest.param("newton", torch.bfloat16, id="newton-bfloat16"),
              pytest.param("ode", torch.float16, id="ode-float16"),
              pytest.param("table", torch.bfloat16, id="table-bfloat16")]


@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("method", INVERSION_METHODS)
def test_sample_constant_speed_accuracy(method, dtype):
    curve, ref = _pair("CatmullRom", dtype)
    ref64 = FAMILIES["CatmullRom"]({k: v.to(dtype).double() for k, v in _data().items()})
    n = 17
    got = torcharc.sample_constant_speed(curve, n, method=method)
    want = torcharc.sample_constant_speed(ref, n, method=method)
    assert got.points.dtype == dtype and got.t.dtype == dtype
    assert torch.equal(got.points, want.points.to(dtype))
    assert torch.equal(got.t, want.t.to(dtype))
    # Against float64: the points are the exact constant-speed points rounded to the dtype
    # (at most half a unit in the last place per coordinate, sqrt(2)/2 for the 2-D point).
    u = torch.linspace(0, 1, n, dtype=F64)
    t64 = torcharc.invert(ref64, u, normalized=True, method="newton")
    p64 = ref64(t64)
    eps = torch.finfo(dtype).eps
    scale = p64.abs().amax((-2, -1), keepdim=True).squeeze(-1)
    err = (got.points.double() - p64).norm(dim=-1) / (eps * scale)
    assert float(err.max()) <= 0.75
    assert float((got.t.double() - t64).abs().max()) <= eps / 2 + 1e-6


@pytest.mark.parametrize(("method", "dtype"), SOME_PAIRS)
def test_invert_in_float32_rounded(method, dtype):
    curve, ref = _pair("Hermite", dtype)
    s = torch.tensor([0.0, 0.3, 1.7, 2.2], dtype=dtype)
    t = torcharc.invert(curve, s, method=method)
    assert t.dtype == dtype
    assert torch.equal(t, torcharc.invert(ref, s.float(), method=method).to(dtype))
    u = torcharc.invert(curve, torch.tensor(0.5, dtype=dtype), normalized=True, method=method)
    assert u.shape == (3,) and u.dtype == dtype


@pytest.mark.parametrize("dtype", HALF)
def test_sample_spacing_and_ragged(dtype):
    curve, ref = _pair("Polyline", dtype)
    got = torcharc.sample_constant_speed(curve, spacing=0.5)
    want = torcharc.sample_constant_speed(ref, spacing=0.5)
    assert got.points.dtype == dtype and torch.equal(got.points, want.points.to(dtype))
    parts = [torch.randn(4, 2).to(dtype), torch.randn(10, 2).to(dtype)]
    packed = torcharc.sample_constant_speed(torcharc.BezierSpline.ragged(parts), spacing=0.25)
    packed32 = torcharc.sample_constant_speed(
        torcharc.BezierSpline.ragged([p.float() for p in parts]), spacing=0.25)
    assert isinstance(packed, torcharc.PackedSamples)
    assert packed.points.dtype == dtype and torch.equal(packed.offsets, packed32.offsets)
    assert _ulps(packed.points, packed32.points, dtype) <= 1.0


@pytest.mark.parametrize(("method", "dtype"), SOME_PAIRS)
def test_reparametrize(method, dtype):
    curve, ref = _pair("Hermite", dtype)
    q, q32 = torcharc.reparametrize(curve, method), torcharc.reparametrize(ref, method)
    assert q.dtype == dtype and q.length.dtype == F32 and torch.equal(q.length, q32.length)
    u = torch.linspace(0, 1, 9)
    assert q(u).dtype == dtype and torch.equal(q(u), q32(u).to(dtype))
    assert torch.equal(q.speed(u), q32.speed(u).to(dtype))
    assert torch.equal(q.breakpoints, q32.breakpoints.to(dtype))
    s = torch.tensor([0.25, 1.0], dtype=dtype)
    assert torch.equal(q.at_distance(s), q32.at_distance(s.float()).to(dtype))
    if method == "ode":
        return
    # Its table is the table of the curve's float32 view: it answers for the curve.
    t = torcharc.invert(curve, s, table=q.table)
    assert torch.equal(t, torcharc.invert(ref, s.float(), table=q32.table).to(dtype))


@pytest.mark.parametrize("method", ["table", "newton"])
def test_table_of_the_half_curve_itself_is_its_float32_table(method):
    """A table built on a half curve measures it in float32 and answers for the curve."""
    curve, ref = _pair("BezierSpline", torch.float16)
    table = torcharc.ArcLengthTable(curve)
    assert table.t.dtype == torch.float32
    table.check_for(curve)
    s = torch.tensor([0.0, 0.5, 1.0], dtype=torch.float16)
    got = torcharc.invert(curve, s, method=method, normalized=True, table=table)
    want = torcharc.invert(ref, s.float(), method=method, normalized=True,
                           table=torcharc.ArcLengthTable(ref))
    assert got.dtype == torch.float16
    assert torch.equal(got, want.to(torch.float16))


@pytest.mark.parametrize("dtype", HALF)
def test_animate(dtype):
    data = torch.randn(2, 6, 3, generator=torch.Generator().manual_seed(4)).to(dtype)
    got = torcharc.animate(torcharc.CatmullRom(data), torcharc.Ease(duration=1.0), fps=8)
    want = torcharc.animate(torcharc.CatmullRom(data.float()), torcharc.Ease(duration=1.0),
                            fps=8)
    for name in ("t", "s", "positions", "tangents", "normals", "orientations", "length"):
        assert getattr(got, name).dtype == dtype
        assert torch.equal(getattr(got, name), getattr(want, name).to(dtype)), name
    assert got.fps == 8.0 and got.frame == "rmf"


# ------------------------------------------------------------------------------ gradients
@pytest.mark.parametrize(("method", "dtype"), SOME_PAIRS)
def test_gradients_reach_half_control_points(method, dtype):
    data = torch.randn(10, 2, generator=torch.Generator().manual_seed(3)).to(dtype)
    grads = []
    for d in (dtype, F32):
        pts = data.to(d).clone().requires_grad_()
        curve = torcharc.BezierSpline(pts, degree=3)
        samples = torcharc.sample_constant_speed(curve, 16, method=method)
        loss = samples.points.float().square().sum() + torcharc.arc_length(curve).float()
        loss.backward()
        grads.append(pts.grad)
    assert grads[0].dtype == dtype and bool(torch.isfinite(grads[0]).all())
    assert _ulps(grads[0], grads[1], dtype) <= 2.0


@pytest.mark.parametrize("dtype", HALF)
def test_losses(dtype):
    curve, ref = _pair("BezierSpline", dtype)
    other, other32 = _pair("BezierSpline", dtype, seed=1)
    for fn in (constant_speed_loss, lambda c: length_loss(c, 3.0),
               lambda c: arc_length_distance(c, other if c is curve else other32, n=16)):
        got, want = fn(curve), fn(ref)
        assert got.dtype == dtype and torch.equal(got, want.to(dtype))


# ------------------------------------------------------------------------------ autocast
def test_autocast_training_step():
    torch.manual_seed(0)
    B = 3
    mlp = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.Tanh(), torch.nn.Linear(16, 50))
    x = torch.randn(B, 4)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        raw = mlp(x)
        curve = torcharc.BezierSpline(raw.view(B, 25, 2), degree=3)
        pts = torcharc.sample_constant_speed(curve, 64).points
        loss = pts.float().square().mean() + constant_speed_loss(curve).float().mean()
    loss.backward()
    assert raw.dtype == pts.dtype == torch.bfloat16 and pts.shape == (B, 64, 2)
    grads = [p.grad for p in mlp.parameters()]
    assert all(bool(torch.isfinite(g).all()) and bool(g.abs().max() > 0) for g in grads)
    # The internal maths ran in float32: the result is the float32 computation (without
    # autocast) rounded once, not one with matrix products done in bfloat16.
    ref = torcharc.BezierSpline(raw.detach().view(B, 25, 2).float(), degree=3)
    want = torcharc.sample_constant_speed(ref, 64).points
    assert torch.equal(pts, want.to(torch.bfloat16))


@pytest.mark.parametrize("method", ["table", "ode"])
def test_autocast_leaves_float32_curves_in_float32(method):
    curve, _ = _pair("BezierSpline", torch.float16)
    curve = torcharc.BezierSpline(curve.control_points.float(), degree=3)
    t = torch.linspace(0, 1, 11)
    want = (curve(t), torcharc.arc_length(curve), torcharc.sample_constant_speed(
        curve, 9, method=method).points, constant_speed_loss(curve))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = (curve(t), torcharc.arc_length(curve), torcharc.sample_constant_speed(
            curve, 9, method=method).points, constant_speed_loss(curve))
        q = torcharc.reparametrize(curve, method=method)
        assert q(t).dtype == F32
    for g, w in zip(got, want, strict=True):
        assert g.dtype == F32 and torch.equal(g, w)


# ------------------------------------------------------------------------------ errors
def test_integer_data_is_still_refused():
    with pytest.raises(TypeError, match=r"control_points must be a floating-point tensor, got "
                                        r"dtype torch.int64"):
        torcharc.BezierSpline(torch.zeros(4, 2, dtype=torch.int64))
    with pytest.raises(TypeError, match=r"points must be a floating-point tensor, got dtype "
                                        r"torch.int32"):
        torcharc.Polyline(torch.zeros(4, 2, dtype=torch.int32))
    curve, _ = _pair("BezierSpline", torch.bfloat16)
    with pytest.raises(TypeError, match=r"t must be a floating-point tensor, got dtype "
                                        r"torch.int64"):
        curve(torch.tensor([0, 1]))
    with pytest.raises(TypeError, match=r"s must be a floating-point tensor, got dtype "
                                        r"torch.int64"):
        torcharc.invert(curve, torch.tensor([0, 1]))


@pytest.mark.parametrize("dtype", [torch.float8_e4m3fn, torch.float8_e5m2])
def test_eight_bit_floats_are_refused(dtype):
    with pytest.raises(TypeError, match=r"control_points has dtype torch.float8_e\w+, which "
                                        r"torcharc does not compute with; use float16"):
        torcharc.BezierSpline(torch.zeros(4, 2).to(dtype))
