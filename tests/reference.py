"""Independent arc-length references for the property and glyph tests.

Nothing here imports torcharc. Each curve family is rewritten in NumPy from its documented
definition (Bezier control points per piece, the Catmull-Rom and Hermite tangent formulas,
B-splines and NURBS through `scipy.interpolate.BSpline`, closed forms for polylines, arcs
and helices), and lengths are integrated with `scipy.integrate.quad_vec`:

- every smooth piece is integrated on its own, and inside a piece the interval is split
  at every critical point of ``‖P'‖²`` (roots of its derivative: cusps, zero-speed ends,
  slow points), so no integrand has a kink;
- ``s(t)`` at a parameter ``t`` in piece ``p`` is the sum of the piece lengths before
  ``p``, the integrals between the anchors (piece start and critical points) up to the last
  anchor ``a <= t``, and one integral ``∫_a^t ‖P'‖`` — each target has its own integral
  (substituted onto ``[0, 1]`` and integrated as one vector by ``quad_vec``), so errors do
  not accumulate along the targets.

The reference error is ~1e-15 of the length (checked against `mpmath.quad` and closed
forms in ``test_properties.py``).

Shape conventions: control data ``(n, D)`` for one curve; parameters ``t`` ``(N,)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.polynomial.polynomial as npoly
from scipy import integrate, interpolate, optimize

#: Absolute error asked of every quad_vec call, relative to the curve's length.
_EPS = 2e-16


# --------------------------------------------------------------------------- pieces
class Pieces:
    """The smooth pieces of one curve: global ``t`` edges and a local speed per piece.

    Piece ``p`` covers ``t ∈ [edges[p], edges[p+1]]`` with local ``x = (t - e_p)/(e_{p+1} - e_p)``;
    ``g_p(x) = ‖dP/dx‖`` is its speed in ``x``, so ``∫ ‖dP/dt‖ dt = ∫ g_p(x) dx``.
    """

    edges: np.ndarray

    def local_speed(self, piece: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``g_p(x)`` for arrays of piece indices and local parameters of one shape."""
        raise NotImplementedError

    def critical_points(self, piece: int) -> np.ndarray:
        """Sorted local ``x`` in ``(0, 1)`` where ``d‖P'‖²/dx`` vanishes (or may)."""
        raise NotImplementedError

    @property
    def count(self) -> int:
        return len(self.edges) - 1


def _bernstein(x: np.ndarray, n: int) -> np.ndarray:
    """Bernstein basis of degree ``n`` at ``x``: ``(..., n + 1)``."""
    x = x[..., None]
    i = np.arange(n + 1)
    binom = np.array([math.comb(n, k) for k in range(n + 1)], dtype=np.float64)
    return binom * x**i * (1.0 - x) ** (n - i)


def _power_coefficients(ctrl: np.ndarray) -> np.ndarray:
    """Bezier control points ``(n + 1, D)`` -> power coefficients ``(n + 1, D)`` (low first)."""
    n = ctrl.shape[0] - 1
    out = np.zeros_like(ctrl)
    for j in range(n + 1):
        acc = np.zeros(ctrl.shape[1])
        for i in range(j + 1):
            acc = acc + (-1) ** (j - i) * math.comb(j, i) * ctrl[i]
        out[j] = math.comb(n, j) * acc
    return out


