"""torcharc beside what a user would pick instead: 1001 constant-speed points on one curve.

Twelve reference curves (a cubic; a degree-7 3-D Bezier; a 50-segment 3-D camera path; a
clamped uniform cubic B-spline; a centripetal Catmull-Rom through 30 waypoints; a cusp; a
near-straight cubic; a circle; a font-like closed quadratic contour; a 40-segment polyline;
the cubic scaled by 1e-6 and by 1e6), each asked for 1001 points equally spaced in arc
length, ``u_k = k/1000``, from a fresh curve object (set-up and length included in the
time), on one thread, in one run:

- torcharc: ``sample_constant_speed(curve, 1001, method=...)`` with the default table,
  ``methods.Table(mode="chord", interpolation="linear", size=200)`` (three.js's own
  algorithm) and Newton;
- the SciPy recipe: ``scipy.integrate.quad`` for each piece's length (``epsrel=1e-10``), then
  ``scipy.optimize.brentq`` per point on ``quad`` from the piece's start (``xtol=1e-14``);
- svgpathtools (2-D curves of lines, quadratic and cubic Beziers and arcs):
  ``Path.length``, then ``Path.ilength`` and ``Path.point`` per point, its absolute
  tolerances (1e-12) scaled by the curve's size (unscaled, the 1e6 curve does not converge);
- splines: ``UnitSpeedAdapter(Monomial(pieces, grid))`` (its ``Bernstein`` curves have no
  derivatives), then the parameter of each distance (its ``_s2t``, what its ``evaluate``
  does) and the curve's point there;
- three.js through node (``benchmarks/_peers_threejs.mjs``; skipped with a message when
  node or the ``three`` package is missing): a ``THREE.Curve`` whose ``getPoint`` evaluates
  the pieces (``ArcCurve`` for the circle), ``getSpacedPoints(1000)`` with
  ``arcLengthDivisions`` 200 (its default) and 20,000; the JIT is warmed first.

For each: median time per curve (of ``--repeat`` runs after one warm-up; wall time, or with
``--clock cpu`` the process's CPU time, steadier on a shared machine), points/s, the
length error ``|L - L_ref| / L_ref`` and the spacing error ``max_k |s_ref(t_k) - u_k L_ref| /
L_ref`` of the parameters ``t_k`` it chose. The reference (``benchmarks/_reference.py``) is
``mpmath.quad`` at 30 digits on each polynomial piece (split at the critical points of the
speed), checked against closed forms by the self-test printed first, and the circle's
closed form; each torcharc curve is checked to be the reference's curve (positions agree to
1e-12). Peers that run in pure Python (SciPy, svgpathtools, splines) answer ``--peer-points``
of the targets (evenly spread; 1001 by default) and their time per curve is set-up +
queries × 1001 / ``--peer-points`` (marked "extrapolated").

Then **many curves, per-curve targets**: 1024 random cubic 3-D Beziers with 1001 sorted
per-curve targets ``(B, N)`` each, the default table built beforehand, 2 threads:
``t = invert(curve, u, normalized=True, table=table)`` and ``curve(t)``, in points/s, and
as a multiple of plain evaluation ``curve(t)`` at per-curve ``t``.

    python benchmarks/peers.py                     # everything (minutes: the pure-Python peers)
    python benchmarks/peers.py --quick             # 3 repeats, 101 points for the slow peers
    python benchmarks/peers.py --curves camera --no-many --profile   # where the time goes
    python benchmarks/peers.py --smoke             # tiny: the test suite's check
    python benchmarks/peers.py --quick --write-docs  # also update docs/performance.md

Peers are optional: ``pip install -e ".[bench]"`` (scipy, mpmath, svgpathtools, splines) and
``npm install --prefix benchmarks`` for three.js.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

import torcharc
from torcharc import methods

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _docs  # noqa: E402
import _reference  # noqa: E402

N = 1001
ONE_CURVE_TARGET_MS = 1.0
CHORD_TARGET = 2.0                                 # × three.js with 200 divisions
MANY_B = 1024
MANY_TARGETS = {"float32": 30e6, "float64": 15e6}
MANY_EVAL_RATIO = 1.5
#: the clock of the one-thread timings (``--clock``): wall time, or this process's CPU time
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
_clock = CLOCKS["wall"]
TORCHARC = {
    "torcharc default table": methods.Table(),
    "torcharc chord/linear 200": methods.Table(mode="chord", interpolation="linear", size=200),
    "torcharc Newton": methods.Newton(),
}


# ---------------------------------------------------------------------------- the curves
@dataclass
class Case:
    """One reference curve: how torcharc makes it, its reference, and its pieces."""

    name: str
    make: Callable[[], torcharc.Curve]
    ref: object                                   # PolyReference or ArcReference
    bezier: list[np.ndarray] | None = None        # Bezier control points per piece
    circle: float | None = None                   # radius, for the circle
    dim: int = 2
    notes: dict = field(default_factory=dict)


def _poly_case(name: str, make, edges, bezier_pieces, dim: int) -> Case:
    pieces = [_reference.bezier_to_power(b) for b in bezier_pieces]
    return Case(name, make, _reference.PolyReference(edges, pieces),
                [np.asarray(b, dtype=np.float64) for b in bezier_pieces], dim=dim)


def _spline_pieces(ctrl: np.ndarray, degree: int) -> list[np.ndarray]:
    m = (len(ctrl) - 1) // degree
    return [ctrl[degree * k:degree * k + degree + 1] for k in range(m)]


def _catmull_rom_pieces(p: np.ndarray, alpha: float) -> list[np.ndarray]:
    """Bezier pieces of an open Catmull-Rom spline (phantom end points), from its formulas."""
    ext = np.concatenate([2 * p[:1] - p[1:2], p, 2 * p[-1:] - p[-2:-1]])
    d = np.linalg.norm(np.diff(ext, axis=0), axis=-1) ** alpha                # knot intervals
    out = []
    for i in range(len(p) - 1):
        p0, p1, p2, p3 = ext[i], ext[i + 1], ext[i + 2], ext[i + 3]
        d0, d1, d2 = d[i], d[i + 1], d[i + 2]
        t1 = d1 * ((p1 - p0) / d0 - (p2 - p0) / (d0 + d1)) + (p2 - p1)
        t2 = (p2 - p1) - d1 * ((p3 - p1) / (d1 + d2) - (p3 - p2) / d2)
        out.append(np.stack([p1, p1 + t1 / 3, p2 - t2 / 3, p2]))
    return out


def _bspline_pieces(ctrl: np.ndarray, degree: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Edges and Bezier pieces of a clamped uniform B-spline, through SciPy's PPoly."""
    from scipy import interpolate

    n = len(ctrl)
    inner = np.linspace(0.0, 1.0, n - degree + 1)
    knots = np.concatenate([[0.0] * degree, inner, [1.0] * degree])
    polys = [interpolate.PPoly.from_spline(interpolate.BSpline(knots, ctrl[:, j], degree))
             for j in range(ctrl.shape[1])]
    x = polys[0].x
    keep = [i for i in range(len(x) - 1) if x[i + 1] > x[i]]
    edges = np.asarray([x[i] for i in keep] + [x[keep[-1] + 1]])
    pieces = []
    for i in keep:
        h = x[i + 1] - x[i]
        # PPoly: c[m, i] (x - x_i)^(k - m), highest power first; local x = (t - x_i) / h.
        coef = np.stack([[pp.c[degree - k, i] * h ** k for pp in polys]
                         for k in range(degree + 1)])
        pieces.append(_reference.power_to_bezier(coef))
    return edges, pieces


