"""Exactness where rounding used to decide: joints, tolerances, convergence, degenerate curves.

Each section holds the regression tests of one defect found on real geometry (font outlines)
and in training (collapsing curves), with references that do not use torcharc's arc-length
code: the segments' own Bezier derivatives in NumPy, `scipy.interpolate.BSpline`, and
`scipy.integrate.quad_vec` references from ``tests/reference.py``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from problems import slow
from scipy import interpolate

import torcharc
from torcharc import ArcLengthTable, BezierSpline, BSpline, CatmullRom, Hermite, Polyline, methods

F64, F32 = torch.float64, torch.float32


# ---------------------------------------------------------------------------- joints
def _right_derivatives(segments: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """First and second ``t``-derivatives at every joint ``k/m``, ``k = 0 .. m``, on the
    segment to the joint's right (the last segment's end at ``t = 1``), from the segments'
    Bezier control points ``(m, d + 1, D)``."""
    d = segments.shape[1] - 1
    start = np.concatenate([segments[:, :3], segments[-1:, ::-1][:, :3]], 0)   # (m + 1, 3, D)
    sign = np.ones((m + 1, 1))
    sign[-1] = -1.0                                  # the end, read backwards
    first = sign * m * d * (start[:, 1] - start[:, 0])
    second = m * m * d * (d - 1) * (start[:, 2] - 2 * start[:, 1] + start[:, 0]) if d > 1 \
        else np.zeros_like(first)
    return first, second


def _family(name: str, m: int, g: torch.Generator, dtype: torch.dtype):
    """A curve of ``m`` segments whose pieces differ at every joint."""
    def pts(n):
        return torch.randn(n, 2, generator=g, dtype=F64)

    if name == "polyline":
        p = torch.cumsum(pts(m + 1), 0)
        return Polyline(p.to(dtype))
    if name == "polyline_closed":
        return Polyline(pts(max(m, 2)).to(dtype), closed=True)
    if name == "quadratic_on_start":
        # Straight quadratics whose control point sits on their start: speed 0 there.
        ends = torch.cumsum(pts(m + 1), 0)
        c = torch.empty(2 * m + 1, 2, dtype=F64)
        c[0::2], c[1::2] = ends, ends[:-1]
        return BezierSpline(c.to(dtype), degree=2)
    if name == "cubic":
        return BezierSpline(pts(3 * m + 1).to(dtype), degree=3)
    if name == "hermite":
        return Hermite(pts(m + 1).to(dtype), pts(m + 1).to(dtype))
    if name == "catmull_rom":
        return CatmullRom(torch.cumsum(pts(m + 1), 0).to(dtype), alpha=0.5)
    raise AssertionError(name)


JOINT_FAMILIES = ["polyline", "polyline_closed", "quadratic_on_start", "cubic", "hermite",
                  "catmull_rom"]


@pytest.mark.parametrize("dtype", [F64, F32], ids=["float64", "float32"])
@pytest.mark.parametrize("family", JOINT_FAMILIES)
def test_every_joint_evaluates_on_the_piece_to_its_right(family, dtype):
    """For m = 1..200 and every k, the derivatives at ``breakpoints[k]`` are those of segment
    ``k`` at its start (of the last segment at ``t = 1``), whatever ``breakpoints[k]·m``
    rounds to."""
    g = torch.Generator().manual_seed(JOINT_FAMILIES.index(family))
    # At a joint u = 0 exactly: the first power coefficient, exact to rounding. At t = 1 the
    # float32 sum of the coefficients carries a few units in the last place more.
    rtol = torch.full((201,), 1e-12 if dtype == F64 else 1e-6, dtype=F64)
    mismatched = 0
    for m in range(1, 201):
        curve = _family(family, m, g, dtype)
        m = curve.num_segments
        b = curve.breakpoints
        assert b.dtype == dtype and b.shape == (m + 1,)
        # The joints are the correctly rounded quotients k/m.
        assert b.tolist() == (torch.arange(m + 1, dtype=dtype) / m).tolist()
        seg = curve.segment_control_points().detach().to(F64).numpy()
        want1, want2 = _right_derivatives(seg, m)
        _, got1, got2 = (x.to(F64).numpy() for x in curve.derivatives(b, 2))
        d = seg.shape[1] - 1
        scale1 = m * d * np.abs(seg).max()                   # the size of each derivative
        scale2 = m * scale1 * d
        tol = rtol[: m + 1].numpy().copy()
        tol[-1] *= 1 if dtype == F64 else 100
        bad = (np.abs(got1 - want1).max(-1) > tol * scale1) | (
            np.abs(got2 - want2).max(-1) > tol * scale2 * 10)
        mismatched += int(bad.sum())
    assert mismatched == 0


def test_reproduction_47_unit_quadratics():
    """A straight line of 47 unit quadratics, segment 12's control point on its start:
    ``breakpoints[12]·47`` rounds to 11.999999999999998, the speed there is still 0."""
    m = 47
    c = torch.zeros(2 * m + 1, 2, dtype=F64)
    c[:, 0] = torch.arange(2 * m + 1, dtype=F64) / 2
    c[25] = c[24]
    curve = BezierSpline(c, degree=2)
    b = curve.breakpoints
    assert float(b[12] * 47) < 12.0                       # the rounding that used to decide
    assert curve.speed(b[12:13]).tolist() == [0.0]
    assert curve.speed(b[11:14]).tolist() == [47.0, 0.0, 47.0]
    # Just left of the joint: segment 11, speed 47.
    left = torch.nextafter(b[12:13], torch.zeros(1, dtype=F64))
    assert curve.speed(left).tolist() == [47.0]


@pytest.mark.parametrize("dtype", [F64, F32], ids=["float64", "float32"])
def test_font_like_contours_joints(dtype):
    """The font check: random closed contours of quadratics in which straight lines are
    written as quadratics with their control point on the start or on the end point. At
    every joint the speed is the right piece's: 0 where its control point sits on its start,
    ``2m·|P_end - P_start|`` where it sits on its end."""
    g = np.random.default_rng(7)
    joints = wrong = 0
    for _ in range(300):
        m = int(g.integers(1, 120))
        ends = np.round(g.uniform(0, 1000, size=(m + 1, 2)))
        ends[-1] = ends[0]                                   # closed contour
        ctrl = np.empty((2 * m + 1, 2))
        ctrl[0::2] = ends
        kind = g.integers(0, 3, size=m)                      # 0 start, 1 end, 2 curved
        mids = np.round(g.uniform(0, 1000, size=(m, 2)))
        ctrl[1::2] = np.where(kind[:, None] == 0, ends[:-1],
                              np.where(kind[:, None] == 1, ends[1:], mids))
        curve = BezierSpline(torch.tensor(ctrl, dtype=dtype), degree=2)
        v = curve.speed(curve.breakpoints[:-1]).to(F64).numpy()
        want = 2 * m * np.linalg.norm(ctrl[1::2] - ctrl[0:-1:2], axis=-1)
        tol = 1e-9 if dtype == F64 else 1e-3
        joints += m
        wrong += int((np.abs(v - want) > tol * (1 + want)).sum())
    assert joints > 10_000
    assert wrong == 0


def _bspline_case(g: np.random.Generator, p: int):
    """A clamped B-spline on random knots in [lo, hi] (lo != 0), interior knots of
    multiplicity p (C0 joints: the speed jumps)."""
    inner = np.sort(g.uniform(0.3, 7.3, size=int(g.integers(1, 12))))
    lo, hi = 0.3 - g.uniform(0, 1), 7.3 + g.uniform(0, 1)
    knots = np.concatenate([[lo] * (p + 1), np.repeat(inner, p), [hi] * (p + 1)])
    n = len(knots) - p - 1
    ctrl = g.normal(size=(n, 2))
    return knots, ctrl, inner, lo, hi


@pytest.mark.parametrize("p", [1, 2, 3])
def test_bspline_joints_on_the_right_span(p):
    """Against SciPy (which evaluates a knot on the span to its right): the velocity at every
    breakpoint is the right span's, on knot vectors whose mapping to ``t`` rounds."""
    g = np.random.default_rng(p)
    for _ in range(60):
        knots, ctrl, inner, lo, hi = _bspline_case(g, p)
        curve = BSpline(torch.tensor(ctrl), degree=p, knots=torch.tensor(knots))
        b = curve.breakpoints
        assert b.shape == (len(inner) + 2,)
        ref = interpolate.BSpline(knots, ctrl, p).derivative()
        want = ref(np.concatenate([[lo], inner, [hi]])) * (hi - lo)
        got = curve.velocity(b).numpy()                      # t = 1: the last span's end
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
        # Just left of each interior joint: the span to its left.
        left = torch.nextafter(b[1:-1], torch.zeros_like(b[1:-1]))
        want_left = np.stack([
            ref(np.nextafter(k, -np.inf)) for k in inner]) * (hi - lo)
        np.testing.assert_allclose(curve.velocity(left).numpy(), want_left, rtol=1e-6,
                                   atol=1e-6)