def _polish_roots(dq: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Real parts of near-real roots of the polynomial ``dq`` in (0, 1), polished by Newton."""
    out = []
    ddq = npoly.polyder(dq)
    for r in roots:
        if abs(r.imag) > 1e-6 * max(1.0, abs(r.real)):
            continue
        x = float(r.real)
        for _ in range(4):
            d = npoly.polyval(x, ddq)
            if d == 0:
                break
            x = x - npoly.polyval(x, dq) / d
        if 0.0 < x < 1.0:
            out.append(x)
    return np.unique(np.asarray(out, dtype=np.float64))


class BezierPieces(Pieces):
    """Pieces that are Bezier curves of one degree: ``ctrl`` ``(P, d + 1, D)``."""

    def __init__(self, ctrl: np.ndarray, edges: np.ndarray) -> None:
        self.ctrl = np.asarray(ctrl, dtype=np.float64)
        self.edges = np.asarray(edges, dtype=np.float64)
        if self.ctrl.ndim != 3 or self.ctrl.shape[0] != self.count:
            raise ValueError(f"ctrl must be (P, d+1, D) with P = {self.count}, got "
                             f"{self.ctrl.shape}")
        d = self.ctrl.shape[1] - 1
        # dP/dx is the degree-(d-1) Bezier of d·(C_{i+1} - C_i).
        self.hodograph = d * np.diff(self.ctrl, axis=1)                    # (P, d, D)

    def local_velocity(self, piece: np.ndarray, x: np.ndarray) -> np.ndarray:
        h = self.hodograph[piece]                                          # (..., d, D)
        basis = _bernstein(x, h.shape[-2] - 1)                             # (..., d)
        return np.einsum("...i,...id->...d", basis, h)

    def local_speed(self, piece, x):
        return np.linalg.norm(self.local_velocity(piece, x), axis=-1)

    def critical_points(self, piece: int) -> np.ndarray:
        coef = _power_coefficients(self.hodograph[piece])                  # (d, D)
        q = np.zeros(1)
        for k in range(coef.shape[1]):
            q = npoly.polyadd(q, npoly.polymul(coef[:, k], coef[:, k]))
        dq = npoly.polyder(q)
        scale = np.abs(dq).max() if dq.size else 0.0
        if dq.size < 2 or scale == 0.0:
            return np.zeros(0)
        dq = np.where(np.abs(dq) <= 1e-15 * scale, 0.0, dq)
        dq = npoly.polytrim(dq)
        if dq.size < 2:
            return np.zeros(0)
        return _polish_roots(dq, npoly.polyroots(dq))


class FunctionPieces(Pieces):
    """Pieces given by vectorised global velocity and acceleration ``t -> (..., D)``.

    Critical points are the sign changes of ``P'·P''`` on a grid of each piece, refined by
    `scipy.optimize.brentq` (a zero of the speed is a minimum of ``‖P'‖²``, so ``P'·P''``
    changes sign there).
    """

    def __init__(self, velocity: Callable[[np.ndarray], np.ndarray],
                 acceleration: Callable[[np.ndarray], np.ndarray], edges: np.ndarray,
                 grid: int = 257) -> None:
        self.velocity = velocity
        self.acceleration = acceleration
        self.edges = np.asarray(edges, dtype=np.float64)
        self.grid = grid

    def _t(self, piece, x):
        a, b = self.edges[piece], self.edges[piece + 1]
        return a + (b - a) * x, b - a

    def local_speed(self, piece, x):
        t, w = self._t(piece, x)
        return np.linalg.norm(self.velocity(t), axis=-1) * w

    def critical_points(self, piece: int) -> np.ndarray:
        def f(x):
            t, _ = self._t(np.full(np.shape(x), piece), np.asarray(x, dtype=np.float64))
            return np.sum(self.velocity(t) * self.acceleration(t), axis=-1)

        x = np.linspace(0.0, 1.0, self.grid)
        y = f(x)
        out = [float(x[i]) for i in range(1, len(x) - 1) if y[i] == 0.0]
        for i in np.nonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]:
            out.append(optimize.brentq(lambda z: float(f(np.array(z))), x[i], x[i + 1],
                                       xtol=1e-16, rtol=4 * np.finfo(float).eps))
        out = [v for v in out if 0.0 < v < 1.0]
        return np.unique(np.asarray(out, dtype=np.float64))


# --------------------------------------------------------------------------- references
class Reference:
    """``s(t)`` and ``L`` of one curve: abstract."""

    length: float

    def s(self, t) -> np.ndarray:
        raise NotImplementedError

    def speed(self, t) -> np.ndarray:
        """``‖dP/dt‖`` at ``t``, a breakpoint evaluated on the piece to its right."""
        raise NotImplementedError


#: Breakpoints of `_quad_vec`'s second try.
_GRADED = tuple(sorted({*(10.0 ** -k for k in range(2, 13, 2)),
                        *(1.0 - 10.0 ** -k for k in range(2, 13, 2))}))


def _quad_vec(f: Callable[[float], np.ndarray], count: int, epsabs: float) -> np.ndarray:
    if count == 0:
        return np.zeros(0)
    res, err, info = integrate.quad_vec(f, 0.0, 1.0, epsabs=epsabs, epsrel=0.0, norm="max",
                                        limit=4000, full_output=True)
    if not info.success and err > 1e3 * epsabs:
        # A near-kink next to an end (a speed that nearly vanishes just past it) asks the
        # bisections for more than rounding lets their error estimates show: again, with
        # breakpoints graded geometrically towards both ends.
        res, err, info = integrate.quad_vec(f, 0.0, 1.0, epsabs=epsabs, epsrel=0.0,
                                            norm="max", limit=4000, full_output=True,
                                            points=_GRADED)
    if not info.success and err > 1e3 * epsabs:
        raise RuntimeError(f"reference quadrature failed: error {err:.2e} > {epsabs:.2e} "
                           f"({info.message})")
    return np.asarray(res, dtype=np.float64).reshape(count)


def _rough_integrals(pieces: Pieces, which, lo, hi) -> np.ndarray:
    """20-point Gauss-Legendre integrals of ``g`` over ``[lo, hi]``: only to set scales."""
    width = hi - lo
    nodes, weights = np.polynomial.legendre.leggauss(20)
    y = 0.5 * (nodes + 1.0)
    return sum(0.5 * w * pieces.local_speed(which, lo + width * yy) * width
               for w, yy in zip(weights, y, strict=True))


class PiecewiseReference(Reference):
    """Reference built from [`Pieces`][reference.Pieces] by ``quad_vec``.

    Args:
        pieces: the curve's pieces.
        scale: the length that sets the absolute error asked of every integral
            (``2e-16·scale``); default the curve's length.
    """

    def __init__(self, pieces: Pieces, scale: float | None = None) -> None:
        self.pieces = pieces
        P = pieces.count
        self.anchors = [np.concatenate([[0.0], pieces.critical_points(p), [1.0]])
                        for p in range(P)]
        # Integrals between consecutive anchors of every piece, as one vector.
        which = np.concatenate([np.full(len(a) - 1, p) for p, a in enumerate(self.anchors)])
        lo = np.concatenate([a[:-1] for a in self.anchors])
        hi = np.concatenate([a[1:] for a in self.anchors])
        if scale is None:
            scale = float(np.sum(_rough_integrals(pieces, which, lo, hi)))
        self.scale = scale
        parts = self._integrals(which, lo, hi)
        self.anchor_s = []
        start = 0
        offsets = [0.0]
        for a in self.anchors:
            seg = parts[start:start + len(a) - 1]
            start += len(a) - 1
            self.anchor_s.append(np.concatenate([[0.0], np.cumsum(seg)]))
            offsets.append(offsets[-1] + float(np.sum(seg)))
        self.piece_s = np.asarray(offsets)                                 # (P + 1,)
        self.piece_length = np.diff(self.piece_s)
        self.length = float(self.piece_s[-1])

    def _integrals(self, which, lo, hi) -> np.ndarray:
        width = hi - lo
        epsabs = _EPS * self.scale
        if epsabs <= 1e-300:
            return np.zeros(len(lo))

        def f(y):
            return self.pieces.local_speed(which, lo + width * y) * width

        return _quad_vec(f, len(lo), epsabs)

    def within(self, piece: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``∫_0^x g_p`` for arrays of piece indices and local parameters (one shape)."""
        piece = np.asarray(piece).reshape(-1)
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        anchor = np.empty_like(x)
        base = np.empty_like(x)
        for p in np.unique(piece):
            sel = piece == p
            a = self.anchors[p]
            j = np.clip(np.searchsorted(a, x[sel], side="right") - 1, 0, len(a) - 2)
            anchor[sel] = a[j]
            base[sel] = self.anchor_s[p][j]
        return base + self._integrals(piece, anchor, x)

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        edges = self.pieces.edges
        piece = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, self.pieces.count - 1)
        a, b = edges[piece], edges[piece + 1]
        return piece, np.clip((t - a) / (b - a), 0.0, 1.0)

    def s(self, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        piece, x = self._locate(t.reshape(-1))
        return (self.piece_s[piece] + self.within(piece, x)).reshape(t.shape)

    def speed(self, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        piece, x = self._locate(t)
        width = self.pieces.edges[piece + 1] - self.pieces.edges[piece]
        return self.pieces.local_speed(piece, x) / width


class SplineGroup:
    """References of many Bezier splines of one degree and segment count, integrated together
    (one ``quad_vec`` per query instead of one per curve).

    Each integral is asked for ``2e-16`` of the shortest curve's length.

    Shape:
        - ``ctrl``: ``(B, degree·m + 1, D)``.
        - [`s`][reference.SplineGroup.s]: ``t`` ``(B, N)`` -> ``(B, N)``.
    """

    def __init__(self, ctrl: np.ndarray, degree: int) -> None:
        ctrl = np.asarray(ctrl, dtype=np.float64)
        B, n, _ = ctrl.shape
        m = (n - 1) // degree
        seg = np.stack([ctrl[:, degree * k: degree * (k + 1) + 1] for k in range(m)], axis=1)
        pieces = BezierPieces(seg.reshape(B * m, degree + 1, -1), uniform_edges(B * m))
        which = np.arange(B * m)
        rough = _rough_integrals(pieces, which, np.zeros(B * m), np.ones(B * m))
        rough = rough.reshape(B, m).sum(-1)
        positive = rough[rough > 0]
        self.inner = PiecewiseReference(pieces, scale=float(positive.min()) if positive.size
                                        else 0.0)
        self.m = m
        self.edges = uniform_edges(m)
        piece_length = self.inner.piece_length.reshape(B, m)
        self.start = np.concatenate([np.zeros((B, 1)), np.cumsum(piece_length, -1)], -1)
        self.lengths = self.start[:, -1]

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(self.edges, t, side="right") - 1, 0, self.m - 1)
        a, b = self.edges[k], self.edges[k + 1]
        rows = np.arange(t.shape[0])[:, None]
        return k, rows * self.m + k, np.clip((t - a) / (b - a), 0.0, 1.0)

    def s(self, t) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        k, piece, x = self._locate(t)
        rows = np.arange(t.shape[0])[:, None]
        return self.start[rows, k] + self.inner.within(piece, x).reshape(t.shape)


@dataclass
class ClosedForm(Reference):
    """A reference given by closed forms of ``L``, ``s(t)`` and ``‖P'(t)‖``."""

    length: float
    s_fn: Callable[[np.ndarray], np.ndarray]
    speed_fn: Callable[[np.ndarray], np.ndarray]

    def s(self, t):
        return self.s_fn(np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0))

    def speed(self, t):
        return self.speed_fn(np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0))