def cases() -> list[Case]:
    """The twelve reference curves (float64 data, fixed seeds)."""
    F64 = torch.float64
    rng = np.random.default_rng(11)
    out = []

    cubic = np.array([[0.0, 0.0], [1.0, 2.5], [3.0, -1.5], [4.0, 1.0]])
    for name, scale in (("cubic", 1.0), ("tiny (cubic × 1e-6)", 1e-6),
                        ("huge (cubic × 1e6)", 1e6)):
        c = cubic * scale
        ct = torch.tensor(c, dtype=F64)
        out.append(_poly_case(name, lambda ct=ct: torcharc.Bezier(ct), [0.0, 1.0], [c], 2))

    c7 = rng.normal(size=(8, 3))
    ct = torch.tensor(c7, dtype=F64)
    out.append(_poly_case("degree 7 (3-D)", lambda ct=ct: torcharc.Bezier(ct), [0.0, 1.0],
                          [c7], 3))

    # camera path: a smooth random walk through 51 waypoints, tangents by central differences
    steps = rng.normal(size=(50, 3)) * 0.4 + np.array([1.0, 0.3, 0.1])
    way = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    tang = np.gradient(way, axis=0)
    ctrl = [way[0]]
    for k in range(50):
        ctrl += [way[k] + tang[k] / 3, way[k + 1] - tang[k + 1] / 3, way[k + 1]]
    ctrl = np.asarray(ctrl)
    ct = torch.tensor(ctrl, dtype=F64)
    out.append(_poly_case("camera path (50 cubic segments, 3-D)",
                          lambda ct=ct: torcharc.BezierSpline(ct, degree=3),
                          np.linspace(0, 1, 51), _spline_pieces(ctrl, 3), 3))

    pts = np.cumsum(rng.normal(size=(12, 2)), axis=0)
    edges, pieces = _bspline_pieces(pts, 3)
    ct = torch.tensor(pts, dtype=F64)
    out.append(_poly_case("uniform B-spline (cubic, 12 points)",
                          lambda ct=ct: torcharc.BSpline(ct, degree=3), edges, pieces, 2))

    way = np.cumsum(rng.normal(size=(30, 2)) * np.array([1.0, 0.6]) + np.array([0.5, 0.0]),
                    axis=0)
    ct = torch.tensor(way, dtype=F64)
    out.append(_poly_case("Catmull-Rom (centripetal, 30 waypoints)",
                          lambda ct=ct: torcharc.CatmullRom(ct, alpha=0.5),
                          np.linspace(0, 1, 30), _catmull_rom_pieces(way, 0.5), 2))

    cusp = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    ct = torch.tensor(cusp, dtype=F64)
    out.append(_poly_case("cusp", lambda ct=ct: torcharc.Bezier(ct), [0.0, 1.0], [cusp], 2))

    flat = np.array([[0.0, 0.0], [0.05, 1e-5], [2.0, -1e-5], [3.0, 0.0]])
    ct = torch.tensor(flat, dtype=F64)
    out.append(_poly_case("near-straight", lambda ct=ct: torcharc.Bezier(ct), [0.0, 1.0],
                          [flat], 2))

    out.append(Case("circle (analytic)", lambda: torcharc.Circle(torch.tensor(1.5, dtype=F64),
                                                     torch.zeros(2, dtype=F64)),
                    _reference.ArcReference(1.5), circle=1.5))

    theta = np.linspace(0, 2 * np.pi, 25)
    r = 1.0 + 0.3 * np.cos(3 * theta) + 0.1 * np.sin(5 * theta)
    r[1::2] *= 1.08                                       # off-curve points outside
    blob = np.stack([r * np.cos(theta), r * np.sin(theta)], axis=-1)
    blob[-1] = blob[0]
    ct = torch.tensor(blob, dtype=F64)
    out.append(_poly_case("closed quadratic contour (12 segments)",
                          lambda ct=ct: torcharc.BezierSpline(ct, degree=2),
                          np.linspace(0, 1, 13), _spline_pieces(blob, 2), 2))

    walk = np.cumsum(rng.normal(size=(41, 2)), axis=0)
    ct = torch.tensor(walk, dtype=F64)
    out.append(_poly_case("polyline (40 segments)", lambda ct=ct: torcharc.Polyline(ct),
                          np.linspace(0, 1, 41), _spline_pieces(walk, 1), 2))
    order = ["cubic", "degree 7", "camera", "uniform B", "Catmull", "cusp", "near", "circle",
             "closed quad", "polyline", "tiny", "huge"]
    return sorted(out, key=lambda c: next(i for i, k in enumerate(order)
                                          if c.name.startswith(k)))