def test_joint_gradient_in_t_is_kept():
    """Moving ``u`` onto ``[0, 1]`` at a joint keeps ``dP/dt`` for autograd."""
    c = torch.tensor([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0], [3.0, 1.0], [4.0, 0.0]], dtype=F64)
    curve = BezierSpline(c, degree=2)
    t = curve.breakpoints.clone().requires_grad_(True)
    p = curve(t)
    (gx,) = torch.autograd.grad(p[:, 0].sum(), t)
    np.testing.assert_allclose(gx.numpy(), curve.velocity(t.detach())[:, 0].numpy(),
                               rtol=1e-12)
    assert math.isfinite(float(gx.sum()))


# ---------------------------------------------------------------------------- the table's tol
U = torch.linspace(0.0, 1.0, 1001, dtype=F64)


def _spacing(ref, t: torch.Tensor, u: torch.Tensor = U) -> float:
    """``max |s_ref(t_i) - u_i·L| / L`` against an independent reference."""
    t = t.detach().to(F64).numpy().reshape(-1)
    return float(np.abs(ref.s(t) - u.to(F64).numpy() * ref.length).max() / ref.length)


def _points(g: np.random.Generator, n: int, dim: int = 2) -> np.ndarray:
    """Random control data: generic, repeated, collinear (back and forth: cusps) or a loop,
    at a random scale and offset."""
    kind = int(g.integers(0, 4))
    p = g.normal(size=(n, dim))
    if kind == 1:
        p[g.integers(0, n, size=max(1, n // 2))] = p[g.integers(0, n)]
    elif kind == 2:
        p = g.normal(size=dim) + g.normal(size=(n, 1)) * g.normal(size=dim)
    elif kind == 3:
        p = np.cumsum(p, 0)
    scale = 10.0 ** g.uniform(-3, 3)
    return p * scale + g.normal(size=dim) * scale * g.uniform(0, 5)


def _random_curve(family: str, g: np.random.Generator):
    """A random curve of ``family`` and its reference (tests/reference.py: SciPy, not
    torcharc)."""
    import reference as R

    if family == "bezier":
        c = _points(g, int(g.integers(2, 9)))
        return torcharc.Bezier(torch.tensor(c)), R.bezier(c)
    if family == "bezier_spline":
        degree, m = int(g.integers(2, 4)), int(g.integers(1, 10))
        c = _points(g, degree * m + 1)
        for k in range(m):                      # control points on end points, empty pieces
            r = g.integers(0, 5)
            if r == 0:
                c[degree * k + 1] = c[degree * k]
            elif r == 1:
                c[degree * k + degree - 1] = c[degree * (k + 1)]
            elif r == 2 and k > 0:
                c[degree * k: degree * (k + 1) + 1] = c[degree * k]
        return BezierSpline(torch.tensor(c), degree=degree), R.bezier_spline(c, degree)
    if family == "hermite":
        n = int(g.integers(2, 7))
        p, v = _points(g, n), _points(g, n)
        return Hermite(torch.tensor(p), torch.tensor(v)), R.hermite(p, v)
    if family == "catmull_rom":
        n, alpha = int(g.integers(3, 9)), float(g.choice([0.0, 0.5, 1.0]))
        closed = bool(g.integers(0, 2))
        p = _points(g, n)
        return (CatmullRom(torch.tensor(p), alpha=alpha, closed=closed),
                R.catmull_rom(p, alpha, closed))
    if family == "polyline":
        p, closed = _points(g, int(g.integers(2, 10)), 3), bool(g.integers(0, 2))
        return Polyline(torch.tensor(p), closed=closed), R.polyline(p, closed)
    if family == "bspline":
        p = int(g.integers(1, 6))
        n = int(g.integers(p + 1, p + 9))
        closed = bool(g.integers(0, 3) == 0)
        c = _points(g, n)
        w = g.uniform(0.2, 3.0, size=n) if g.integers(0, 2) else None
        knots = None
        if not closed and g.integers(0, 2):
            knots = np.concatenate([np.zeros(p + 1), np.sort(g.uniform(0, 1, n - p - 1)),
                                    np.ones(p + 1)])
        curve = BSpline(torch.tensor(c), degree=p, closed=closed,
                        knots=None if knots is None else torch.tensor(knots),
                        weights=None if w is None else torch.tensor(w))
        return curve, R.bspline(c, p, knots=knots, weights=w, closed=closed)
    raise AssertionError(family)


FAMILIES = ["bezier", "bezier_spline", "hermite", "catmull_rom", "polyline", "bspline"]


def test_reproduction_default_table_meets_tol_at_a_slow_point():
    """The quadratic whose slow interval hid +1.8e-9 at 0.3 and -1.8e-9 at 0.7 of its width
    from a check at the midpoint: the default table now meets its 1e-10."""
    import reference as R

    c = np.array([[706.0, 980.0], [431.0, 460.0], [389.0, 925.0]])
    table = ArcLengthTable(torcharc.Bezier(torch.tensor(c)))
    assert table.tol == 1e-10
    ref = R.bezier(c)
    assert _spacing(ref, table.t_of_s(U, normalized=True)) <= table.tol
    # ... at every point of every interval, not only at the 1001 targets.
    x = torch.linspace(0.0, 1.0, 41, dtype=F64)
    s = table.s[:-1, None] + x * (table.s[1:] - table.s[:-1])[:, None]
    t = table.t_of_s(s.reshape(-1))
    err = np.abs(ref.s(t.numpy()) - s.reshape(-1).numpy()).max() / ref.length
    assert err <= table.tol


def _family_check(family: str, count: int, seed: int, check) -> None:
    g = np.random.default_rng(seed)
    worst = []
    for _ in range(count):
        curve, ref = _random_curve(family, g)
        if ref.length > 0:
            worst.append(check(curve, ref))
    assert max(worst) <= 1.0, worst


@pytest.mark.parametrize("family", FAMILIES)
def test_default_table_meets_its_tol_on_random_curves(family):
    """Random curves of every family (cusps, repeated and collinear points, control points on
    end points, empty pieces, scales 1e-3..1e3): spacing error <= tol (float64)."""
    def check(curve, ref):
        table = ArcLengthTable(curve)
        return _spacing(ref, table.t_of_s(U, normalized=True)) / table.tol

    _family_check(family, 4, 11, check)


@slow
@pytest.mark.parametrize("family", FAMILIES)
def test_default_table_meets_its_tol_on_many_random_curves(family):
    def check(curve, ref):
        table = ArcLengthTable(curve)
        return _spacing(ref, table.t_of_s(U, normalized=True)) / table.tol

    _family_check(family, 40, 12, check)


@pytest.mark.parametrize("tol", [1e-6, 1e-8, 1e-12])
def test_table_tol_is_met_at_other_tolerances(tol):
    g = np.random.default_rng(5)
    for family in ("bezier", "bezier_spline", "catmull_rom"):
        curve, ref = _random_curve(family, g)
        table = ArcLengthTable(curve, tol=tol)
        assert _spacing(ref, table.t_of_s(U, normalized=True)) <= tol, family


def test_cusp_inside_a_piece_is_split():
    """A straight cubic that reverses twice (two cusps in one segment, one of them between
    two of the slow-point search's samples) and a quadratic reversal within a sample's width
    of its segment's end: each cusp becomes a piece edge, so the lengths are exact."""
    import reference as R

    e = np.array([0.6, -0.8])
    x = np.array([0.0, 3.0, -2.0, 1.0])                 # x(u) reverses twice
    c = x[:, None] * e
    curve = torcharc.Bezier(torch.tensor(c))
    ref = R.bezier(c)
    L = float(torcharc.arc_length(curve))
    assert abs(L - ref.length) <= 1e-13 * ref.length
    table = ArcLengthTable(curve)
    assert _spacing(ref, table.t_of_s(U, normalized=True)) <= table.tol
    # Quadratic segments whose control point lies just beyond the segment's end: a reversal
    # 1/400 of the segment from its end.
    c = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0025, 0.0], [3.0, 0.0]])
    curve = BezierSpline(torch.tensor(c), degree=2)
    ref = R.bezier_spline(c, 2)
    assert abs(float(torcharc.arc_length(curve)) - ref.length) <= 1e-13 * ref.length
    table = ArcLengthTable(curve)
    assert _spacing(ref, table.t_of_s(U, normalized=True)) <= table.tol