# --------------------------------------------------------------------------- families
def uniform_edges(m: int) -> np.ndarray:
    """``k / m`` for ``k = 0 .. m``, each the correctly rounded quotient."""
    return np.arange(m + 1, dtype=np.float64) / m


def bezier(ctrl: np.ndarray) -> Reference:
    """One Bezier curve with control points ``(n, D)``."""
    return PiecewiseReference(BezierPieces(np.asarray(ctrl)[None], uniform_edges(1)))


def bezier_spline(ctrl: np.ndarray, degree: int) -> Reference:
    """A composite Bezier path: segment ``k`` uses points ``degree·k .. degree·(k+1)``."""
    ctrl = np.asarray(ctrl, dtype=np.float64)
    m = (ctrl.shape[0] - 1) // degree
    seg = np.stack([ctrl[degree * k: degree * (k + 1) + 1] for k in range(m)])
    return PiecewiseReference(BezierPieces(seg, uniform_edges(m)))


def hermite_segments(p0, t0, p1, t1) -> np.ndarray:
    """Cubic Bezier control points ``(..., 4, D)`` of Hermite segments (tangents in ``u``)."""
    return np.stack([p0, p0 + t0 / 3.0, p1 - t1 / 3.0, p1], axis=-2)


def hermite(points: np.ndarray, tangents: np.ndarray) -> Reference:
    # About the first point (lengths do not change under a translation): ``p + m/3`` would
    # round to the coordinates' size, not the curve's.
    p, v = np.asarray(points, dtype=np.float64), np.asarray(tangents, dtype=np.float64)
    p = p - p[:1]
    seg = hermite_segments(p[:-1], v[:-1], p[1:], v[1:])
    return PiecewiseReference(BezierPieces(seg, uniform_edges(len(p) - 1)))


