"""The table of arc-length problems every method is held to, with independent references.

Each :class:`Problem` builds a curve (in any dtype, from float64 data) and knows its exact
length and its exact ``s(t)``:

- closed forms for the line, circle, arc, helix, polyline and collinear Bezier;
- for the hard curves, ``mpmath.quad`` at ``mp.dps = 30`` of the speed written out
  polynomially from each segment's Bezier control points (``segment_control_points()``, or
  the control points of a single Bezier) — nothing of torcharc's evaluation is used. The
  interval is split at every segment joint and at every critical point of ``‖P'‖²`` inside a
  segment (cusps and slow points included), found as real roots of its derivative with
  ``mpmath.polyroots``.

``s(t)`` at arbitrary ``t`` is ``S(a_j) + ∫_{a_j}^t ‖P'‖``: the anchors ``S(a_j)`` come from
mpmath; the short remainder is a 40-point Gauss–Legendre sum in float64 NumPy over an anchor
interval where the 20- and 40-point rules already agree to ``1e-9`` of the interval (so the
40-point sum is exact to rounding). The reference error is ~1e-16 of ``L``. References are
cached per problem for the life of the test process.

Tolerances for every assertion live in :data:`TOL`.
"""

from __future__ import annotations

import functools
import inspect
import itertools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import mpmath as mp
import numpy as np
import pytest
import torch

import torcharc
from torcharc import Arc, Bezier, BezierSpline, CatmullRom, Circle, Helix, Polyline

F64 = torch.float64
F32 = torch.float32
SEED = 20240603

#: Every numerical target of the arc-length suite, in one place (float64 unless noted).
TOL = {
    # relative length error |L - L_ref| / L_ref
    "length": {"quadrature": 1e-12, "newton": 1e-12, "table": 1e-12, "ode": 1e-9},
    # spacing error max |s_ref(t(s*)) - s*| / L over 1001 uniform targets
    "spacing": {"newton": 1e-12, "table": 1e-9, "ode": 1e-7},
    # ripple max |Δs_i / (L/1000) - 1| over the same targets
    "ripple": {"newton": 1e-9, "table": 1e-6},
    # float32 curves: relative length and spacing error of every method
    "float32": 1e-5,
    # accuracy of the references themselves (relative to L)
    "reference": 1e-14,
}

#: Number of uniform targets of the spacing and ripple figures.
TARGETS = 1001


# ---------------------------------------------------------------------------- problems
@dataclass(frozen=True)
class Problem:
    """One curve with a known answer.

    Attributes:
        name: test id.
        data: float64 NumPy control data the curve is built from.
        build: ``(data as a tensor of some dtype) -> Curve``.
        hard: one of the issue's hard curves (an mpmath reference).
        exact_length: closed-form length (``None``: mpmath).
        exact_s: closed-form ``s(t)`` on float64 arrays (``None``: mpmath).
        exact_speed: closed-form ``‖P'(t)‖`` (``None``: from the Bezier segments).
        slow: marks the problems whose ODE runs dominate the suite's time.
    """

    name: str
    data: np.ndarray
    build: Callable[[torch.Tensor], torcharc.Curve]
    hard: bool = False
    exact_length: float | None = None
    exact_s: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    exact_speed: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    slow: bool = False

    def curve(self, dtype: torch.dtype = F64) -> torcharc.Curve:
        """The curve in ``dtype`` (float32 curves are the float64 data rounded)."""
        return self.build(torch.as_tensor(self.data, dtype=F64).to(dtype))

    def reference(self) -> Reference:
        return reference(self.name)


def _line() -> Problem:
    a, b = np.array([0.5, -1.0, 2.0]), np.array([3.5, 3.0, -10.0])
    L = float(np.linalg.norm(b - a))
    return Problem("line", np.stack([a, b]), lambda d: Bezier(d), exact_length=L,
                   exact_s=lambda t: L * t, exact_speed=lambda t: np.full_like(t, L))


def _circle() -> Problem:
    r = 1.7
    L = 2 * math.pi * r
    return Problem("circle", np.array([r]), lambda d: Circle(d[0], center=(0.3, -0.2)),
                   exact_length=L, exact_s=lambda t: L * t,
                   exact_speed=lambda t: np.full_like(t, L))


def _arc() -> Problem:
    r, sweep = 0.8, -2.3
    L = r * abs(sweep)
    return Problem("arc", np.array([r, sweep]),
                   lambda d: Arc(d[0], start_angle=0.4, sweep=d[1]),
                   exact_length=L, exact_s=lambda t: L * t,
                   exact_speed=lambda t: np.full_like(t, L))


