"""The default table's first layout from the complex zeros of its pieces' speed.

Checked against independent references: the zeros against NumPy's roots of the quartic
``v·v`` (each piece's velocity multiplied out), the layout's intervals against the
Bernstein-ellipse parameter of every zero (computed in complex arithmetic, not by the
layout's closed form), and the tables it starts against SciPy's quadrature of the speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

import torcharc
from torcharc.arclength import interpolant as gauss_series
from torcharc.arclength import layout as layout_module
from torcharc.arclength import zero_layout
from torcharc.arclength.pieces import piece_edges

F64 = torch.float64


def _random_splines(seed: int, batch: int, segments: int = 8, scale: float = 1.0,
                    dtype=F64) -> torcharc.BezierSpline:
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(batch, 3 * segments + 1, 2, generator=g, dtype=F64).cumsum(-2)
    return torcharc.BezierSpline((scale * points).to(dtype), degree=3)


def _pieces(curve):
    edges = piece_edges(curve)
    q = curve._velocity_polynomial(edges[..., :-1], edges[..., 1:])
    return edges, q


def _quartic_roots(q: np.ndarray) -> np.ndarray:
    """The 4 roots of v·v for one piece's velocity ``q`` ``(2, 3)`` (power form)."""
    vv = sum(np.polynomial.polynomial.polymul(q[d], q[d]) for d in range(2))
    return np.polynomial.polynomial.polyroots(vv)


def test_the_zeros_are_the_roots_of_the_speeds_square():
    """Each piece's zeros, mirrored, are the four roots NumPy finds for ``v·v``."""
    edges, q = _pieces(_random_splines(0, 64))
    x, y, cusp = zero_layout.speed_zeros(q)
    qn = q.numpy()
    checked = 0
    for b in range(q.shape[1]):
        for p in range(q.shape[2]):
            if not edges[b, p + 1] > edges[b, p]:
                continue
            roots = _quartic_roots(qn[:, b, p])
            upper = np.sort_complex(roots[roots.imag >= 0])
            ours = np.sort_complex(x[b, p].numpy() + 1j * y[b, p].numpy())
            # Random splines have simple zeros off the axis: both are kept.
            assert ours.shape == upper.shape == (2,)
            assert np.allclose(ours, upper, rtol=1e-7, atol=1e-9), (b, p, ours, upper)
            checked += 1
    assert checked > 400
    assert not bool(cusp.any())