def catmull_rom_segments(points: np.ndarray, alpha: float, closed: bool) -> np.ndarray:
    """Bezier control points ``(m, 4, D)`` of a Catmull-Rom spline, from the documented
    tangents ``T1 = Δ1·[(P1 - P0)/Δ0 - (P2 - P0)/(Δ0 + Δ1)] + (P2 - P1)`` and
    ``T2 = (P2 - P1) - Δ1·[(P3 - P1)/(Δ1 + Δ2) - (P3 - P2)/Δ2]`` with ``Δ = |chord|^alpha``,
    ``Δ = 0`` for chords ``<= eps·(longest chord)`` and ``x/0 = 0``; open splines use the
    phantom ends ``2·P_0 - P_1`` and ``2·P_{n-1} - P_{n-2}``."""
    p = np.asarray(points, dtype=np.float64)
    if closed:
        ext = np.concatenate([p[-1:], p, p[:2]])
    else:
        ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    chords = np.linalg.norm(np.diff(ext, axis=0), axis=1)
    if alpha == 0.0:
        dt = np.ones_like(chords)
    else:
        tiny = chords <= np.finfo(np.float64).eps * chords.max()
        dt = np.where(tiny, 0.0, np.where(tiny, 1.0, chords) ** alpha)

    def ratio(num, den):
        return np.where(den[:, None] > 0, num / np.where(den > 0, den, 1.0)[:, None], 0.0)

    m = len(ext) - 3
    out = []
    d0, d1, d2 = dt[:m], dt[1:m + 1], dt[2:m + 2]
    p0, p1, p2, p3 = ext[:m], ext[1:m + 1], ext[2:m + 2], ext[3:m + 3]
    t1 = d1[:, None] * (ratio(p1 - p0, d0) - ratio(p2 - p0, d0 + d1)) + (p2 - p1)
    t2 = (p2 - p1) - d1[:, None] * (ratio(p3 - p1, d1 + d2) - ratio(p3 - p2, d2))
    out = hermite_segments(p1, t1, p2, t2)
    return out