# ---------------------------------------------------------------------------- Newton
ZERO_SPEED_LINES = [[837.0, 950.0], [837.0, 950.0], [418.0, 950.0], [418.0, 950.0],
                    [627.0, 588.0], [627.0, 588.0], [837.0, 950.0]]


def test_reproduction_newton_converges_on_zero_speed_lines():
    """Three straight quadratics with zero speed at their ends: 8.4e-11 with two fixed
    iterations; iterating to convergence gives <= 1e-12."""
    import reference as R

    c = np.array(ZERO_SPEED_LINES)
    curve = BezierSpline(torch.tensor(c), degree=2)
    t = torcharc.invert(curve, U, method="newton", normalized=True)
    assert _spacing(R.bezier_spline(c, 2), t) <= 1e-12


@pytest.mark.parametrize("family", FAMILIES)
def test_newton_meets_1e_12_on_random_curves(family):
    def check(curve, ref):
        t = torcharc.invert(curve, U, method="newton", normalized=True)
        return _spacing(ref, t) / 1e-12

    _family_check(family, 3, 21, check)


def test_newton_tolerance_and_bound_are_options():
    import reference as R

    c = np.array(ZERO_SPEED_LINES)
    curve = BezierSpline(torch.tensor(c), degree=2)
    ref = R.bezier_spline(c, 2)
    tight = torcharc.invert(curve, U, method="newton", normalized=True, tol=1e-15)
    assert _spacing(ref, tight) <= 1e-14
    loose = torcharc.invert(curve, U, method=methods.Newton(tol=1e-6), normalized=True)
    assert _spacing(ref, loose) <= 1e-6
    # One iteration: unconverged queries keep their last iterate, inside their bracket.
    table = ArcLengthTable(curve, tol=1e-6)
    one = torcharc.invert(curve, U, method="newton", normalized=True, max_iterations=1,
                          table=table)
    assert torch.isfinite(one).all() and bool((torch.diff(one) >= 0).all())
    k = table.locate(U * table.length)
    assert bool((one >= table.t.gather(-1, k)).all() and (one <= table.t.gather(-1, k + 1)).all())
    assert _spacing(ref, one) <= 1e-6