def check_case(case: Case) -> float:
    """Largest ``|P_torcharc(t) - P_ref(t)|`` over the curve's size, at 257 parameters."""
    t = np.linspace(0.0, 1.0, 257)
    with torch.no_grad():
        got = case.make()(torch.tensor(t, dtype=torch.float64)).numpy()
    want = case.ref.positions(t)
    size = max(np.abs(want).max(), np.ptp(want, axis=0).max())
    return float(np.abs(got - want).max() / size)


# ---------------------------------------------------------------------------- measuring
@dataclass
class Result:
    method: str
    curve: str
    ms: float | None = None
    length_error: float | None = None
    spacing_error: float | None = None
    note: str = ""


def _errors(case: Case, t: np.ndarray, u: np.ndarray, length: float) -> tuple[float, float]:
    L = case.ref.length
    s = case.ref.s(np.asarray(t, dtype=np.float64))
    return abs(length - L) / L, float(np.abs(s - u * L).max() / L)


def _median_time(fn, repeat: int, clock=None) -> float:
    clock = clock or _clock
    fn()
    times = []
    for _ in range(repeat):
        start = clock()
        fn()
        times.append(clock() - start)
    return statistics.median(times)


def run_torcharc(case: Case, name: str, config, repeat: int) -> Result:
    def once():
        return torcharc.sample_constant_speed(case.make(), N, method=config)

    with torch.no_grad():
        sec = _median_time(once, repeat)
        curve = case.make()
        t = once().t.numpy()
        length = float(config.total_length(curve, config.table_for(curve)))
    u = np.linspace(0.0, 1.0, N)
    le, se = _errors(case, t, u, length)
    return Result(name, case.name, 1e3 * sec, le, se)