def catmull_rom(points: np.ndarray, alpha: float, closed: bool) -> Reference:
    points = np.asarray(points, dtype=np.float64)
    seg = catmull_rom_segments(points - points[:1], alpha, closed)      # (as `hermite`)
    return PiecewiseReference(BezierPieces(seg, uniform_edges(seg.shape[0])))


def polyline(points: np.ndarray, closed: bool = False) -> Reference:
    """Closed form: cumulative chord lengths, uniform in ``t`` per segment."""
    p = np.asarray(points, dtype=np.float64)
    if closed:
        p = np.concatenate([p, p[:1]])
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    m = len(seg)
    edges = uniform_edges(m)

    def index(t):
        return np.clip(np.searchsorted(edges, t, side="right") - 1, 0, m - 1)

    def s(t):
        k = index(t)
        return cum[k] + (t - edges[k]) / (edges[k + 1] - edges[k]) * seg[k]

    return ClosedForm(float(cum[-1]), s, lambda t: m * seg[index(t)])


def arc(radius: float, sweep: float) -> Reference:
    L = abs(radius * sweep)
    return ClosedForm(L, lambda t: L * t, lambda t: np.full_like(t, L))


def helix(radius: float, pitch: float, turns: float) -> Reference:
    L = abs(turns) * math.hypot(2 * math.pi * radius, pitch)
    return ClosedForm(L, lambda t: L * t, lambda t: np.full_like(t, L))