@pytest.mark.parametrize("field, value, match", [
    ("tol", 0.0, r"tol must be a positive finite number or None, got 0\.0"),
    ("tol", float("nan"), r"tol must be a positive finite number"),
    ("max_iterations", 0, r"max_iterations"),
    ("max_iterations", 2.5, r"max_iterations"),
])
def test_newton_options_are_validated(field, value, match):
    with pytest.raises((ValueError, TypeError), match=match):
        methods.Newton(**{field: value})


def test_newton_iterates_only_unconverged_queries(monkeypatch):
    """Converged queries are frozen: later iterations evaluate only the columns of queries
    that have not converged, and the batch stops when none is left."""
    from torcharc.arclength import quadrature

    widths = []
    original = quadrature.Intervals.s_at

    def s_at(self, curve, t):
        widths.append(t.shape[-1])
        return original(self, curve, t)

    curve = BezierSpline(torch.tensor(ZERO_SPEED_LINES, dtype=F64), degree=2)
    table = ArcLengthTable(curve, tol=1e-6)
    monkeypatch.setattr(quadrature.Intervals, "s_at", s_at)
    with torch.no_grad():
        torcharc.invert(curve, U, method="newton", normalized=True, table=table)
    assert 1 <= len(widths) <= 4
    assert widths[0] <= 1001 and all(b < a for a, b in itertools.pairwise(widths))