def _subset(points: int) -> np.ndarray:
    return np.unique(np.linspace(0, N - 1, points).round().astype(int))


def _extrapolated(setup_s: float, query_s: float, queried: int) -> tuple[float, str]:
    ms = 1e3 * (setup_s + query_s * N / queried)
    return ms, "" if queried == N else f"extrapolated from {queried} points"


def run_scipy(case: Case, points: int, repeat: int) -> Result:
    from scipy import integrate, optimize

    edges = case.ref.edges
    u = np.linspace(0.0, 1.0, N)[_subset(points)]

    def setup():
        speed = case.ref.speed
        lengths = [integrate.quad(speed, a, b, epsabs=0.0, epsrel=1e-10, limit=200)[0]
                   for a, b in zip(edges[:-1], edges[1:], strict=True)]
        return speed, np.concatenate([[0.0], np.cumsum(lengths)])

    def queries(speed, cum):
        L = cum[-1]
        ts = []
        for target in u * L:
            p = min(int(np.searchsorted(cum, target, side="right")) - 1, len(edges) - 2)
            a, b, rest = edges[p], edges[p + 1], target - cum[p]

            def f(x, a=a, rest=rest):
                return integrate.quad(speed, a, x, epsabs=0.0, epsrel=1e-10, limit=200)[0] - rest

            fa, fb = -rest, f(b)
            if fb <= 0:
                ts.append(b)
            elif fa >= 0:
                ts.append(a)
            else:
                ts.append(optimize.brentq(f, a, b, xtol=1e-14))
        return np.asarray(ts)

    setup_s = _median_time(setup, repeat)
    speed, cum = setup()
    start = _clock()
    t = queries(speed, cum)
    query_s = _clock() - start
    ms, note = _extrapolated(setup_s, query_s, len(u))
    le, se = _errors(case, t, u, cum[-1])
    return Result("SciPy quad + brentq", case.name, ms, le, se, note)


def _svg_segments(case: Case):
    import svgpathtools as spt

    if case.circle is not None:
        r = case.circle
        return [spt.Arc(complex(r, 0), complex(r, r), 0, False, True, complex(-r, 0)),
                spt.Arc(complex(-r, 0), complex(r, r), 0, False, True, complex(r, 0))]
    if case.dim != 2 or max(len(b) for b in case.bezier) > 4:
        return None
    kinds = {2: spt.Line, 3: spt.QuadraticBezier, 4: spt.CubicBezier}
    return [kinds[len(b)](*[complex(*p) for p in b]) for b in case.bezier]


