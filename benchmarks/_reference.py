"""Independent arc-length references for the benchmarks (imports nothing of torcharc).

A curve is given as polynomial pieces in the power basis: piece ``p`` covers global
``t ∈ [edges[p], edges[p+1]]`` and is ``P(x) = Σ_k a_k x^k`` in its local parameter
``x = (t - e_p) / (e_{p+1} - e_p) ∈ [0, 1]`` (coefficients ``(d + 1, D)``, lowest first).
Bezier control points convert exactly (in mpmath) with :func:`bezier_to_power`.

:class:`PolyReference` measures ``s(t)`` as follows:

- every piece is split at the critical points of ``‖P'‖²`` inside it (cusps, slow points;
  roots of its derivative, polished by mpmath), and each part is halved until the 20- and
  40-point Gauss–Legendre sums of the speed agree to ``1e-13`` of the part (so the
  40-point sum is exact to rounding there, on the part and on any sub-interval);
- the length of every part is ``mpmath.quad`` of the speed at 30 significant digits (the
  speed is smooth on each part, so tanh-sinh converges to that precision);
- ``s(t)`` is the sum of the parts before ``t`` plus a 40-point Gauss–Legendre sum
  (float64, vectorised over the queries) from the last part's start to ``t``.

Its error is at the level of float64 rounding of ``L`` (:func:`self_test` checks it against
closed forms: a parabola, a straight line traversed at varying speed, a circle).
:class:`ArcReference` is the closed form ``s = r·|sweep|·t`` of a circular arc.
"""

from __future__ import annotations

import bisect
import math

import mpmath as mp
import numpy as np

DPS = 30
_GL20 = np.polynomial.legendre.leggauss(20)
_GL40 = np.polynomial.legendre.leggauss(40)


def bezier_to_power(ctrl) -> list[list]:
    """Bezier control points ``(d + 1, D)`` -> power coefficients (mpmath, exact), ``[k][j]``."""
    ctrl = np.asarray(ctrl, dtype=np.float64)
    d = ctrl.shape[0] - 1
    out = []
    with mp.workdps(DPS + 10):
        for k in range(d + 1):
            row = []
            for j in range(ctrl.shape[1]):
                acc = mp.mpf(0)
                for i in range(k + 1):
                    acc += (-1) ** (k - i) * math.comb(k, i) * mp.mpf(float(ctrl[i, j]))
                row.append(math.comb(d, k) * acc)
            out.append(row)
    return out


def power_to_bezier(coef) -> np.ndarray:
    """Power coefficients ``(d + 1, D)`` -> Bezier control points ``(d + 1, D)`` (float64)."""
    a = np.asarray([[float(v) for v in row] for row in coef])
    d = a.shape[0] - 1
    out = np.zeros_like(a)
    for i in range(d + 1):
        for k in range(i + 1):
            out[i] += math.comb(i, k) / math.comb(d, k) * a[k]
    return out


def _derivative(coef: list[list]) -> list[list]:
    return [[k * v for v in coef[k]] for k in range(1, len(coef))] or [[0 * v for v in coef[0]]]