def _helix() -> Problem:
    r, pitch, turns = 0.6, 0.35, 3.5
    L = turns * math.sqrt((2 * math.pi * r) ** 2 + pitch**2)
    return Problem("helix", np.array([r, pitch, turns]), lambda d: Helix(d[0], d[1], d[2]),
                   exact_length=L, exact_s=lambda t: L * t,
                   exact_speed=lambda t: np.full_like(t, L))


def _polyline() -> Problem:
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.5], [-2.0, 4.5], [-2.0, -7.0], [1e-3, 0.0]])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    m = len(seg)

    def s(t):
        k = np.clip(np.floor(t * m), 0, m - 1).astype(int)
        return cum[k] + (t * m - k) * seg[k]

    def speed(t):
        return m * seg[np.clip(np.floor(t * m), 0, m - 1).astype(int)]

    return Problem("polyline", pts, lambda d: Polyline(d), exact_length=float(cum[-1]),
                   exact_s=s, exact_speed=speed)


def _collinear_bezier() -> Problem:
    # P(t) = x(t)·e with x a cubic Bezier in 0, 1, 1.5, 4 (x' > 0): s(t) = |e|·x(t).
    e = np.array([0.6, -0.8, 1.2])
    x = np.array([0.0, 1.0, 1.5, 4.0])
    norm = float(np.linalg.norm(e))

    def s(t):
        b = np.stack([(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3], -1)
        return norm * (b @ x)

    def speed(t):
        b = np.stack([(1 - t) ** 2, 2 * (1 - t) * t, t**2], -1)
        return norm * 3 * (b @ np.diff(x))

    return Problem("collinear_bezier", x[:, None] * e, lambda d: Bezier(d),
                   exact_length=norm * 4.0, exact_s=s, exact_speed=speed)


def _cusp() -> Problem:
    # ‖P'(t)‖ = 3|1 - 2t| sqrt((1 - 2t)² + 1): zero at t = 1/2.
    return Problem("cusp", np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]]),
                   lambda d: Bezier(d), hard=True)


def cusp_closed_form_s(t: np.ndarray) -> np.ndarray:
    """``s(t)`` of the cusp curve: ``∫ 3|w| sqrt(1 + w²) dt`` with ``w = 1 - 2t``."""
    w = 1 - 2 * t
    half = (2 * math.sqrt(2) - 1) / 2
    g = (2 * math.sqrt(2) - (1 + w**2) ** 1.5) / 2
    return np.where(t <= 0.5, g, 2 * half - g)


def _speed_ratio_300() -> Problem:
    # The cusp curve with P2 moved off by c: ‖P'(1/2)‖ = 0.75 c, a sharp slow turn.
    c = 0.0188
    return Problem("speed_ratio_300", np.array([[0.0, 0.0], [1.0, 1.0], [c, 1.0], [1.0, 0.0]]),
                   lambda d: Bezier(d), hard=True)


def _nearly_straight() -> Problem:
    return Problem("nearly_straight",
                   np.array([[0.0, 0.0], [0.2, 1e-7], [2.6, -1e-7], [3.0, 0.0]]),
                   lambda d: Bezier(d), hard=True)


def _closed_loop() -> Problem:
    rng = np.random.default_rng(SEED + 1)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 7))
    rad = rng.uniform(0.5, 1.5, 7)
    pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], -1)
    return Problem("closed_loop", pts, lambda d: CatmullRom(d, alpha=0.5, closed=True),
                   hard=True)


def _degree7() -> Problem:
    rng = np.random.default_rng(SEED + 2)
    return Problem("bezier_degree7", rng.normal(size=(8, 2)), lambda d: Bezier(d), hard=True)


def _spline50() -> Problem:
    rng = np.random.default_rng(SEED + 3)
    m = 50
    scale = np.exp(rng.uniform(-1.5, 1.5, m))          # segment sizes vary ~20x: speed jumps
    pts = [np.zeros(3)]
    for k in range(m):
        start = pts[-1]
        offs = rng.normal(size=(3, 3)) * scale[k]
        pts.extend([start + offs[0], start + offs[1], start + offs[2]])
    return Problem("spline50_3d", np.stack(pts), lambda d: BezierSpline(d), hard=True,
                   slow=True)


def _waypoints30() -> np.ndarray:
    rng = np.random.default_rng(SEED + 4)
    steps = rng.normal(size=(29, 3)) * np.exp(rng.uniform(-2.0, 1.0, (29, 1)))
    return np.concatenate([np.zeros((1, 3)), np.cumsum(steps, 0)])