# ---------------------------------------------------------------------------- collapsing curves
INVERSIONS = ["table", "newton", "ode"]
COLLAPSING = [[0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.3 + 2**-25, 0.3]]


def _assert_monotone_with_exact_ends(t: torch.Tensor) -> None:
    assert bool(torch.isfinite(t).all())
    assert bool((t[..., 0] == 0).all()) and bool((t[..., -1] == 1).all()), (t[..., 0], t[..., -1])
    assert bool((torch.diff(t, dim=-1) >= 0).all())


def test_reproduction_collapsing_float32_table():
    """``P(t) = 0.3 + 2^-25·t³`` in float32 (one unit in the last place long): the size-8 table
    used to give NaN at u = 0 (1/w³ overflowed, 0·inf); now ``t = u^(1/3)``."""
    curve = BezierSpline(torch.tensor(COLLAPSING), degree=3)
    table = ArcLengthTable(curve, size=8)
    u = torch.linspace(0, 1, 5)
    t = table.t_of_s(u, normalized=True)
    _assert_monotone_with_exact_ends(t)
    # s(t)/L = t³: a coarse table (8 intervals) within 1e-3 of the length.
    assert float((t.double() ** 3 - u.double()).abs().max()) <= 1e-3
    assert bool(torch.isfinite(table.t_columns).all() and torch.isfinite(table._s_columns()).all())
    # The curve is one unit in the last place of its coordinates long, but its velocity,
    # a difference of its points, is exact: its resolution is the rounding of its own
    # size, and every method meets float32's accuracy on it (t = u^(1/3) to 1e-6).
    default = ArcLengthTable(curve)
    assert float(default.resolution) <= torch.finfo(torch.float32).eps * float(default.length)
    t = default.t_of_s(u, normalized=True)
    _assert_monotone_with_exact_ends(t)
    assert float((t.double() ** 3 - u.double()).abs().max()) <= 1e-6
    u = torch.linspace(0, 1, 65)
    for method in INVERSIONS:
        samples = torcharc.sample_constant_speed(curve, 65, method=method)
        _assert_monotone_with_exact_ends(samples.t)
        assert bool(torch.isfinite(samples.points).all())
        assert float((samples.t.double() ** 3 - u.double()).abs().max()) <= 1e-6, method