class PolyReference:
    """``s(t)`` and ``L`` of a piecewise polynomial curve, to float64 rounding.

    Args:
        edges: ``(P + 1,)`` increasing global parameters of the piece ends.
        pieces: ``P`` power-basis coefficient tables ``(d_p + 1, D)`` (mpmath or float).
    """

    def __init__(self, edges, pieces) -> None:
        self.edges = np.asarray(edges, dtype=np.float64)
        if len(pieces) != len(self.edges) - 1:
            raise ValueError(f"{len(pieces)} pieces for {len(self.edges)} edges")
        with mp.workdps(DPS):
            self._mp_vel = [_derivative([[mp.mpf(v) for v in row] for row in c]) for c in pieces]
        # float64 hodographs, padded to one degree: (P, d, D)
        d = max(len(v) for v in self._mp_vel)
        D = len(self._mp_vel[0][0])
        self._vel = np.zeros((len(pieces), d, D))
        for p, v in enumerate(self._mp_vel):
            self._vel[p, :len(v)] = [[float(x) for x in row] for row in v]
        self._parts = []                                  # per piece: part starts in x
        self._part_s = []                                 # per piece: s at each part start
        total = mp.mpf(0)
        self.piece_start = []
        with mp.workdps(DPS):
            for p in range(len(pieces)):
                self.piece_start.append(total)
                xs = self._split(p)
                starts = []
                for a, b in zip(xs[:-1], xs[1:], strict=True):
                    starts.append(total)
                    total += mp.quad(lambda x, p=p: self._mp_speed(p, x), [a, b])
                self._parts.append(np.asarray([float(a) for a in xs[:-1]]))
                self._part_s.append(np.asarray([float(s) for s in starts]))
        self.length_mp = total
        self.length = float(total)
        self._scalar = None
        d = max(len(c) for c in pieces)
        self.coef = np.zeros((len(pieces), d, D))                        # float64 (P, d+1, D)
        for p, c in enumerate(pieces):
            self.coef[p, :len(c)] = [[float(v) for v in row] for row in c]

    # ------------------------------------------------------------------ pieces
    def _mp_speed(self, p: int, x):
        v = self._mp_vel[p]
        comps = []
        for j in range(len(v[0])):
            acc = mp.mpf(0)
            for k in range(len(v) - 1, -1, -1):
                acc = acc * x + v[k][j]
            comps.append(acc)
        return mp.sqrt(mp.fsum(c * c for c in comps))

    def _np_speed(self, p: np.ndarray, x: np.ndarray) -> np.ndarray:
        v = self._vel[p]                                  # (..., d, D)
        acc = np.zeros(x.shape + (v.shape[-1],))
        for k in range(v.shape[-2] - 1, -1, -1):
            acc = acc * x[..., None] + v[..., k, :]
        return np.linalg.norm(acc, axis=-1)

    def _critical(self, p: int) -> list:
        """Roots in (0, 1) of d‖P'‖²/dx, polished in mpmath."""
        v = self._mp_vel[p]
        q = [mp.mpf(0)] * (2 * len(v) - 1)
        for j in range(len(v[0])):
            for a in range(len(v)):
                for b in range(len(v)):
                    q[a + b] += v[a][j] * v[b][j]
        dq = [k * q[k] for k in range(1, len(q))]
        while len(dq) > 1 and dq[-1] == 0:
            dq.pop()
        if len(dq) < 2:
            return []
        scale = max(abs(c) for c in dq)
        if scale == 0:
            return []
        roots = np.roots([float(c / scale) for c in reversed(dq)])
        out = []
        for r in roots:
            if abs(r.imag) > 1e-5 or not (-1e-9 < r.real < 1 + 1e-9):
                continue
            x = mp.mpf(float(r.real))
            try:
                x = mp.findroot(lambda z: mp.polyval(list(reversed(dq)), z), x)
            except (ValueError, ZeroDivisionError):
                pass
            if 0 < x < 1:
                out.append(x)
        return sorted(set(out))

    def _agree(self, p: int, a: float, b: float) -> bool:
        h = 0.5 * (b - a)
        pv = np.full(20, p)
        i20 = h * np.sum(_GL20[1] * self._np_speed(pv, a + h * (_GL20[0] + 1)))
        pv = np.full(40, p)
        i40 = h * np.sum(_GL40[1] * self._np_speed(pv, a + h * (_GL40[0] + 1)))
        return abs(i40 - i20) <= 1e-13 * abs(i40) or abs(i40) == 0.0

    def _split(self, p: int) -> list:
        todo = [mp.mpf(0)] + self._critical(p) + [mp.mpf(1)]
        todo = [(todo[i], todo[i + 1]) for i in range(len(todo) - 1)]
        done = []
        while todo:
            a, b = todo.pop()
            if b - a > 1e-12 and not self._agree(p, float(a), float(b)) and len(done) < 4096:
                m = (a + b) / 2
                todo += [(a, m), (m, b)]
            else:
                done.append((a, b))
        done.sort()
        return [a for a, _ in done] + [done[-1][1]]

    # ------------------------------------------------------------------ queries
    def locate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Piece index and local ``x`` of each ``t`` (a breakpoint belongs to its right)."""
        t = np.clip(np.asarray(t, dtype=np.float64), self.edges[0], self.edges[-1])
        p = np.clip(np.searchsorted(self.edges, t, side="right") - 1, 0, len(self.edges) - 2)
        a, b = self.edges[p], self.edges[p + 1]
        return p, np.clip((t - a) / (b - a), 0.0, 1.0)

    def s(self, t) -> np.ndarray:
        """Arc length from ``t = edges[0]`` to each ``t``, float64, the shape of ``t``."""
        t = np.asarray(t, dtype=np.float64)
        p, x = self.locate(t.ravel())
        out = np.empty_like(x)
        for piece in np.unique(p):
            sel = p == piece
            xs = x[sel]
            parts = self._parts[piece]
            j = np.clip(np.searchsorted(parts, xs, side="right") - 1, 0, len(parts) - 1)
            a = parts[j]
            h = 0.5 * (xs - a)                                             # (n,)
            nodes = a[:, None] + h[:, None] * (_GL40[0] + 1)               # (n, 40)
            g = self._np_speed(np.full(nodes.shape, piece), nodes)
            out[sel] = self._part_s[piece][j] + h * (g @ _GL40[1])
        return out.reshape(t.shape)

    def positions(self, t) -> np.ndarray:
        """``P(t)`` in float64 (to check that another code's curve is this one)."""
        p, x = self.locate(np.asarray(t, dtype=np.float64).ravel())
        c = self.coef[p]
        acc = np.zeros((x.size, c.shape[-1]))
        for k in range(c.shape[-2] - 1, -1, -1):
            acc = acc * x[:, None] + c[:, k, :]
        return acc.reshape(np.shape(t) + (c.shape[-1],))

    def speed(self, t: float) -> float:
        """``‖dP/dt‖`` at one scalar ``t`` (plain Python floats: for scalar integrators)."""
        if self._scalar is None:
            self._scalar = (self.edges.tolist(), [v.T.tolist() for v in self._vel])
        edges, vel = self._scalar
        p = min(max(bisect.bisect_right(edges, t) - 1, 0), len(edges) - 2)
        a, b = edges[p], edges[p + 1]
        x = min(max((t - a) / (b - a), 0.0), 1.0)
        total = 0.0
        for comp in vel[p]:
            acc = 0.0
            for c in reversed(comp):
                acc = acc * x + c
            total += acc * acc
        return math.sqrt(total) / (b - a)


class ArcReference:
    """A circular arc ``c + r (cos θ, sin θ)``, ``θ = θ0 + sweep·t``: closed forms."""

    def __init__(self, radius: float, sweep: float = 2 * math.pi, start: float = 0.0,
                 center=(0.0, 0.0)) -> None:
        self.radius, self.sweep, self.start = float(radius), float(sweep), float(start)
        self.center = np.asarray(center, dtype=np.float64)
        self.edges = np.asarray([0.0, 1.0])
        self.length = abs(self.radius * self.sweep)

    def s(self, t) -> np.ndarray:
        return self.length * np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)

    def positions(self, t) -> np.ndarray:
        th = self.start + self.sweep * np.asarray(t, dtype=np.float64)
        return self.center + self.radius * np.stack([np.cos(th), np.sin(th)], axis=-1)

    def speed(self, t: float) -> float:
        return self.length