def run_svgpathtools(case: Case, points: int, repeat: int) -> Result:
    import svgpathtools as spt

    segments = _svg_segments(case)
    if segments is None:
        return Result("svgpathtools", case.name, note="not supported (3-D or degree > 3)")
    u = np.linspace(0.0, 1.0, N)[_subset(points)]

    # svgpathtools' tolerances are absolute (1e-12): scaled here to the drawing's size, the
    # sum of its control polygons' sides (with the defaults, the 1e6 curve never converges)
    size = sum(float(np.linalg.norm(np.diff(b, axis=0), axis=-1).sum())
               for b in case.bezier) if case.bezier else 2 * np.pi * case.circle
    tol = 1e-12 * size

    def setup():
        path = spt.Path(*segments)
        return path, path.length(error=tol)

    setup_s = _median_time(setup, repeat)
    path, L = setup()
    start = _clock()
    Ts, failed = [], 0
    for target in u * L:
        try:
            T = path.ilength(min(target, L), s_tol=tol, error=tol)
        except Exception:                       # it raises a bare Exception
            failed += 1
            T = float(target / L)
        path.point(T)
        Ts.append(T)
    query_s = _clock() - start
    # the path's T -> (segment, local t) -> this curve's global t
    t = []
    for T in Ts:
        k, tk = path.T2t(T)
        if case.circle is not None:
            t.append(0.5 * (k + tk))
        else:
            t.append(case.ref.edges[k] + tk * (case.ref.edges[k + 1] - case.ref.edges[k]))
    ms, note = _extrapolated(setup_s, query_s, len(u))
    if failed:
        note = f"{note}; {failed} point(s) raised (no convergence)".lstrip("; ")
    le, se = _errors(case, np.asarray(t), u, L)
    return Result("svgpathtools", case.name, ms, le, se, note)


def run_splines(case: Case, points: int, repeat: int) -> Result:
    import splines

    if case.bezier is None:
        return Result("splines UnitSpeedAdapter", case.name, note="no circle in splines")
    grid = [float(e) for e in case.ref.edges]
    u = np.linspace(0.0, 1.0, N)[_subset(points)]

    def setup():
        curve = splines.Monomial([c[::-1] for c in case.ref.coef], grid=grid)
        return curve, splines.UnitSpeedAdapter(curve)

    setup_s = _median_time(setup, repeat)
    curve, adapter = setup()
    L = adapter.grid[-1]
    start = _clock()
    t, failed = [], 0
    for target in u * L:
        try:
            tk = adapter._s2t(min(float(target), L))
        except ValueError:
            # its bisection needs a sign change on the piece: a target that rounds past the
            # piece's integrated length has none; take the piece's end, as a user would
            failed += 1
            idx = int(np.searchsorted(adapter.grid, target, side="right")) - 1
            tk = grid[min(idx + 1, len(grid) - 1)]
        curve.evaluate(tk)
        t.append(tk)
    query_s = _clock() - start
    ms, note = _extrapolated(setup_s, query_s, len(u))
    if failed:
        note = f"{note}; {failed} point(s) raised (bisect found no sign change)".lstrip("; ")
    le, se = _errors(case, np.asarray(t), u, L)
    return Result("splines UnitSpeedAdapter", case.name, ms, le, se, note)


def threejs_missing() -> str | None:
    """Why the three.js rows cannot run here (node or the ``three`` package missing), or
    ``None``."""
    if shutil.which("node") is None:
        return "three.js skipped: node not found"
    if not (HERE / "node_modules" / "three").is_dir():
        return "three.js skipped: run `npm install --prefix benchmarks` (package three)"
    return None