def _catmull30(scale: float = 1.0, name: str = "catmull_rom30") -> Problem:
    return Problem(name, _waypoints30() * scale, lambda d: CatmullRom(d, alpha=0.5),
                   hard=True, slow=True)


PROBLEMS: dict[str, Problem] = {p.name: p for p in [
    _line(), _circle(), _arc(), _helix(), _polyline(), _collinear_bezier(),
    _cusp(), _speed_ratio_300(), _nearly_straight(), _closed_loop(), _degree7(), _spline50(),
    _catmull30(), _catmull30(1e-6, "catmull_rom30_x1e-6"), _catmull30(1e6, "catmull_rom30_x1e6"),
]}

EXACT = [n for n, p in PROBLEMS.items() if not p.hard]
HARD = [n for n, p in PROBLEMS.items() if p.hard]
ALL = list(PROBLEMS)


# ---------------------------------------------------------------------------- references
def bezier_points_np(ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
    """De Casteljau on NumPy arrays: ``ctrl`` ``(..., d+1, D)``, ``u`` ``(...)`` -> ``(..., D)``."""
    pts = ctrl
    uu = u[..., None, None]
    while pts.shape[-2] > 1:
        pts = (1 - uu) * pts[..., :-1, :] + uu * pts[..., 1:, :]
    return pts[..., 0, :]


def bezier_speed_np(ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``‖dB/du‖`` of Bezier segments ``(..., d+1, D)`` at local ``u`` ``(...)``."""
    d = ctrl.shape[-2] - 1
    deriv = d * np.diff(ctrl, axis=-2)
    return np.linalg.norm(bezier_points_np(deriv, u), axis=-1)


def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) / 2, w / 2


_GL20, _GL40 = _gauss(20), _gauss(40)


def _gl(ctrl: np.ndarray, a: np.ndarray, b: np.ndarray, rule) -> np.ndarray:
    """``∫_a^b ‖B'(u)‖ du`` per entry; ``ctrl`` ``(M, d+1, D)``, ``a``/``b`` ``(M,)``."""
    x, w = rule
    u = a[:, None] + (b - a)[:, None] * x
    v = bezier_speed_np(ctrl[:, None], u)
    return (v * w).sum(-1) * (b - a)


def _bernstein_to_power(c: list) -> list:
    """Power-basis coefficients (lowest first) of a 1-D Bezier with coefficients ``c``."""
    n = len(c) - 1
    out = [mp.mpf(0)] * (n + 1)
    for i, ci in enumerate(c):
        # C(n,i) u^i (1-u)^(n-i) = Σ_j C(n,i) C(n-i,j) (-1)^j u^(i+j)
        for j in range(n - i + 1):
            out[i + j] += ci * math.comb(n, i) * math.comb(n - i, j) * (-1) ** j
    return out


def _polymul(a: list, b: list) -> list:
    out = [mp.mpf(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


class _SegmentSpeed:
    """``‖dB/du‖`` of one Bezier segment in mpmath, from its power-form derivative."""

    def __init__(self, ctrl: np.ndarray) -> None:
        d = ctrl.shape[0] - 1
        rows = [[mp.mpf(float(x)) for x in col] for col in ctrl.T]           # D lists of d+1
        self.deriv = [_bernstein_to_power([d * (r[i + 1] - r[i]) for i in range(d)])
                      for r in rows]
        sq = [mp.mpf(0)]
        for p in self.deriv:
            pp = _polymul(p, p)
            sq = [(sq[i] if i < len(sq) else 0) + (pp[i] if i < len(pp) else 0)
                  for i in range(max(len(sq), len(pp)))]
        self.sq = sq                                                          # ‖B'‖², power form

    def __call__(self, u):
        acc = mp.mpf(0)
        for c in reversed(self.sq):
            acc = acc * u + c
        return mp.sqrt(max(acc, mp.mpf(0)))

    def critical_points(self) -> list:
        """Real roots in (0, 1) of ``d/du ‖B'‖²`` (cusps, slow and fast points)."""
        dsq = [i * c for i, c in enumerate(self.sq)][1:]
        while dsq and abs(dsq[-1]) <= mp.mpf(10) ** (-25) * max(abs(c) for c in self.sq):
            dsq.pop()
        if len(dsq) < 2:
            return []
        roots = mp.polyroots(list(reversed(dsq)), maxsteps=400, extraprec=200)
        out = []
        for r in roots:
            r = mp.mpc(r)
            if abs(r.imag) < mp.mpf(10) ** -20 and 0 < r.real < 1:
                out.append(r.real)
        return sorted(out)


@dataclass
class Reference:
    """Exact ``L`` and ``s(t)`` for one problem (see the module docstring)."""

    length: float
    s: Callable[[np.ndarray], np.ndarray]
    segments: np.ndarray | None = None
    speed: Callable[[np.ndarray], np.ndarray] | None = None

    def spacing(self, t: torch.Tensor, targets: np.ndarray) -> float:
        """``max |s_ref(t_i) - s*_i| / L``."""
        s = self.s(_np(t))
        return float(np.abs(s - targets).max() / self.length)

    def ripple(self, t: torch.Tensor) -> float:
        """``max |Δs_i / (L/(N-1)) - 1|`` for ``t`` at uniform targets."""
        s = self.s(_np(t))
        step = self.length / (len(s) - 1)
        return float(np.abs(np.diff(s) / step - 1).max())


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().to(F64).cpu().numpy().reshape(-1)


def segments_of(curve) -> np.ndarray:
    """Float64 Bezier control points of every segment ``(m, d+1, D)`` (one curve)."""
    if isinstance(curve, torcharc.PiecewiseBezier):
        seg = curve.segment_control_points()
    else:
        seg = curve.control_points.unsqueeze(-3)
    return seg.detach().to(F64).cpu().numpy()


def piecewise_reference(segments: np.ndarray) -> Reference:
    """mpmath reference for a path of ``m`` Bezier segments on uniform global ``t``."""
    m = segments.shape[0]
    anchor_k, anchor_u, values = [], [], []
    total = mp.mpf(0)
    for k in range(m):
        speed = _SegmentSpeed(segments[k])
        splits = [mp.mpf(0), *speed.critical_points(), mp.mpf(1)]
        # Anchor intervals: the critical-point pieces, bisected (in float64) until the 20- and
        # 40-point rules agree to 1e-9 of the interval, which makes the 40-point rule exact.
        stack = [(float(a), float(b)) for a, b in itertools.pairwise(splits) if b > a]
        done = []
        ctrl = segments[k][None]
        while stack:
            a, b = stack.pop()
            lo, hi = np.array([a]), np.array([b])
            g20, g40 = _gl(ctrl, lo, hi, _GL20)[0], _gl(ctrl, lo, hi, _GL40)[0]
            if abs(g20 - g40) <= 1e-9 * abs(g40) or b - a < 1e-9:
                done.append((a, b))
            else:
                mid = 0.5 * (a + b)
                stack.extend([(a, mid), (mid, b)])
        for a, b in sorted(done):
            anchor_k.append(k)
            anchor_u.append(a)
            values.append(float(total))
            total += mp.quad(speed, [mp.mpf(a), mp.mpf(b)])
    anchor_k, anchor_u, values = np.array(anchor_k), np.array(anchor_u), np.array(values)
    # Sort key: (segment, local u) as one increasing number.
    key = anchor_k * 2.0 + anchor_u
    length = float(total)

    def s(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        shape = t.shape
        t = np.clip(t.reshape(-1), 0.0, 1.0)
        k = np.clip(np.floor(t * m), 0, m - 1).astype(int)
        u = t * m - k
        j = np.searchsorted(key, k * 2.0 + u, side="right") - 1
        out = values[j] + _gl(segments[k], anchor_u[j], u, _GL40)
        out = np.where(t >= 1.0, length, out)
        return out.reshape(shape)

    def speed_t(t: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        k = np.clip(np.floor(t * m), 0, m - 1).astype(int)
        return m * bezier_speed_np(segments[k], t * m - k)

    return Reference(length, s, segments, speed_t)


@functools.cache
def reference(name: str) -> Reference:
    """The reference of problem ``name`` (computed once per process)."""
    p = PROBLEMS[name]
    if p.exact_s is not None:
        return Reference(p.exact_length, p.exact_s, speed=p.exact_speed)
    with mp.workdps(30):
        return piecewise_reference(segments_of(p.curve(F64)))


def reference_for_curve(curve) -> Reference:
    """An mpmath reference for any single (non-batched) Bezier-segment curve."""
    with mp.workdps(30):
        return piecewise_reference(segments_of(curve))


def mp_quad_s(segments: np.ndarray, t: float) -> float:
    """``s(t)`` by one direct ``mpmath.quad`` (slow; used to check :func:`piecewise_reference`)."""
    m = segments.shape[0]
    with mp.workdps(30):
        k = min(int(math.floor(t * m)), m - 1)
        total = mp.mpf(0)
        for j in range(k):
            sp = _SegmentSpeed(segments[j])
            total += mp.quad(sp, [0, *sp.critical_points(), 1])
        sp = _SegmentSpeed(segments[k])
        u = mp.mpf(t) * m - k
        pts = [0, *[c for c in sp.critical_points() if c < u], u]
        total += mp.quad(sp, pts)
        return float(total)


def uniform_targets(length: float, n: int = TARGETS) -> np.ndarray:
    return np.linspace(0.0, 1.0, n) * length


# ---------------------------------------------------------------------------- shared runs
# Runs that several tests assert on are computed once per process. The tensors returned are
# shared: tests must not modify them in place.
INVERSIONS = ("newton", "table", "ode")

#: (problem, method, dtype) runs that take seconds each (default-size tables and ODE solves of
#: the long paths); they carry ``pytest.mark.slow`` and run when ``TORCHARC_SLOW=1``.
SLOW_RUNS = {
    ("spline50_3d", "table", "float64"), ("spline50_3d", "ode", "float64"),
    ("catmull_rom30_x1e-6", "ode", "float64"), ("catmull_rom30_x1e6", "ode", "float64"),
}

RUN_SLOW = os.environ.get("TORCHARC_SLOW") == "1"
SLOW = [pytest.mark.slow,
        pytest.mark.skipif(not RUN_SLOW, reason="slow run; set TORCHARC_SLOW=1 to include it")]


def slow(func):
    """Mark a test as slow: it runs only with ``TORCHARC_SLOW=1``."""
    for mark in SLOW:
        func = mark(func)
    return func

#: Figures measured below the issue's targets: ``(figure, problem, method, dtype) -> reason``.
#: Each is asserted as a strict xfail (it must fail, so a fix is noticed) and is described in
#: the project's failure notes.
_NOTES = "see notes: "
KNOWN_FAILURES: dict[tuple[str, str, str, str], str] = {}


def case_marks(figure: str, name: str, method: str, dtype: str = "float64") -> list:
    marks = list(SLOW) if (name, method, dtype) in SLOW_RUNS else []
    reason = KNOWN_FAILURES.get((figure, name, method, dtype))
    if reason is not None:
        marks.append(pytest.mark.xfail(strict=True, reason=reason))
    return marks


def cases(figure: str, names, methods, dtype: str = "float64") -> list:
    """``pytest.param(name, method)`` for every combination, with slow/xfail marks."""
    return [pytest.param(n, m, id=f"{n}-{m}", marks=case_marks(figure, n, m, dtype))
            for n in names for m in methods]


_DTYPES = {"float64": F64, "float32": F32}


def _cached(func):
    """``functools.cache`` keyed on the bound arguments (defaults filled in)."""
    sig = inspect.signature(func)
    store: dict = {}

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        bound = sig.bind(*args, **kwargs)
        bound.apply_defaults()
        key = tuple(bound.arguments.values())
        if key not in store:
            store[key] = func(*args, **kwargs)
        return store[key]

    return wrapper


@_cached
def curve(name: str, dtype: str = "float64") -> torcharc.Curve:
    return PROBLEMS[name].curve(_DTYPES[dtype])


@_cached
def default_table(name: str, dtype: str = "float64") -> torcharc.ArcLengthTable:
    """The default (integrated, Hermite, ``tol`` by dtype) table of a problem."""
    return torcharc.ArcLengthTable(curve(name, dtype))


@_cached
def inverted(name: str, method: str, dtype: str = "float64") -> torch.Tensor:
    """``t`` at :data:`TARGETS` uniform fractions ``u`` by ``method`` (default options).

    ``method`` is an inversion method, or ``"chord"`` for the engines' table (chord lengths,
    linear interpolation, 200 intervals).
    """
    c = curve(name, dtype)
    u = torch.linspace(0.0, 1.0, TARGETS, dtype=_DTYPES[dtype])
    if method == "chord":
        table = torcharc.ArcLengthTable(c, mode="chord", interpolation="linear")
        return table.t_of_s(u, normalized=True)
    table = default_table(name, dtype) if method == "table" else None
    return torcharc.invert(c, u, method=method, normalized=True, table=table)


def spacing_error(name: str, method: str, dtype: str = "float64") -> float:
    ref = reference(name)
    return ref.spacing(inverted(name, method, dtype), uniform_targets(ref.length))


def ripple(name: str, method: str, dtype: str = "float64") -> float:
    return reference(name).ripple(inverted(name, method, dtype))
