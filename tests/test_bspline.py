"""BSpline and NURBS against Cox-de Boor, scipy, explicit rational sums and autograd."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline as ScipyBSpline
from torch._dynamo.testing import CompileCounter

import torcharc
from torcharc import BSpline

F64 = torch.float64
CUDA = torch.cuda.is_available()


# ---------------------------------------------------------------------------- references
def cox_de_boor(i: int, p: int, u: float, knots: list[float], last_span: int) -> float:
    """``N_{i,p}(u)`` by the Cox-de Boor recursion, scalar Python, ``0/0 := 0``.

    Degree-0 functions are the half-open indicators ``[k_i, k_{i+1})``, except that the
    domain end ``u = knots[n]`` belongs to the last non-empty span ``last_span``.
    """
    if p == 0:
        if u == knots[last_span + 1]:
            return 1.0 if i == last_span else 0.0
        return 1.0 if knots[i] <= u < knots[i + 1] else 0.0
    out = 0.0
    den = knots[i + p] - knots[i]
    if den > 0:
        out += (u - knots[i]) / den * cox_de_boor(i, p - 1, u, knots, last_span)
    den = knots[i + p + 1] - knots[i + 1]
    if den > 0:
        out += (knots[i + p + 1] - u) / den * cox_de_boor(i + 1, p - 1, u, knots, last_span)
    return out


def reference_curve(ctrl: np.ndarray, knots: list[float], p: int, t: np.ndarray,
                    weights: np.ndarray | None = None) -> np.ndarray:
    """``Σ N_i w_i P_i / Σ N_i w_i`` at ``u = k_p + t (k_n - k_p)``, term by term."""
    n = ctrl.shape[0]
    a, b = knots[p], knots[n]
    last_span = max(i for i in range(len(knots) - 1) if knots[i] < b)
    w = np.ones(n) if weights is None else weights
    out = np.zeros((len(t), ctrl.shape[1]))
    for j, tj in enumerate(t):
        u = b if tj == 1.0 else a + tj * (b - a)
        basis = np.array([cox_de_boor(i, p, u, knots, last_span) for i in range(n)])
        out[j] = (basis * w) @ ctrl / (basis * w).sum()
    return out


def autograd_derivatives(curve, t: torch.Tensor, order: int) -> list[torch.Tensor]:
    """Derivatives of the positions by reverse-mode autograd (P(t_j) depends on t_j only)."""
    t = t.clone().requires_grad_(True)
    out = [curve(t)]
    for _ in range(order):
        prev = out[-1]
        cols = [torch.autograd.grad(prev[:, j].sum(), t, create_graph=True)[0]
                for j in range(prev.shape[1])]
        out.append(torch.stack(cols, dim=-1))
    return [o.detach() for o in out]


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-300))


def random_points(*shape: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=g, dtype=F64)


def knot_vectors(p: int, n: int) -> dict[str, list[float]]:
    """Knot vectors for ``n`` points of degree ``p``: clamped uniform, clamped non-uniform with
    an interior knot of multiplicity ``p`` (a C0 joint), and unclamped non-uniform."""
    m = n + p + 1
    inner = n - p - 1                                           # interior knot count
    uniform = [0.0] * p + list(np.linspace(0.0, 1.0, inner + 2)) + [1.0] * p
    rng = np.random.default_rng(p)
    interior = sorted(rng.uniform(0.1, 0.9, inner - p)) + [0.55] * p
    nonuniform = [0.0] * (p + 1) + sorted(interior) + [3.0] * (p + 1)
    unclamped = list(np.cumsum(rng.uniform(0.2, 1.0, m)))
    return {"uniform": uniform, "multiple": nonuniform, "unclamped": unclamped}


T = np.concatenate([np.linspace(0.0, 1.0, 41), [0.3141, 0.999999]])


# ---------------------------------------------------------------------------- positions
@pytest.mark.parametrize("kind", ["uniform", "multiple", "unclamped"])
@pytest.mark.parametrize("p", [1, 2, 3, 4, 5, 8])
def test_positions_match_cox_de_boor(p, kind):
    n = 2 * p + 3
    knots = knot_vectors(p, n)[kind]
    ctrl = random_points(n, 3, seed=p)
    curve = BSpline(ctrl, p, None if kind == "uniform" else torch.tensor(knots, dtype=F64))
    got = curve(torch.from_numpy(T)).numpy()
    want = reference_curve(ctrl.numpy(), knots, p, T)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(p=st.integers(1, 9), spans=st.integers(1, 8), data=st.data())
def test_bezier_extraction_is_exact_and_convex(p, spans, data):
    """Each span's extraction matrix maps its control points onto Bezier control points
    whose Bezier curve is the span (against SciPy at the span's own points), and each row
    is a convex combination (the blossom's triangle): on random knot vectors with repeated
    knots, up to degree 9."""
    from torcharc.curves.bspline import bezier_extraction

    steps = data.draw(st.lists(st.sampled_from([0.0, 0.05, 0.3, 1.0, 2.5]),
                               min_size=spans - 1, max_size=spans - 1))
    inner = list(np.cumsum(np.array(steps) + 1e-3)) if spans > 1 else []
    top = (inner[-1] if inner else 0.0) + 1.0
    knots = np.array([0.0] * (p + 1) + inner + [top] * (p + 1))
    n = len(knots) - p - 1
    span_ids = torch.tensor([i for i in range(p, n) if knots[i] < knots[i + 1]])
    E = bezier_extraction(torch.tensor(knots), span_ids, p).numpy()
    assert (E >= -1e-15).all()
    np.testing.assert_allclose(E.sum(-1), 1.0, rtol=0, atol=1e-14)
    ctrl = random_points(n, 2, seed=p + 10 * spans).numpy()
    ref = ScipyBSpline(knots, ctrl, p)
    x = np.linspace(0.0, 1.0, 9)
    bern = np.stack([math.comb(p, i) * x ** i * (1 - x) ** (p - i) for i in range(p + 1)], -1)
    for span, matrix in zip(span_ids.tolist(), E, strict=True):
        bezier = matrix @ ctrl[span - p: span + 1]
        a, b = knots[span], knots[span + 1]
        # (SciPy's argument a + x·(b - a) carries a rounding of the knots' size: on a
        # narrow span the curve moves by that times its slope, ~p·|C|/(b - a).)
        scale = max(1.0, np.abs(ctrl).max()) * max(1.0, top / (b - a))
        np.testing.assert_allclose(bern @ bezier, ref(a + x * (b - a)), rtol=0,
                                   atol=1e-13 * scale)


@settings(max_examples=80, deadline=None)
@given(p=st.integers(1, 6), extra=st.integers(0, 10), closed=st.booleans(),
       rational=st.booleans(), batched=st.booleans(), data=st.data())
def test_span_segments_equal_the_recurrence(p, extra, closed, rational, batched, data):
    """Positions, velocities and accelerations from the spans' Bezier segments against the
    recurrence (algorithm A2.3, its own code): on random knot vectors with repeated
    interior knots (up to a discontinuity, multiplicity p + 1) and unclamped ends, closed
    and rational splines, shared and per-curve parameters, at the breakpoints and between."""
    from torcharc.curves.bspline import rational_derivatives

    n = p + 1 + extra
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 16)))
    batch = (2,) if batched else ()
    pts = torch.tensor(rng.normal(size=(*batch, n, 2)))
    w = torch.tensor(rng.uniform(0.3, 2.0, size=(*batch, n))) if rational else None
    knots = None
    if not closed and data.draw(st.booleans()):
        inner = np.sort(rng.choice([0.1, 0.25, 0.5, 0.7], size=n - p - 1))
        clamped = data.draw(st.booleans())
        ends = ((np.zeros(p + 1), np.ones(p + 1)) if clamped else
                (np.sort(rng.uniform(-1, 0, p + 1)), np.sort(rng.uniform(1, 2, p + 1))))
        knots = torch.tensor(np.concatenate([ends[0], inner, ends[1]]))
    curve = BSpline(pts, degree=p, knots=knots, weights=w, closed=closed)
    t = torch.cat([torch.linspace(0, 1, 41, dtype=F64), curve.breakpoints])
    if batched and data.draw(st.booleans()):
        t = torch.rand(*batch, 23, dtype=F64, generator=torch.Generator().manual_seed(p))
    got = curve.derivatives(t, 2)
    want = curve._cox_de_boor(t, 2)
    # (The recurrence runs about the first control point, as the spans do.)
    origin = curve.control_points[..., :1, :]
    want = (rational_derivatives(want, 2, origin) if rational else
            [want[0] + origin, *want[1:]])
    for g, e in zip(got, want, strict=True):
        assert float((g - e).abs().max()) <= 1e-12 * max(1.0, float(e.abs().max()))


def test_span_segments_follow_dtype_moves():
    """The extraction is made per dtype and device: a float32 curve moved to float64 is
    evaluated in float64 from its knots, as the recurrence evaluates it (not from float32
    matrices), and back again."""
    knots = torch.tensor([0, 0, 0, 0, 0.1, 0.45, 0.7, 1, 1, 1, 1.0])
    curve = BSpline(random_points(7, 2, seed=3).float(), 3, knots)
    t = torch.linspace(0, 1, 33)
    curve(t)
    wide = curve.double()
    got = wide.derivatives(t.double(), 2)
    want = wide._cox_de_boor(t.double(), 2)          # about the first control point
    want[0] = want[0] + wide.control_points[..., :1, :]
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-13, atol=1e-13)
    narrow = wide.float()
    torch.testing.assert_close(narrow(t), narrow._cox_de_boor(t, 0)[0]
                               + narrow.control_points[..., :1, :], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("rational", [False, True])
def test_traced_evaluation_takes_the_recurrence(rational):
    """Under torch.compile the recurrence is traced (the extraction reads knots back to the
    host and keeps Python-side state): one graph, the same values as eager evaluation."""
    torch._dynamo.reset()
    ctrl = random_points(2, 8, 2, seed=4)
    w = 0.5 + random_points(2, 8, seed=5).abs() if rational else None
    curve = BSpline(ctrl, 3, torch.tensor([0, 0, 0, 0, .2, .5, .5, .8, 1, 1, 1, 1.],
                                          dtype=F64), w)
    t = torch.rand(2, 17, dtype=F64, generator=torch.Generator().manual_seed(0))
    counts = CompileCounter()
    traced = torch.compile(lambda x: curve.derivatives(x, 2), backend=counts, fullgraph=True)
    for g, e in zip(traced(t), curve.derivatives(t, 2), strict=True):
        torch.testing.assert_close(g, e, rtol=1e-12, atol=1e-12)
    assert counts.frame_count == 1


@pytest.mark.parametrize("kind", ["uniform", "multiple", "unclamped"])
@pytest.mark.parametrize("p", [1, 2, 3, 4, 5, 8, 10])
def test_derivatives_match_scipy(p, kind):
    n = 2 * p + 3
    knots = np.array(knot_vectors(p, n)[kind])
    ctrl = random_points(n, 2, seed=10 + p)
    curve = BSpline(ctrl, p, torch.from_numpy(knots))
    # Avoid the C0 knot of the "multiple" vector, where derivatives jump.
    t = np.linspace(0.0, 1.0, 37)
    a, b = knots[p], knots[n]
    u = a + t * (b - a)
    got = curve.derivatives(torch.from_numpy(t), p + 2)
    ref = ScipyBSpline(knots, ctrl.numpy(), p)
    # scipy differentiates across an interior knot of multiplicity p only once (C0 joint).
    for k in range(2 if kind == "multiple" else p + 1):
        want = (ref.derivative(k) if k else ref)(u) * (b - a) ** k
        if kind == "multiple":
            keep = np.abs(u - 0.55) > 1e-9
            want, g = want[keep], got[k].numpy()[keep]
        else:
            g = got[k].numpy()
        scale = np.abs(want).max()
        np.testing.assert_allclose(g, want, rtol=0, atol=1e-11 * scale)
    for k in (p + 1, p + 2):                               # beyond the degree: exactly zero
        assert torch.count_nonzero(got[k]) == 0


@pytest.mark.parametrize("kind", ["uniform", "multiple", "unclamped"])
@pytest.mark.parametrize("p", [1, 3, 5])
def test_derivatives_match_autograd(p, kind):
    n = 2 * p + 3
    knots = torch.tensor(knot_vectors(p, n)[kind], dtype=F64)
    curve = BSpline(random_points(n, 2, seed=40 + p), p, knots)
    t = torch.linspace(0.0, 1.0, 29, dtype=F64)
    got = curve.derivatives(t, p)
    want = autograd_derivatives(curve, t, p)
    for k in range(p + 1):
        assert rel_err(got[k], want[k]) <= 1e-9, k


def test_domain_maps_onto_t_with_chain_rule():
    knots = torch.tensor([2.0, 2.0, 2.0, 2.5, 4.0, 4.0, 4.0], dtype=F64)
    ctrl = random_points(4, 2, seed=3)
    curve = BSpline(ctrl, 2, knots)
    ref = ScipyBSpline(knots.numpy(), ctrl.numpy(), 2)
    t = np.array([0.0, 0.25, 0.6, 1.0])
    u = 2.0 + 2.0 * t
    d = curve.derivatives(torch.from_numpy(t), 2)
    np.testing.assert_allclose(d[0].numpy(), ref(u), atol=1e-13)
    np.testing.assert_allclose(d[1].numpy(), 2.0 * ref.derivative(1)(u), atol=1e-12)
    np.testing.assert_allclose(d[2].numpy(), 4.0 * ref.derivative(2)(u), atol=1e-11)


@pytest.mark.parametrize("p", [1, 2, 3, 5])
def test_clamped_ends_interpolate(p):
    ctrl = random_points(2, 3, p + 3, 2, seed=p)
    w = 0.5 + random_points(2, 3, p + 3, seed=p + 1).abs()
    for curve in (BSpline(ctrl, p), BSpline(ctrl, p, weights=w)):
        ends = curve(torch.tensor([0.0, 1.0], dtype=F64))
        torch.testing.assert_close(ends[..., 0, :], ctrl[..., 0, :], rtol=0, atol=1e-14)
        torch.testing.assert_close(ends[..., 1, :], ctrl[..., -1, :], rtol=0, atol=1e-14)


# ---------------------------------------------------------------------------- NURBS
@pytest.mark.parametrize("p", [1, 2, 3, 4])
def test_nurbs_matches_explicit_rational_sum(p):
    n = p + 5
    knots = knot_vectors(p, n)["multiple"]
    ctrl = random_points(n, 3, seed=20 + p)
    w = np.random.default_rng(p).uniform(0.2, 3.0, n)
    curve = BSpline(ctrl, p, torch.tensor(knots, dtype=F64), torch.from_numpy(w))
    assert curve.rational
    got = curve(torch.from_numpy(T)).numpy()
    want = reference_curve(ctrl.numpy(), knots, p, T, weights=w)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def quarter_circle(dtype=F64) -> BSpline:
    ctrl = torch.tensor([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], dtype=dtype)
    w = torch.tensor([1.0, math.sqrt(0.5), 1.0], dtype=dtype)
    return BSpline(ctrl, 2, weights=w)


def test_nurbs_quarter_circle_lies_on_unit_circle():
    curve = quarter_circle()
    t = torch.linspace(0.0, 1.0, 201, dtype=F64)
    p, v, a = curve.derivatives(t, 2)
    r2 = (p * p).sum(-1)
    torch.testing.assert_close(r2, torch.ones_like(r2), rtol=0, atol=1e-15)
    # |P|² = 1 differentiated: P·P' = 0 and P·P'' + |P'|² = 0.
    assert float((p * v).sum(-1).abs().max()) < 1e-14
    assert float(((p * a).sum(-1) + (v * v).sum(-1)).abs().max()) < 1e-13
    # End tangents: (0, 2·w1/w0) at t=0, as the NURBS end-derivative formula p·w1/w0·(P1-P0).
    torch.testing.assert_close(v[0], torch.tensor([0.0, 2 * math.sqrt(0.5)], dtype=F64))
    torch.testing.assert_close(quarter_circle(torch.float32)(t.float()), p.float())


@pytest.mark.skipif(not hasattr(torcharc, "arc_length"), reason="arc-length API not present")
def test_nurbs_quarter_circle_has_length_pi_over_2():
    length = torcharc.arc_length(quarter_circle())
    torch.testing.assert_close(length, torch.tensor(math.pi / 2, dtype=F64), rtol=1e-8, atol=0)


@pytest.mark.parametrize("p", [2, 3])
def test_nurbs_derivatives_match_autograd(p):
    n = p + 4
    knots = torch.tensor(knot_vectors(p, n)["unclamped"], dtype=F64)
    ctrl = random_points(n, 2, seed=30 + p)
    w = torch.from_numpy(np.random.default_rng(p).uniform(0.3, 2.5, n))
    curve = BSpline(ctrl, p, knots, w)
    t = torch.linspace(0.0, 1.0, 13, dtype=F64)
    order = p + 1                                   # rational: non-zero beyond the degree
    got = curve.derivatives(t, order)
    want = autograd_derivatives(curve, t, order)
    for k in range(order + 1):
        assert rel_err(got[k], want[k]) <= 1e-9, k
    assert float(got[p + 1].abs().max()) > 1e-3


def test_gradcheck_control_points_and_weights():
    ctrl = random_points(5, 2, seed=4).requires_grad_(True)
    w = (1.0 + random_points(5, seed=5).abs()).requires_grad_(True)
    t = torch.linspace(0.0, 1.0, 7, dtype=F64)

    def f(c, ww):
        d = BSpline(c, 3, weights=ww).derivatives(t, 2)
        return d[0], d[1], d[2]

    assert torch.autograd.gradcheck(f, (ctrl, w))


# ---------------------------------------------------------------------------- closed
def uniform_cubic_closed(ctrl: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Periodic uniform cubic B-spline in matrix form, segment ``i`` blends ``P_i..P_{i+3}``."""
    n = ctrl.shape[0]
    s = t * n
    i = torch.clamp(s.floor(), max=n - 1).long()
    u = (s - i)[:, None]
    b = [(1 - u) ** 3 / 6, (3 * u**3 - 6 * u**2 + 4) / 6, (-3 * u**3 + 3 * u**2 + 3 * u + 1) / 6,
         u**3 / 6]
    return sum(b[j] * ctrl[(i + j) % n] for j in range(4))


def test_closed_cubic_matches_uniform_matrix_form():
    ctrl = random_points(6, 2, seed=7)
    curve = BSpline(ctrl, 3, closed=True)
    assert curve.closed
    t = torch.linspace(0.0, 1.0, 61, dtype=F64)
    torch.testing.assert_close(curve(t), uniform_cubic_closed(ctrl, t), rtol=0, atol=1e-14)
    torch.testing.assert_close(curve.breakpoints, torch.linspace(0, 1, 7, dtype=F64))


@pytest.mark.parametrize("p", [1, 2, 3, 4])
def test_closed_curve_is_periodic_with_cp_minus_1_continuity(p):
    n = p + 3
    ctrl = random_points(2, n, 3, seed=p)
    w = 0.5 + random_points(2, n, seed=p).abs()
    for curve in (BSpline(ctrl, p, closed=True), BSpline(ctrl, p, weights=w, closed=True)):
        d = curve.derivatives(torch.tensor([0.0, 1.0], dtype=F64), p)
        for k in range(p):                           # C^(p-1) across t = 0 ≡ 1
            scale = float(d[k].abs().max())
            torch.testing.assert_close(d[k][..., 0, :], d[k][..., 1, :], rtol=0,
                                       atol=1e-12 * scale)
        if not curve.rational:                       # the p-th derivative jumps in general
            assert float((d[p][..., 0, :] - d[p][..., 1, :]).abs().max()) > 1e-6
        # ... and at the interior joints: one-sided values agree to O(h).
        joints = curve.breakpoints[1:-1]
        h = 1e-7
        left = curve.derivatives(joints - h, p - 1)
        right = curve.derivatives(joints + h, p - 1)
        for k in range(p):
            scale = 1.0 + float(left[k].abs().max())
            assert float((left[k] - right[k]).abs().max()) < 1e-4 * scale


# ---------------------------------------------------------------------------- API
def test_breakpoints_are_distinct_interior_knots():
    knots = torch.tensor([0, 0, 0, 0.25, 0.25, 0.7, 1, 1, 1], dtype=F64)
    curve = BSpline(random_points(6, 2), 2, knots)
    torch.testing.assert_close(curve.breakpoints, torch.tensor([0, 0.25, 0.7, 1], dtype=F64))
    # Unclamped: only knots inside the valid domain [k_p, k_n] = [2, 6] count.
    curve = BSpline(random_points(6, 2), 2, torch.arange(9.0, dtype=F64))
    torch.testing.assert_close(curve.breakpoints,
                               torch.tensor([0, 0.25, 0.5, 0.75, 1], dtype=F64))
    assert curve.breakpoints.dtype == F64
    assert BSpline(random_points(4, 2), 3).breakpoints.tolist() == [0.0, 1.0]


def test_batched_curves_and_t():
    ctrl = random_points(2, 3, 6, 2, seed=9)
    w = 0.5 + random_points(2, 3, 6, seed=9).abs()
    curve = BSpline(ctrl, 3, weights=w)
    assert curve.batch_shape == (2, 3) and curve.dim == 2
    t = torch.rand(2, 3, 11, dtype=F64)
    got = curve.derivatives(t, 2)
    for i in range(2):
        for j in range(3):
            single = BSpline(ctrl[i, j], 3, weights=w[i, j]).derivatives(t[i, j], 2)
            for k in range(3):
                torch.testing.assert_close(got[k][i, j], single[k], rtol=1e-13, atol=1e-13)
    shared = curve(t[0, 0])
    assert shared.shape == (2, 3, 11, 2)
    torch.testing.assert_close(shared[1, 2], BSpline(ctrl[1, 2], 3, weights=w[1, 2])(t[0, 0]))
    # A single curve against a batch of parameters broadcasts.
    single = BSpline(ctrl[0, 0], 3)
    assert single(t).shape == (2, 3, 11, 2)
    assert single(torch.tensor(0.5, dtype=F64)).shape == (2,)


def test_learnable_parameters_knots_buffer_and_gradients():
    ctrl = random_points(5, 2, seed=1)
    w = torch.ones(5, dtype=F64)
    curve = BSpline(ctrl, 2, weights=w, learnable=True)
    names = {name for name, _ in curve.named_parameters()}
    assert names == {"control_points", "weights"}
    assert "knots" in dict(curve.named_buffers())
    curve.speed(torch.linspace(0, 1, 9, dtype=F64)).sum().backward()
    assert curve.control_points.grad.abs().sum() > 0
    assert curve.weights.grad.abs().sum() > 0
    frozen = BSpline(ctrl, 2)
    assert list(frozen.parameters()) == [] and frozen.weights is None and not frozen.rational


def test_dtype_conversion_and_float32():
    curve = BSpline(random_points(5, 2).float(), 3, torch.tensor([0, 0, 0, 0, .4, 1, 1, 1, 1.]))
    assert curve.dtype == torch.float32 and curve.knots.dtype == torch.float32
    t32 = torch.linspace(0, 1, 9)
    out32 = curve(t32)
    curve = curve.double()
    assert curve.knots.dtype == F64 and curve.breakpoints.dtype == F64
    torch.testing.assert_close(curve(t32.double()).float(), out32)


@pytest.mark.skipif(not CUDA, reason="needs a CUDA device")
def test_cuda_matches_cpu():
    ctrl = random_points(3, 7, 3, seed=2)
    w = 0.5 + random_points(3, 7, seed=2).abs()
    cpu = BSpline(ctrl, 3, torch.tensor([0, 0, 0, 0, .2, .5, .5, 1, 1, 1, 1.], dtype=F64), w)
    gpu = cpu.to("cuda")
    t = torch.rand(3, 17, dtype=F64)
    for a, b in zip(cpu.derivatives(t, 3), gpu.derivatives(t.cuda(), 3), strict=True):
        torch.testing.assert_close(b.cpu(), a)


# ---------------------------------------------------------------------------- validation
def test_validation_errors():
    pts = random_points(5, 2)
    with pytest.raises(ValueError, match=r"n \+ degree \+ 1 = 5 \+ 3 \+ 1 = 9 entries"):
        BSpline(pts, 3, torch.linspace(0, 1, 8, dtype=F64))
    with pytest.raises(ValueError, match="knots must be a 1-D tensor"):
        BSpline(pts, 3, torch.zeros(2, 9, dtype=F64))
    with pytest.raises(ValueError, match=r"non-decreasing, but knots\[4\] = 0.6 > knots\[5\]"):
        BSpline(pts, 3, torch.tensor([0, 0, 0, 0, 0.6, 0.5, 1, 1, 1], dtype=F64))
    with pytest.raises(ValueError, match="knots must be finite"):
        BSpline(pts, 3, torch.tensor([0, 0, 0, 0, float("nan"), 1, 1, 1, 1], dtype=F64))
    with pytest.raises(ValueError, match="non-empty valid domain"):
        BSpline(pts, 3, torch.tensor([0, 0, 0, 1, 1, 1, 1, 1, 1], dtype=F64))
    with pytest.raises(ValueError, match="weights must be > 0"):
        BSpline(pts, 3, weights=torch.tensor([1, 1, 0, 1, 1], dtype=F64))
    with pytest.raises(ValueError, match="weights must be > 0"):
        BSpline(pts, 3, weights=torch.tensor([1, 1, -2, 1, 1], dtype=F64))
    with pytest.raises(ValueError, match="weights must be finite"):
        BSpline(pts, 3, weights=torch.tensor([1, 1, float("inf"), 1, 1], dtype=F64))
    with pytest.raises(ValueError, match=r"weights must have shape \(\*batch, n\) = \(5,\)"):
        BSpline(pts, 3, weights=torch.ones(4, dtype=F64))
    with pytest.raises(ValueError, match="degree must be >= 1"):
        BSpline(pts, 0)
    with pytest.raises(TypeError, match="degree must be an int"):
        BSpline(pts, 2.0)
    with pytest.raises(ValueError, match=r"at least 4 points .*degree-3 BSpline"):
        BSpline(random_points(3, 2), 3)
    with pytest.raises(ValueError, match="knots cannot be given with closed=True"):
        BSpline(pts, 3, torch.linspace(0, 1, 9, dtype=F64), closed=True)
    with pytest.raises(ValueError, match="control_points must be finite"):
        BSpline(torch.full((5, 2), float("nan")), 3)
    with pytest.raises(TypeError, match="control_points must be a floating-point tensor"):
        BSpline(torch.zeros(5, 2, dtype=torch.long), 3)
    with pytest.raises(TypeError, match="knots must be a floating-point tensor"):
        BSpline(pts, 3, torch.arange(9))


@pytest.mark.parametrize("family", ["bspline", "bezier"])
@pytest.mark.parametrize("degree", [4, 5, 7, 8])
def test_float32_high_degrees_keep_float32_accuracy(family, degree):
    """Regression: a float32 B-spline of degree 5 had a length 2e-6 off (6e-5 at degree 7):
    its velocity was fitted in a power form that float32 cannot hold at such degrees. Now
    float32 fits only up to degree 3 and evaluates higher ones in their own basis: lengths
    and constant-speed points within float32's tolerance, against the float64 curve."""
    g = torch.Generator().manual_seed(degree)
    n = degree + 5 if family == "bspline" else degree + 1
    P = torch.randn(n, 2, generator=g, dtype=torch.float64).cumsum(0)

    def make(p):
        return torcharc.BSpline(p, degree=degree) if family == "bspline" else torcharc.Bezier(p)

    exact = make(P)
    L = torcharc.arc_length(exact)
    assert abs(torcharc.arc_length(make(P.float())).double() - L) <= 5e-7 * L
    t = torcharc.sample_constant_speed(make(P.float()), 33).t.double()
    s = torcharc.arc_length(exact, t)
    u = torch.linspace(0, 1, 33, dtype=torch.float64)
    assert (s - u * L).abs().max() <= 1e-6 * L


@pytest.mark.parametrize("seed", range(6))
def test_constant_speed_points_on_random_knots_match_scipy_quadrature(seed):
    """The default table of a B-spline on a random knot vector (repeated knots, coincident
    control points; each knot span's velocity fitted once per call and shifted onto the
    table's intervals) against an independent reference: SciPy's BSpline derivative
    integrated by ``scipy.integrate.quad`` between the knots."""
    from scipy.integrate import quad

    rng = np.random.default_rng(seed)
    p = 2 + seed % 4
    n = p + 3 + seed
    pts = np.cumsum(rng.normal(size=(n, 2)), axis=0)
    if seed % 2:
        pts[n // 2] = pts[n // 2 - 1]
    inner = np.sort(rng.uniform(0, 1, n - p - 1))
    if seed % 3 == 0 and len(inner) > 1:
        inner[1] = inner[0]
    knots = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])
    curve = BSpline(torch.tensor(pts), degree=p, knots=torch.tensor(knots))
    t = torcharc.sample_constant_speed(curve, 21).t.numpy()
    velocity = ScipyBSpline(knots, pts, p).derivative()
    edges = np.unique(knots)

    def s_of(u: float) -> float:
        return sum(quad(lambda x: np.linalg.norm(velocity(x)), a, min(b, u),
                        epsabs=1e-14, epsrel=1e-13, limit=200)[0]
                   for a, b in zip(edges[:-1], edges[1:], strict=True) if a < u)

    L = s_of(1.0)
    s = np.array([s_of(x) for x in t])
    assert np.abs(s - np.linspace(0, 1, 21) * L).max() <= 1e-10 * L


def test_vmap_over_knots_and_control_points():
    """torch.func.vmap over a spline's control points (span segments, batched) and over its
    knots (the recurrence: no host copy of batched knots to extract from) give each
    spline's own positions."""
    from torch.func import functional_call, vmap

    t = torch.linspace(0, 1, 9, dtype=F64)
    P = random_points(3, 7, 2, seed=11)
    curve = BSpline(P[0], 3, torch.tensor([0, 0, 0, 0, .3, .6, .8, 1, 1, 1, 1.], dtype=F64))
    over_points = vmap(lambda p: functional_call(curve, {"control_points": p}, (t,)))(P)
    for i in range(3):
        torch.testing.assert_close(over_points[i], BSpline(P[i], 3, curve.knots)(t),
                                   rtol=0, atol=1e-15)
    knots = curve.knots.expand(2, -1)
    over_knots = vmap(lambda k: functional_call(curve, {"knots": k}, (t,)))(knots)
    torch.testing.assert_close(over_knots[1], curve(t), rtol=0, atol=1e-14)


@pytest.mark.parametrize("rational", [False, True])
def test_a_spline_far_from_the_origin_keeps_the_default_accuracy(rational):
    """A cubic B-spline of 7 random points 1 apart, placed at (3e7, -2e7): its length and
    the default table's constant-speed parameters are within the float64 tolerance of the
    reference of the same points about the origin (exact: each differs from the offset by
    less than a factor of two). The spans' Bezier points are sums of control points,
    rounded to the coordinates' size (3.7e-9 here, 1.6e-9 of the length before they were
    made about the first control point)."""
    import reference as R

    from torcharc.arclength.table import default_table_tol

    rng = np.random.default_rng(7)
    offset = np.array([3e7, -2e7])
    world = rng.normal(size=(7, 2)) + offset
    local = world - offset                               # exact (Sterbenz)
    w = rng.uniform(0.5, 2.0, size=7) if rational else None
    curve = BSpline(torch.tensor(world), degree=3,
                    weights=None if w is None else torch.tensor(w))
    ref = R.bspline(local, 3, weights=w)
    tol = default_table_tol(F64)
    assert abs(float(torcharc.arc_length(curve)) - ref.length) <= tol * ref.length
    _, t = torcharc.sample_constant_speed(curve, 65)
    u = np.linspace(0.0, 1.0, 65)
    err = np.abs(ref.s(t.numpy()) - u * ref.length).max() / ref.length
    assert err <= tol, err