def run_threejs(all_cases: list[Case], repeat: int,
                clock_name: str = "wall") -> tuple[list[Result], str]:
    """three.js rows through node, or ([], why not)."""
    why = threejs_missing()
    if why is not None:
        return [], why
    node = shutil.which("node")
    specs = []
    for case in all_cases:
        if case.circle is not None:
            specs.append({"name": case.name, "circle": case.circle})
        else:
            specs.append({"name": case.name, "dim": case.dim,
                          "edges": case.ref.edges.tolist(), "coef": case.ref.coef.tolist()})
    payload = json.dumps({"curves": specs, "n": N, "divisions": [200, 20000],
                          "repeat": repeat, "clock": clock_name})
    res = subprocess.run([node, str(HERE / "_peers_threejs.mjs")], input=payload,
                         capture_output=True, text=True, check=False, cwd=HERE)
    if res.returncode != 0:
        return [], f"three.js failed: {res.stderr.strip()[-400:]}"
    out = json.loads(res.stdout)
    by_name = {c.name: c for c in all_cases}
    u = np.linspace(0.0, 1.0, N)
    results = []
    for row in out["results"]:
        case = by_name[row["name"]]
        le, se = _errors(case, np.asarray(row["t"]), u, row["length"])
        results.append(Result(f"three.js {row['divisions']} divisions", case.name, row["ms"],
                              le, se))
    return results, f"three.js {out['version']} on node {out['node']}"


# ---------------------------------------------------------------------------- many curves
def _many_row(dtype_name: str, B: int, repeat: int) -> dict:
    dtype = getattr(torch, dtype_name)
    g = torch.Generator().manual_seed(5)
    curve = torcharc.Bezier(torch.randn(B, 4, 3, generator=g, dtype=dtype))
    u = torch.rand(B, N, generator=g, dtype=dtype).sort(-1).values
    u[:, 0], u[:, -1] = 0, 1
    t_plain = torch.rand(B, N, generator=g, dtype=dtype).sort(-1).values
    table = methods.Table().build(curve)

    def lookup_eval():
        t = torcharc.invert(curve, u, normalized=True, table=table)
        return curve(t), t

    both = _median_time(lookup_eval, repeat, time.perf_counter)      # wall: 2 threads
    plain = _median_time(lambda: curve(t_plain), repeat, time.perf_counter)
    _, t = lookup_eval()
    c64 = torcharc.Bezier(curve.control_points.double())
    s = torcharc.arc_length(c64, t.double(), method="quadrature")
    L = torcharc.arc_length(c64, method="quadrature").unsqueeze(-1)
    err = float(((s - u.double() * L).abs() / L).max())
    return {"dtype": dtype_name, "B": B, "ms": 1e3 * both, "plain_ms": 1e3 * plain,
            "rate": B * N / both, "ratio": both / plain, "spacing": err}