def _unit_shape() -> tuple[np.ndarray, object]:
    """A 4-segment cubic spline starting at the origin, of length 1, and its reference."""
    import reference as R

    g = np.random.default_rng(3)
    shape = np.cumsum(g.normal(size=(13, 2)), 0)
    shape -= shape[0]
    shape /= R.bezier_spline(shape, 3).length
    return shape, R.bezier_spline(shape, 3)


@pytest.mark.parametrize("offset", [0.0, 0.3], ids=["origin", "offset"])
@pytest.mark.parametrize("dtype", [F32, F64], ids=["float32", "float64"])
def test_shrinking_curves_stay_finite_and_accurate_where_precision_allows(dtype, offset):
    """Lengths 1e-2 ... 1e-30 and 0, at the origin and next to 0.3: every method gives finite,
    monotone ``t`` with ``t(0) = 0``, ``t(L) = 1``, no exception; the spacing error stays
    within the dtype's tolerance plus what the coordinates' rounding allows,
    ``8·eps·(|offset| + L)/L`` (a curve that rounds to a point gets ``t = u``). In float32,
    lengths below ~1e-19 lose accuracy (speeds squared underflow) but stay finite."""
    shape, ref = _unit_shape()
    eps = torch.finfo(dtype).eps
    tol = {"table": 1e-9, "newton": 1e-12, "ode": 1e-7} if dtype == F64 else \
        {"table": 1e-6, "newton": 1e-6, "ode": 1e-5}
    u = torch.linspace(0, 1, 129, dtype=F64)
    for length in [10.0 ** -e for e in range(2, 31, 4)] + [0.0]:
        curve = BezierSpline(torch.tensor(offset + shape * length, dtype=dtype), degree=3)
        for method in INVERSIONS:
            samples = torcharc.sample_constant_speed(curve, 129, method=method)
            t = samples.t
            _assert_monotone_with_exact_ends(t)
            assert bool(torch.isfinite(samples.points).all())
            if length == 0.0 or (dtype == F32 and length < 1e-18):
                continue
            bound = tol[method] + 8 * eps * (offset + length) / length
            err = float(np.abs(ref.s(t.double().numpy()) - u.numpy()).max())
            assert err <= bound, (method, length, err, bound)


def test_columns_are_finite_for_tiny_intervals():
    """Intervals a few units in the last place wide (float32 keys) fall back to linear or
    constant interpolation instead of overflowing ``c3/w³``."""
    curve = BezierSpline(torch.tensor(COLLAPSING), degree=3)
    table = ArcLengthTable(curve, size=64)
    for cols in (table.t_columns, table._s_columns()):
        assert bool(torch.isfinite(cols).all())
    u = torch.rand(1000, generator=torch.Generator().manual_seed(0))
    t = table.t_of_s(torch.sort(u).values, normalized=True)
    assert bool(torch.isfinite(t).all()) and bool((torch.diff(t) >= 0).all())