def bspline_knots(n: int, degree: int, closed: bool, knots=None) -> np.ndarray:
    """The documented knot vectors: clamped uniform, or periodic ``(k - p)/n``."""
    if closed:
        return (np.arange(-degree, n + degree + 1, dtype=np.float64)) / n
    if knots is not None:
        return np.asarray(knots, dtype=np.float64)
    inner = np.linspace(0.0, 1.0, n - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


def bspline(ctrl: np.ndarray, degree: int, knots=None, weights=None,
            closed: bool = False) -> Reference:
    """B-spline / NURBS through `scipy.interpolate.BSpline` (homogeneous coordinates)."""
    c = np.asarray(ctrl, dtype=np.float64)
    # Lengths do not change under a translation, and the rational velocity
    # (A' - W'·P)/W cancels to the control points' magnitude: far from the origin (a
    # curve 1 long at 2e8) its rounding would be noise to the quadrature. Relative to the
    # first point the coordinates are the curve's own size (``c - c_0`` rounds relative to
    # it), so the reference stays exact to its extent.
    c = c - c[:1]
    n = c.shape[0]
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    kv = bspline_knots(n, degree, closed, knots)
    if closed:
        c = np.concatenate([c, c[:degree]])
        if w is not None:
            w = np.concatenate([w, w[:degree]])
    num = c.shape[0]
    lo, hi = kv[degree], kv[num]
    coef = c if w is None else np.concatenate([c * w[:, None], w[:, None]], axis=1)
    spl = interpolate.BSpline(kv, coef, degree, extrapolate=False)
    scale = hi - lo

    def parts(t, k):
        # Derivatives evaluated span by span (``nu=``): BSpline.derivative refuses repeated
        # interior knots, across which the curve is only C^(p - multiplicity).
        u = np.clip(lo + np.asarray(t) * scale, lo, hi)
        A = spl(u)
        A1 = spl(u, nu=1)
        A2 = spl(u, nu=2) if degree >= 2 else np.zeros_like(A)
        return A, A1, A2

    def velocity(t):
        A, A1, _ = parts(t, 1)
        if w is None:
            return A1 * scale
        P = A[..., :-1] / A[..., -1:]
        return (A1[..., :-1] - A1[..., -1:] * P) / A[..., -1:] * scale

    def acceleration(t):
        A, A1, A2 = parts(t, 2)
        if w is None:
            return A2 * scale**2
        W, W1, W2 = A[..., -1:], A1[..., -1:], A2[..., -1:]
        P = A[..., :-1] / W
        V = (A1[..., :-1] - W1 * P) / W
        return (A2[..., :-1] - 2 * W1 * V - W2 * P) / W * scale**2

    inner = np.unique(kv[(kv > lo) & (kv < hi)])
    edges = np.concatenate([[0.0], (inner - lo) / scale, [1.0]])
    return PiecewiseReference(_BSplinePieces(velocity, acceleration, edges, kv, lo, scale))


class _BSplinePieces(FunctionPieces):
    """B-spline pieces evaluated strictly inside their knot span (scipy picks the span to
    the right of a knot; a piece's own right end is approached from inside)."""

    def __init__(self, velocity, acceleration, edges, knots, lo, scale) -> None:
        super().__init__(velocity, acceleration, edges)
        self.u_edges = lo + edges * scale

    def _t(self, piece, x):
        a, b = self.edges[piece], self.edges[piece + 1]
        t = a + (b - a) * x
        # x = 1 would be evaluated on the next span: step back inside this one.
        t = np.where(np.asarray(x) >= 1.0, np.nextafter(b, a), t)
        return t, b - a


def function_reference(velocity, acceleration) -> Reference:
    """A one-piece curve given by its global velocity and acceleration."""
    return PiecewiseReference(FunctionPieces(velocity, acceleration, uniform_edges(1)))


# --------------------------------------------------------------------------- glyphs
LINES = ("start", "end", "mid")


def quadratic_contours(points: np.ndarray, on_curve: np.ndarray, ends,
                       line: str = "start") -> list[np.ndarray]:
    """TrueType contours as closed quadratic Bezier splines, each ``(2m + 1, 2)``.

    Two consecutive off-curve points imply an on-curve point at their midpoint. A straight
    line between two on-curve points becomes a quadratic whose control point sits on its
    start point (``line="start"``), on its end point (``"end"``) or at its midpoint
    (``"mid"``). A contour with no on-curve point starts at the implied midpoint of its last
    and first points. Contours of fewer than two points are skipped.

    Shape:
        - ``points``: ``(n, 2)``; ``on_curve``: ``(n,)`` bool; ``ends``: last point index of
          each contour (TrueType's ``endPtsOfContours``).
    """
    if line not in LINES:
        raise ValueError(f"line must be one of {LINES}, got {line!r}")
    out = []
    first = 0
    for last in ends:
        pts = np.asarray(points[first:last + 1], dtype=np.float64)
        on = np.asarray(on_curve[first:last + 1], dtype=bool)
        first = last + 1
        if len(pts) < 2:
            continue
        if on.any():
            r = int(np.argmax(on))
            pts, on = np.roll(pts, -r, axis=0), np.roll(on, -r)
            start, rest, rest_on = pts[0], list(pts[1:]), list(on[1:])
        else:
            start = 0.5 * (pts[-1] + pts[0])
            rest, rest_on = list(pts), list(on)
        rest.append(start)
        rest_on.append(True)
        seq = [start]
        pending = None
        for q, q_on in zip(rest, rest_on, strict=True):
            if q_on:
                if pending is None:
                    a = seq[-1]
                    seq.append({"start": a, "end": q, "mid": 0.5 * (a + q)}[line].copy())
                else:
                    seq.append(pending)
                    pending = None
                seq.append(q)
            elif pending is None:
                pending = q
            else:
                seq.append(pending)
                seq.append(0.5 * (pending + q))          # the implied on-curve point
                pending = q
        out.append(np.stack(seq))
    return out