@torch.no_grad()
def many_curves(B: int, repeat: int, threads: int = 2) -> list[dict]:
    """The many-curves rows, float32 and float64, on ``threads`` threads."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return [_many_row(name, B, repeat) for name in ("float32", "float64")]
    finally:
        torch.set_num_threads(previous)


def profile_torcharc(case: Case, config, rows: int = 15) -> str:
    """cProfile of ``sample_constant_speed`` on one fresh curve (by internal time)."""
    import cProfile
    import io
    import pstats

    with torch.no_grad():
        torcharc.sample_constant_speed(case.make(), N, method=config)
        prof = cProfile.Profile()
        prof.enable()
        torcharc.sample_constant_speed(case.make(), N, method=config)
        prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(rows)
    return f"cProfile, {config} on {case.name}:\n" + out.getvalue()


# ---------------------------------------------------------------------------- output
def _fmt_ms(ms: float | None) -> str:
    if ms is None:
        return "—"
    return f"{ms:.3g}" if ms < 100 else f"{ms:,.0f}"


def _fmt_e(x: float | None) -> str:
    return "—" if x is None else f"{x:.1e}"


def format_tables(results: list[Result], names: list[str], self_test: dict,
                  threejs_note: str, many: list[dict], clock_name: str = "wall") -> list[str]:
    methods_order = list(dict.fromkeys(r.method for r in results))
    lines = [f"One curve, 1001 points, one thread, {clock_name} time:", "",
             "| method | per curve, median (min–max) | points/s (median) | length error "
             "(worst) | spacing error (min–max) | curves |", "|---|---|---|---|---|---|"]
    for m in methods_order:
        rs = [r for r in results if r.method == m and r.ms is not None]
        if not rs:
            continue
        ms = [r.ms for r in rs]
        sp = [r.spacing_error for r in rs]
        ext = " ¹" if any(r.note.startswith("extrapolated") for r in rs) else ""
        lines.append(f"| {m} | {_fmt_ms(statistics.median(ms))} ms ({_fmt_ms(min(ms))}–"
                     f"{_fmt_ms(max(ms))}){ext} | {N / (1e-3 * statistics.median(ms)):,.0f} | "
                     f"{_fmt_e(max(r.length_error for r in rs))} | {_fmt_e(min(sp))}–"
                     f"{_fmt_e(max(sp))} | {len(rs)} of {len(names)} |")
    subset = sorted({r.note.split(";")[0] for r in results if r.note.startswith("extrapolated")})
    lines += ["", "¹ set-up timed in full, the queries on a subset of the 1001 targets "
              f"({', '.join(subset) or 'none'}) and scaled to 1001.", ""]
    raised = [f"{r.method} on {r.curve}: {r.note.split('; ')[-1]}" for r in results
              if "raised" in r.note]
    if raised:
        lines += ["Failures of the peers (such a point is then taken at a fallback: its piece's "
                  "end for splines, T = s/L for svgpathtools): "
                  + "; ".join(raised) + ".", ""]
    # targets
    default = {r.curve: r.ms for r in results if r.method == "torcharc default table"}
    chord = {r.curve: r.ms for r in results if r.method == "torcharc chord/linear 200"}
    three = {r.curve: r.ms for r in results if r.method == "three.js 200 divisions"}
    lines.append("Targets:")
    lines.append("")
    if default:
        med = statistics.median(default.values())
        lines.append(f"- one curve, default table, 1001 points, set-up included: median "
                     f"{med:.3g} ms over the curves (target ≤ {ONE_CURVE_TARGET_MS:g} ms: "
                     f"{'ok' if med <= ONE_CURVE_TARGET_MS else 'not reached'}); worst "
                     f"{max(default.values()):.3g} ms ({max(default, key=default.get)})")
    if chord and three:
        ratios = {k: chord[k] / three[k] for k in chord if k in three}
        med = statistics.median(ratios.values())
        worst = max(ratios, key=ratios.get)
        lines.append(f"- chord/linear table against three.js (200 divisions): median ×{med:.2g},"
                     f" worst ×{ratios[worst]:.2g} ({worst}) (target ≤ ×{CHORD_TARGET:g}: "
                     f"{'ok' if ratios[worst] <= CHORD_TARGET else 'not reached'})")
    elif chord:
        lines.append(f"- chord/linear table against three.js: not measured ({threejs_note})")
    # details
    lines += ["", "Time per curve (ms):", "",
              "| curve | " + " | ".join(methods_order) + " |",
              "|---|" + "---|" * len(methods_order)]
    cell = {(r.method, r.curve): r for r in results}
    for name in names:
        row = [_fmt_ms(cell[(m, name)].ms) if (m, name) in cell else "—"
               for m in methods_order]
        lines.append(f"| {name} | " + " | ".join(row) + " |")
    lines += ["", "Spacing error max_k |s(t_k) − u_k L| / L:", "",
              "| curve | " + " | ".join(methods_order) + " |",
              "|---|" + "---|" * len(methods_order)]
    for name in names:
        row = [_fmt_e(cell[(m, name)].spacing_error) if (m, name) in cell else "—"
               for m in methods_order]
        lines.append(f"| {name} | " + " | ".join(row) + " |")
    if many:
        lines += ["", f"Many curves, per-curve targets ({many[0]['B']} random cubic 3-D "
                  f"Beziers × {N} sorted targets each, default table prebuilt, 2 threads, "
                  "wall time):",
                  "",
                  "| dtype | lookup + evaluation | points/s | target | × plain evaluation "
                  f"(target ≤ ×{MANY_EVAL_RATIO:g}) | spacing error |",
                  "|---|---|---|---|---|---|"]
        for r in many:
            goal = MANY_TARGETS[r["dtype"]]
            lines.append(f"| {r['dtype']} | {r['ms']:.1f} ms | {r['rate'] / 1e6:.1f} M | "
                         f"≥ {goal / 1e6:g} M {'✓' if r['rate'] >= goal else '✗'} | "
                         f"×{r['ratio']:.2f} "
                         f"{'✓' if r['ratio'] <= MANY_EVAL_RATIO else '✗'} | "
                         f"{r['spacing']:.1e} |")
    lines += ["", "Reference self-test (error against closed forms, relative to L): "
              + ", ".join(f"{k} {v:.1e}" for k, v in self_test.items()) + f". {threejs_note}."]
    return lines


def main(argv=None) -> list[Result]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                   help="one-thread timings in wall time or in the process's CPU time (the "
                        "steadier figure on a machine shared with other work)")
    p.add_argument("--peer-points", type=int, default=N,
                   help="targets the pure-Python peers answer (time scaled to 1001)")
    p.add_argument("--curves", nargs="*", help="only curves whose name starts so")
    p.add_argument("--many", type=int, default=MANY_B, help="curves of the many-curves row")
    p.add_argument("--no-many", action="store_true")
    p.add_argument("--profile", action="store_true",
                   help="print a cProfile of the default table on the slowest curve")
    p.add_argument("--quick", action="store_true", help="3 repeats, 101 points for slow peers")
    p.add_argument("--smoke", action="store_true", help="tiny: two curves, 1 repeat (tests)")
    p.add_argument("--write-docs", action="store_true",
                   help="write the tables into docs/performance.md between its markers")
    args = p.parse_args(argv)
    global _clock
    _clock = CLOCKS[args.clock]
    if args.quick:
        args.repeat, args.peer_points = 3, 101
    if args.smoke:
        args.repeat, args.peer_points, args.many = 1, 5, 8
        args.curves = args.curves or ["cubic", "circle"]
    torch.set_num_threads(1)
    self_test = _reference.self_test()
    worst = max(self_test.values())
    print("reference self-test against closed forms: "
          + ", ".join(f"{k} {v:.1e}" for k, v in self_test.items()), flush=True)
    if worst > 1e-14:
        raise SystemExit(f"reference self-test failed: error {worst:.1e} > 1e-14")
    all_cases = cases()
    if args.curves:
        all_cases = [c for c in all_cases if any(c.name.startswith(k) for k in args.curves)]
    for case in all_cases:
        err = check_case(case)
        if err > 1e-12:
            raise SystemExit(f"{case.name}: torcharc's curve is not the reference's "
                             f"(positions differ by {err:.1e} of its size)")
    results = []
    peers = [("scipy", run_scipy), ("svgpathtools", run_svgpathtools),
             ("splines", run_splines)]
    missing = []
    for module, _ in peers:
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    for module in missing:
        print(f"{module} skipped: not installed (pip install -e '.[bench]')")
    if args.write_docs:
        # The section's targets compare with the peers: written without one, it would
        # drop that comparison from the docs.
        absent = [f"{m}: pip install -e '.[bench]'" for m in missing]
        absent += [why for why in [threejs_missing()] if why is not None]
        if absent:
            raise SystemExit("--write-docs needs every peer; missing: " + "; ".join(absent))
    for case in all_cases:
        for name, config in TORCHARC.items():
            results.append(run_torcharc(case, name, config, args.repeat))
        for module, fn in peers:
            if module not in missing:
                results.append(fn(case, args.peer_points, args.repeat))
        done = [r for r in results if r.curve == case.name and r.ms is not None]
        print(f"{case.name}: " + ", ".join(f"{r.method} {r.ms:.3g} ms" for r in done),
              flush=True)
        for r in done:
            if "raised" in r.note:
                print(f"  {r.method}: {r.note}")
    three, note = run_threejs(all_cases, args.repeat, args.clock)
    print(note, flush=True)
    results += three
    many = [] if args.no_many else many_curves(args.many, args.repeat)
    lines = format_tables(results, [c.name for c in all_cases], self_test, note, many,
                          args.clock)
    print()
    print("\n".join(lines))
    if args.profile:
        default = [r for r in results if r.method == "torcharc default table"]
        slowest = max(default, key=lambda r: r.ms).curve
        case = next(c for c in all_cases if c.name == slowest)
        print("\n" + profile_torcharc(case, TORCHARC["torcharc default table"]))
    if args.write_docs:
        command = "python benchmarks/peers.py " + " ".join(argv or sys.argv[1:])
        _docs.write_section("peers", lines, command.replace(" --write-docs", ""),
                            threads="1 (many curves: 2)")
    return results


if __name__ == "__main__":
    main()