def test_double_zeros_are_no_branch_points():
    """An exact cusp, a control point on an end point, a straight piece and a degenerate
    leading coefficient: no zero asks for intervals; a cusp is flagged."""
    def zeros(points):
        curve = torcharc.Bezier(torch.tensor(points, dtype=F64))
        return zero_layout.speed_zeros(_pieces(curve)[1])

    # A cusp at t = 1/2 (v = 3(1-2t)·((1-2t) + i)): the pieces [0, 1/2], [1/2, 1] keep
    # only the zero at 1/2 ± i/2, and say they have a cusp.
    x, y, cusp = zeros([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    assert cusp.tolist() == [True, True]
    far = y >= zero_layout._FAR
    assert far.sum(-1).tolist() == [1, 1]
    assert torch.allclose(y[~far], torch.tensor([1.0, 1.0], dtype=F64))     # 1/2 in t
    # A control point on the start point: v(0) = 0, a double zero at the piece's start.
    x, y, cusp = zeros([[0.0, 0.0], [0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    assert bool(cusp.all()) and bool((y >= zero_layout._FAR).any(-1).all())
    # Straight, at varying speed (v = d·s(y)): the speed is a polynomial.
    x, y, cusp = zeros([[0.0, 0.0], [2.0, 1.0], [2.2, 1.1], [3.0, 1.5]])
    assert bool((y >= zero_layout._FAR).all())
    # A quadratic raised to degree 3 (velocity of degree 1) and a uniform line.
    for points in ([[0.0, 0.0], [2 / 3, 2 / 3], [4 / 3, 2 / 3], [2.0, 0.0]],
                   [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]):
        x, y, cusp = zeros(points)
        assert torch.isfinite(x).all() and torch.isfinite(y).all()
        assert not bool(cusp.any())


def _ellipse_rho(z: complex, a: float, b: float) -> float:
    """Parameter of the Bernstein ellipse with foci ``a``, ``b`` through ``z``."""
    zeta = (2 * z - a - b) / (b - a)
    w = zeta + np.sqrt(zeta - 1) * np.sqrt(zeta + 1)
    return max(abs(w), 1 / abs(w))


@pytest.mark.parametrize("dtype, queries", [(torch.float32, None), (F64, None),
                                            (torch.float32, 64), (F64, 64)])
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.sampled_from([1e-3, 1.0, 1e3]))
def test_every_interval_keeps_the_zeros_outside_its_ellipse(dtype, queries, seed, scale):
    """The promise the layout is built on: every interval of a piece has every kept zero
    (floored at `_NEAREST`) outside the Bernstein ellipse of the parameter its share of
    the curve asks for, ``ρ^n ≥ K·share/(0.8·tol)``, computed here in complex arithmetic."""
    curve = _random_splines(seed, 6, scale=scale, dtype=dtype)
    edges, q = _pieces(curve)
    x, y, cusp = zero_layout.speed_zeros(q)
    lengths = zero_layout.piece_lengths(q, edges)
    tol = torcharc.ArcLengthTable(curve).tol
    n = gauss_series.nodes_for(dtype, queries)
    margin, slow = layout_module._MARGIN, layout_module._SLOW_SAFETY
    knots = zero_layout.layout_from_zeros(edges, x, y, cusp, lengths, tol, n, 10_000,
                                          margin=margin, slow_safety=slow)
    K = zero_layout._CALIBRATION[n]
    e, kn = edges.double().numpy(), knots.double().numpy()
    L = lengths.double().sum(-1, keepdim=True)
    share = (lengths.double() / L).clamp_min(margin * math.sqrt(tol))
    share = torch.where(cusp, zero_layout._CUSP_EXTRA * slow * share, share).numpy()
    xs, ys = x.double().numpy(), y.double().clamp_min(zero_layout._NEAREST).numpy()
    # (float32 places the knots in float32: an interval near a zero is a few 1e-3 wide.)
    slack = 1e-6 if dtype == F64 else 3e-3
    for b in range(e.shape[0]):
        assert np.all(np.diff(kn[b]) >= 0) and kn[b, 0] == 0.0 and kn[b, -1] == 1.0
        assert set(e[b].tolist()) <= set(kn[b].tolist())         # every edge is a knot
        for p in range(e.shape[1] - 1):
            lo, hi = e[b, p], e[b, p + 1]
            inside = kn[b][(kn[b] >= lo) & (kn[b] <= hi)]
            if hi <= lo or inside.size > zero_layout._MOST_PER_RUN:
                continue
            need = (K * share[b, p] / (margin * tol)) ** (1 / n)
            zs = [lo + (hi - lo) * (xs[b, p, k] + 1j * ys[b, p, k]) for k in range(2)
                  if ys[b, p, k] < zero_layout._FAR]
            for a, c in zip(inside[:-1], inside[1:], strict=True):
                if c > a:
                    rho = min((_ellipse_rho(z, a, c) for z in zs), default=math.inf)
                    assert rho >= need * (1 - slack), (b, p, a, c, rho, need)


def test_a_curves_knots_in_a_batch_are_its_knots_alone():
    """Only correctly rounded operations: the layout of a curve does not depend on the
    batch it is in (nor on the free pieces that pad its row)."""
    for dtype in (torch.float32, F64):
        curve = _random_splines(3, 37, dtype=dtype)
        edges, q = _pieces(curve)
        tol = torcharc.ArcLengthTable(curve).tol
        n = gauss_series.nodes_for(dtype)

        def layout(e, qq, tol=tol, n=n):
            return zero_layout.layout_from_zeros(e, *zero_layout.speed_zeros(qq),
                                                 zero_layout.piece_lengths(qq, e), tol, n,
                                                 10_000, margin=layout_module._MARGIN,
                                                 slow_safety=layout_module._SLOW_SAFETY)

        whole = layout(edges, q)
        for b in (0, 17, 36):
            one = torcharc.BezierSpline(curve.control_points[b], degree=3)
            alone_edges = piece_edges(one)
            alone_q = one._velocity_polynomial(alone_edges[:-1], alone_edges[1:])
            alone = layout(alone_edges, alone_q)
            real = alone.shape[-1]
            assert torch.equal(whole[b, :real], alone)
            assert bool((whole[b, real:] == 1).all())


@pytest.mark.parametrize("dtype, nodes", [(F64, 12), (F64, 16), (torch.float32, 8),
                                          (torch.float32, 12)])
def test_the_first_measurement_mostly_suffices(monkeypatch, dtype, nodes):
    """What the layout is for: on 256 random 8-segment splines the default table's first
    measurement meets the tolerance (no refinement round), with about the intervals the
    sampled start ends with after its rounds (each node count a default takes)."""
    curve = _random_splines(11, 256, dtype=dtype)
    rounds = []
    original = layout_module.TableLayout._missed_parts

    def spy(self, *args, **kwargs):
        parts = original(self, *args, **kwargs)
        rounds.append(parts is not None)
        return parts

    monkeypatch.setattr(layout_module.TableLayout, "_missed_parts", spy)
    table = torcharc.ArcLengthTable(curve, nodes=nodes)
    predicted_rounds = list(rounds)
    rounds.clear()
    monkeypatch.setattr(layout_module.TableLayout, "_first_layout", lambda *a: None)
    sampled = torcharc.ArcLengthTable(curve, nodes=nodes)
    assert predicted_rounds == [False]
    assert len(rounds) >= 3                       # the sampled start refines in rounds
    real = (table.t.diff(dim=-1) > 0).sum()
    real_sampled = (sampled.t.diff(dim=-1) > 0).sum()
    assert 0.8 * real_sampled <= real <= 1.1 * real_sampled


def _reference_length(points: np.ndarray, a: float, b: float) -> float:
    """``∫_a^b ‖P'‖`` of one cubic Bezier spline by SciPy, piece by piece."""
    m = (len(points) - 1) // 3
    total = 0.0
    for k in range(m):
        p = points[3 * k: 3 * k + 4]
        d = 3 * np.diff(p, axis=0)

        def speed(t, d=d, k=k):
            u = t * m - k
            v = d[0] * (1 - u) ** 2 + 2 * d[1] * u * (1 - u) + d[2] * u * u
            return m * np.hypot(*v)

        lo, hi = max(a, k / m), min(b, (k + 1) / m)
        if hi > lo:
            total += integrate.quad(speed, lo, hi, epsabs=0, epsrel=1e-13, limit=400)[0]
    return total


def test_tables_it_starts_meet_the_tolerance_against_scipy():
    """Lengths and constant-speed points of tables started from the zeros (random
    splines, a near-cusp among them) against SciPy's quadrature: within the default
    tolerance of L."""
    curve = _random_splines(5, 4)
    near_cusp = torch.tensor([[0, 0], [1, 1e-3], [-1, 1e-3], [0, 1e-6], [1, 1], [2, 0],
                              [3, 1]], dtype=F64)
    curves = [curve.control_points[b] for b in range(4)] + [near_cusp]
    for points in curves:
        c = torcharc.BezierSpline(points, degree=3)
        table = torcharc.ArcLengthTable(c)
        pts = points.numpy()
        L = _reference_length(pts, 0.0, 1.0)
        assert abs(float(table.length) - L) <= 1e-10 * L
        u = torch.linspace(0, 1, 9, dtype=F64)
        t = table.t_of_s(u, normalized=True)
        for uk, tk in zip(u.tolist()[1:-1], t.tolist()[1:-1], strict=True):
            assert abs(_reference_length(pts, 0.0, tk) - uk * L) <= 1e-10 * L