def test_point_with_rounding_noise_does_not_refine_forever():
    """A NURBS whose control points coincide has speeds that are rounding noise (~1e-17 on
    coordinates 3e-4): the table and the quadrature stop at the coordinates' resolution
    instead of refining to max_size, and Newton converges at once."""
    import warnings

    p = np.full((9, 2), 0.00030052)
    w = np.array([0.25, 0.125, 0.5, 8.0, 8.0, 1.0, 1.0, 2.0, 0.125])
    curve = BSpline(torch.tensor(p), degree=4, weights=torch.tensor(w))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = ArcLengthTable(curve, tol=1e-6)
        assert table.size < 1000
        t = torcharc.invert(curve, U, method="newton", normalized=True, table=table)
    _assert_monotone_with_exact_ends(t)
    assert float(table.resolution) == pytest.approx(0.5 * 2.0**-52 * 0.00030052)


# ---------------------------------------------------------------------------- zero-length pieces
def _with_empty(where: str) -> torch.Tensor:
    """A cubic spline of 3 segments with the first, middle or last segment of zero length."""
    c = torch.tensor([[0.0, 0.0], [1.0, 2.0], [2.0, 2.0], [3.0, 0.0], [4.0, -1.0], [5.0, 1.0],
                      [6.0, 0.0], [7.0, 1.0], [8.0, 0.0], [9.0, 2.0]], dtype=F64)
    k = {"first": 0, "middle": 1, "last": 2}[where]
    c[3 * k: 3 * k + 4] = c[3 * k] if where != "first" else c[3]
    return c


def _empty_cases(where: str):
    c = _with_empty(where)
    other = _with_empty("middle" if where != "middle" else "first")
    return BezierSpline(c), BezierSpline(torch.stack([c, other]))


@pytest.mark.parametrize("method", INVERSIONS)
@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_zero_length_pieces_keep_exact_ends(where, method):
    """``t(0) = 0`` and ``t(1) = 1`` exactly with an empty first, middle or last piece, for
    shared and per-curve fractions and constant-speed samples, alone and in a batch."""
    u = torch.linspace(0, 1, 101, dtype=F64)
    for curve in _empty_cases(where):
        for x in (u, u.expand(*curve.batch_shape, 101)):
            _assert_monotone_with_exact_ends(
                torcharc.invert(curve, x, method=method, normalized=True))
        _assert_monotone_with_exact_ends(
            torcharc.sample_constant_speed(curve, 65, method=method).t)


_ODE_OWN_LENGTH = pytest.mark.xfail(
    strict=True, reason="the ODE solves measure their own L, a little longer than the "
    "quadrature's that methods.ODE.total_length returns: s = total_length lands at the start "
    "of the empty last piece")


@pytest.mark.parametrize("method", ["table", "newton",
                                    pytest.param("ode", marks=_ODE_OWN_LENGTH)])
@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_zero_length_pieces_distances_keep_exact_ends(where, method):
    """``t(0) = 0`` and ``t(L) = 1`` exactly for distances, ``L`` as the method measures it
    (an empty last piece puts ``t = 2/3`` and ``t = 1`` on the same point: a length a little
    shorter than the method's gives 2/3)."""
    if method == "ode" and where != "last":
        pytest.skip("only the empty last piece tells the ODE's lengths apart")
    config = methods.resolve(method, methods.INVERSION_METHODS, {})
    u = torch.linspace(0, 1, 101, dtype=F64)
    for curve in _empty_cases(where):
        L = config.total_length(curve, config.table_for(curve))
        _assert_monotone_with_exact_ends(
            torcharc.invert(curve, u * L.unsqueeze(-1), method=method))


@pytest.mark.parametrize("method", INVERSIONS)
def test_zero_length_first_piece_start_gradient_goes_to_the_first_point(method):
    """With an empty first piece, the first sample is ``P(0)``, so a loss on it reaches only
    the first control point (``t(0) = 0.5`` sent it to the points of the next piece)."""
    c = _with_empty("first").requires_grad_(True)
    samples = torcharc.sample_constant_speed(BezierSpline(c), 33, method=method)
    assert float(samples.t[0]) == 0.0
    (g,) = torch.autograd.grad(samples.points[0].sum(), c)
    assert g[0].tolist() == [1.0, 1.0]
    assert bool((g[1:] == 0).all())