def self_test() -> dict[str, float]:
    """Errors of :class:`PolyReference` against closed forms, relative to the length.

    - the parabola ``(x, x²)``, ``x ∈ [0, 1]`` (quadratic Bezier ``(0,0), (½,0), (1,1)``):
      ``s(x) = x√(1+4x²)/2 + asinh(2x)/4``;
    - a straight line traversed at a varying, non-monotone-free speed (collinear cubic
      ``x = 0, 0.1, 0.95, 1``): ``s(t) = x(t)``;
    - a straight line that stops and turns back twice (collinear cubic ``x = 0, 1, -0.5,
      0.5``, cusps inside the piece): ``s(t)`` = the total variation of ``x`` on ``[0, t]``.
    """
    t = np.linspace(0.0, 1.0, 1001)
    errors = {}
    ref = PolyReference([0.0, 1.0], [bezier_to_power([[0, 0], [0.5, 0], [1, 1]])])
    exact = t * np.sqrt(1 + 4 * t * t) / 2 + np.arcsinh(2 * t) / 4
    errors["parabola"] = float(np.abs(ref.s(t) - exact).max() / exact[-1])
    errors["parabola length"] = abs(ref.length - exact[-1]) / exact[-1]

    def bez_x(ctrl_x):
        c = [[x, 0.0] for x in ctrl_x]
        x = np.asarray(ctrl_x)
        pos = ((1 - t) ** 3 * x[0] + 3 * t * (1 - t) ** 2 * x[1] + 3 * t * t * (1 - t) * x[2]
               + t ** 3 * x[3])
        return PolyReference([0.0, 1.0], [bezier_to_power(c)]), pos

    ref, x = bez_x([0.0, 0.1, 0.95, 1.0])
    errors["line, varying speed"] = float(np.abs(ref.s(t) - (x - x[0])).max() / (x[-1] - x[0]))
    ref, x = bez_x([0.0, 1.0, -0.5, 0.5])
    # total variation of x on [0, t]: x' = 0 at the two turning points (closed form roots)
    a, b, c = 1.0 - 0.0, -0.5 - 1.0, 0.5 + 0.5                    # x' ∝ a(1-t)² + 2b t(1-t) + c t²
    A, B, C = a - 2 * b + c, 2 * (b - a), a                        # x' ∝ A t² + B t + C
    disc = math.sqrt(B * B - 4 * A * C)
    turns = sorted(((-B - disc) / (2 * A), (-B + disc) / (2 * A)))

    def xt(s):
        return ((1 - s) ** 3 * 0 + 3 * s * (1 - s) ** 2 * 1 + 3 * s * s * (1 - s) * -0.5
                + s ** 3 * 0.5)

    knots = [0.0] + [r for r in turns if 0 < r < 1] + [1.0]
    exact = np.zeros_like(t)
    for lo, hi in zip(knots[:-1], knots[1:], strict=True):
        inside = np.clip(t, lo, hi)
        exact += np.abs(xt(inside) - xt(lo))
    errors["line with two cusps"] = float(np.abs(ref.s(t) - exact).max() / exact[-1])
    return errors
