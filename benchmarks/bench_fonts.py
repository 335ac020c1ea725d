"""Speed to reach: every glyph outline of a full font, 64 constant-speed points each.

The font is DejaVu Sans as matplotlib ships it (``mpl-data/fonts/ttf/DejaVuSans.ttf``):
every character of its cmap, 64 to a line, read by ``torcharc.io.glyph_contours`` at one em
= 1.0 in float64 (about 15,100 closed contours, 141k quadratic segments, 3 to 160 a
contour). Reading the font and building the curves are reported on their own; each row
times only the sampling of every contour at 64 points equally spaced in arc length
(``u = k/63``):

- ``ragged table`` / ``ragged newton``: one call, ``sample_constant_speed(batch, 64)`` on
  the ragged batch ``BezierSpline.ragged([ctrl_0, ctrl_1, ...], degree=2, closed=True)``, with the
  default table or Newton method (default accuracy), the best of ``--ragged-repeat`` calls
  (3; the target lines also give the first call's rate), the one-call rows taking turns
  call by call (so that a drift of the machine's speed meets every row alike);
- ``table, ends``: the default table on the same contours with every line's control
  point moved from its midpoint (how ``glyph_contours`` writes a TrueType line) onto its
  start point, the other way outlines write lines: a speed that is zero at that end;
- ``python loop``: ``sample_constant_speed`` on each contour alone, timed on an evenly
  spread subset of ``--loop-contours`` contours and extrapolated to the whole font;
- ``padded``: the contours as one rectangular batch, each padded to the font's largest
  contour with zero-length segments (its first point repeated), the parameter rescaled
  to the contour's own (``t·M/m``) inside the timed region; a subset, extrapolated
  (the work grows as contours × the largest size);
- ``svgpathtools``: ``Path.length``, then ``Path.ilength`` and ``Path.point`` per target, on
  the same quadratic segments (pure Python; a subset, extrapolated).

Columns: wall time and process CPU time (of the run with the best wall time of
``--repeat``) for the whole font (extrapolated rows say so), points per second of each and
the wall rate's ratio to the target of 1 M points/s, the spacing error
``max_k |s(t_k) - u_k·L| / L`` over a sample of ``--check`` contours (``s`` and ``L`` from
``torcharc.arc_length(contour, t, method="quadrature")`` on each contour alone, adaptive
Gauss–Legendre to 1e-13, another code path than the table's), and the peak memory of the
timed call: resident memory above its start (freed memory handed back first with
``malloc_trim``; the peak reset through ``/proc/self/clear_refs`` where Linux allows, else
the growth of the ``getrusage`` maximum). On a machine shared with other work the CPU
time, with ``--threads 1``, is the steadier figure. ``--profile`` adds each method's table
layout (buckets, knots per segment against what the contours need alone) and a cProfile
of the ragged table call.

    python benchmarks/bench_fonts.py --threads 1           # the whole font (minutes)
    python benchmarks/bench_fonts.py --quick               # a subset (under a minute)
    python benchmarks/bench_fonts.py --contours 3000 --profile
    python benchmarks/bench_fonts.py --smoke               # a few contours: the tests' check
"""

from __future__ import annotations

import argparse
import cProfile
import ctypes
import gc
import io
import pstats
import resource
import time
from pathlib import Path

import numpy as np
import torch

import torcharc
from torcharc import methods

N_POINTS = 64
TARGET = 1e6                                # points per second
CHARS_PER_LINE = 64
F64 = torch.float64

QUICK = {"contours": 1000, "loop_contours": 40, "padded_contours": 25, "svg_contours": 40,
         "check": 20}
SMOKE = {"contours": 12, "loop_contours": 3, "padded_contours": 3, "svg_contours": 3,
         "check": 3, "ragged_repeat": 1}


def font_path() -> Path:
    import matplotlib

    return Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"


def font_text(tt) -> str:
    """Every character of the font's cmap (but the line break), in lines of 64."""
    chars = [chr(c) for c in sorted(tt.getBestCmap()) if chr(c) != "\n"]
    return "\n".join("".join(chars[i:i + CHARS_PER_LINE])
                     for i in range(0, len(chars), CHARS_PER_LINE))


def spread(count: int, k: int | None) -> np.ndarray:
    """``k`` indices evenly spread over ``range(count)`` (all of them when ``k`` is None)."""
    if k is None or k >= count:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, max(1, k)).round().astype(np.int64))


# ---------------------------------------------------------------------------- memory
class PeakMemory:
    """Peak resident memory of a block above the memory at its start, in MB.

    Memory freed by earlier rows is handed back to the system first (``malloc_trim``), so
    that a row's allocations show as growth even when an earlier row used more.
    """

    def __enter__(self):
        gc.collect()
        _trim()
        self.reset = _reset_peak()
        self.start_rss = _status("VmRSS")
        self.start_max = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return self

    def __exit__(self, *exc) -> None:
        if self.reset and self.start_rss is not None:
            self.mb = (_status("VmHWM") - self.start_rss) / 1024
        else:                   # only growth past the process's earlier peak is seen
            self.mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self.start_max) / 1024


def _status(field: str) -> int | None:
    """A ``/proc/self/status`` field in kB (None where there is no /proc)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def _trim() -> None:
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):         # not glibc
        pass


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


# ---------------------------------------------------------------------------- the rows
def spacing_error(data, t_rows: dict[int, torch.Tensor]) -> float:
    """``max |s(t_k) - u_k L| / L`` over the given contours, each measured alone."""
    u = torch.linspace(0, 1, N_POINTS, dtype=F64)
    worst = 0.0
    for i, t in t_rows.items():
        c = data[i].curve()
        L = torcharc.arc_length(c, method="quadrature")
        s = torcharc.arc_length(c, t.to(F64), method="quadrature")
        worst = max(worst, float(((s - u * L).abs() / L).max()))
    return worst


class Clock:
    """Wall and process CPU time of a block (the best of several runs is kept by the caller).

    On a machine shared with other work the CPU time is the steadier figure: with one
    thread it is the time the computation itself took."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall = time.perf_counter() - self.wall
        self.cpu = time.process_time() - self.cpu


def _best(runs: list[tuple[Clock, PeakMemory]]) -> tuple[float, float, float]:
    clock, mem = min(runs, key=lambda r: r[0].wall)
    return clock.wall, clock.cpu, mem.mb


def ragged_rows(cases: dict, repeat: int) -> dict:
    """Per case ``name: (curve, method)``: the best of ``repeat`` calls (wall s, cpu s,
    peak MB), ``t``, and the first call's wall time (it also pays for memory first touched
    and caches first filled). The cases take turns, call by call: a machine whose speed
    drifts (a shared virtual machine's can halve for minutes) then slows every row alike,
    where rows timed one after another would each meet a different phase."""
    runs = {name: [] for name in cases}
    out = {}
    for _ in range(repeat):
        for name, (curve, method) in cases.items():
            with PeakMemory() as mem, Clock() as clock:
                out[name] = torcharc.sample_constant_speed(curve, N_POINTS, method=method).t
            runs[name].append((clock, mem))
    return {name: (*_best(r), out[name], r[0][0].wall) for name, r in runs.items()}


def on_end_points(control_points: torch.Tensor) -> torch.Tensor:
    """A closed quadratic contour ``(2m, 2)`` with each line's control point moved from its
    midpoint (how ``glyph_contours`` writes a TrueType line, exactly) onto its start point:
    the other way fonts and SVG files write lines, whose speed is zero at that end."""
    p = control_points.clone()
    start, control = p[0::2], p[1::2]
    end = torch.roll(start, -1, 0)
    line = (control - (start + end) / 2).abs().amax(-1) <= 1e-12 * (1 + start.abs().amax(-1))
    control[line] = start[line]
    return p


class Contour:
    """A closed quadratic contour from its control points (what ``spacing_error`` measures)."""

    def __init__(self, control_points: torch.Tensor) -> None:
        self.control_points = control_points
        self.num_segments = control_points.shape[0] // 2

    def curve(self):
        return torcharc.BezierSpline(self.control_points, degree=2, closed=True)


def loop_row(data, subset: np.ndarray, repeat: int):
    curves = [data[i].curve() for i in subset]
    runs = []
    for _ in range(repeat):
        with PeakMemory() as mem, Clock() as clock:
            ts = [torcharc.sample_constant_speed(c, N_POINTS).t for c in curves]
        runs.append((clock, mem))
    return (*_best(runs), dict(zip(subset.tolist(), ts, strict=True)))


def padded_batch(data, subset: np.ndarray, M: int):
    """The contours as open splines of ``M`` segments: the closing point, then zero-length
    segments (the first point repeated)."""
    rows = []
    for i in subset:
        p = data[i].control_points
        closed = torch.cat([p, p[:1]])
        rows.append(torch.cat([closed, p[:1].expand(2 * M + 1 - closed.shape[0], 2)]))
    m = torch.tensor([data[i].num_segments for i in subset], dtype=F64)
    return torcharc.BezierSpline(torch.stack(rows), degree=2), m


def padded_row(curve, m: torch.Tensor, M: int, repeat: int):
    runs = []
    for _ in range(repeat):
        with PeakMemory() as mem, Clock() as clock:
            out = torcharc.sample_constant_speed(curve, N_POINTS)
            t = (out.t * (M / m).unsqueeze(-1)).clamp(max=1.0)     # the contour's own t
        runs.append((clock, mem))
    return (*_best(runs), t)


def svg_paths(data, subset: np.ndarray):
    from svgpathtools import Path as SvgPath
    from svgpathtools import QuadraticBezier

    paths = []
    for i in subset:
        p = data[i].control_points.numpy()
        z = p[:, 0] + 1j * p[:, 1]
        z = np.append(z, z[0])
        paths.append(SvgPath(*[QuadraticBezier(z[2 * j], z[2 * j + 1], z[2 * j + 2])
                               for j in range(data[i].num_segments)]))
    return paths


def svg_row(data, subset: np.ndarray, repeat: int):
    paths = svg_paths(data, subset)
    u = np.linspace(0, 1, N_POINTS)
    runs = []
    for _ in range(repeat):
        with PeakMemory() as mem, Clock() as clock:
            params, points = [], []
            for path in paths:
                L = path.length()
                T = [path.ilength(x * L) for x in u]
                points.append([path.point(x) for x in T])
                params.append(T)
        runs.append((clock, mem))
    # svgpathtools' T runs over the path by segment length; torcharc's t by segment index.
    ts = {}
    for i, path, T in zip(subset.tolist(), paths, params, strict=True):
        m = len(path)
        ts[i] = torch.tensor([(k + x) / m for k, x in map(path.T2t, T)], dtype=F64)
    return (*_best(runs), ts)


def profile_ragged(curve, method: str, top: int = 25) -> str:
    """cProfile of one ragged call: the functions by cumulative and by own time."""
    profiler = cProfile.Profile()
    profiler.enable()
    torcharc.sample_constant_speed(curve, N_POINTS, method=method)
    profiler.disable()
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out).strip_dirs()
    stats.sort_stats("cumulative").print_stats(top)
    stats.sort_stats("tottime").print_stats(top)
    return out.getvalue()


def table_shape(curve, data, check: np.ndarray, method) -> str:
    """Part tables and knots of a method's table on the ragged batch, and the intervals the
    ``check`` contours need with a table of their own."""
    from torcharc import methods

    config = {"table": methods.Table(), "newton": methods.Newton()}[method]
    table = config.table_for(curve)
    parts = [(rows, part) for (rows, _), part in zip(table.bucket_curves(), table.parts,
                                                     strict=True)]
    knots = sum(p.t.numel() for _, p in parts)
    segments = int(curve.num_segments.sum())
    widest = max(p.size for _, p in parts)
    size = table.size
    own = np.array([config.table_for(data[i].curve()).size for i in check])
    m = np.array([data[i].num_segments for i in check])
    return (f"{method} table: {len(parts)} part tables, {knots:,} knots in all "
            f"({knots / segments:.1f} per segment), widest part {widest} intervals; "
            f"{len(check)} contours alone need {own.sum() / m.sum():.1f} intervals per "
            f"segment (median {np.median(own / m):.1f}), in the batch they get "
            f"{size[torch.as_tensor(check)].sum().item() / m.sum():.1f}")


# ---------------------------------------------------------------------------- main
def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="a subset in under a minute: " + " ".join(
                            f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items()))
    parser.add_argument("--contours", type=int, default=None,
                        help="use this many contours, evenly spread over the font (default all)")
    parser.add_argument("--loop-contours", type=int, default=500)
    parser.add_argument("--padded-contours", type=int, default=300)
    parser.add_argument("--svg-contours", type=int, default=500)
    parser.add_argument("--check", type=int, default=200,
                        help="contours whose spacing error is measured, per row")
    parser.add_argument("--repeat", type=int, default=1,
                        help="calls per row of the loop, padded and svgpathtools rows")
    parser.add_argument("--ragged-repeat", type=int, default=3,
                        help="calls per one-call ragged row (the best is reported)")
    parser.add_argument("--threads", type=int, default=0, help="torch intra-op threads")
    parser.add_argument("--profile", action="store_true",
                        help="print a cProfile of the ragged table call")
    parser.add_argument("--smoke", action="store_true", help="a few contours (the tests' check)")
    known = parser.parse_known_args(argv)[0]
    if known.quick or known.smoke:                 # explicit options still win
        parser.set_defaults(**(SMOKE if known.smoke else QUICK))
    return parser.parse_args(argv)


def main(argv=None) -> list[dict]:
    args = parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    from fontTools.ttLib import TTFont

    start = time.perf_counter()
    with TTFont(font_path(), lazy=True) as tt:
        text = font_text(tt)
        data = torcharc.io.glyph_contours(tt, text, size=1.0, dtype=F64)
    read_s = time.perf_counter() - start
    total = len(data)
    data = [data[i] for i in spread(total, args.contours)]
    B = len(data)
    sizes = np.array([d.num_segments for d in data])
    M = int(sizes.max())
    start = time.perf_counter()
    curve = torcharc.BezierSpline.ragged([d.control_points for d in data], degree=2,
                                         closed=True)
    build_s = time.perf_counter() - start
    chars = len(text) - text.count("\n")
    print(f"font: {font_path().name}, {chars} characters, {total} contours "
          f"(read by glyph_contours in {read_s:.2f} s, not timed below)")
    print(f"batch: {B} contours, {int(sizes.sum()):,} quadratic segments (min "
          f"{sizes.min()}, median {int(np.median(sizes))}, max {M}), "
          f"{len(np.unique(sizes))} distinct sizes; ragged BezierSpline built in "
          f"{build_s:.3f} s; {torch.get_num_threads()} thread(s)")
    print(f"{N_POINTS} points per contour, float64, target {TARGET:,.0f} points/s\n")

    def subset(k):
        return spread(B, k)

    def check_of(rows):
        return rows[spread(len(rows), args.check)]

    results = []

    def report(name, contours, seconds, cpu, mb, ts, note="", data=data):
        full, full_cpu = seconds * B / contours, cpu * B / contours
        rate, rate_cpu = B * N_POINTS / full, B * N_POINTS / full_cpu
        err = spacing_error(data, ts)
        row = {"name": name, "contours": contours, "seconds": full, "cpu_seconds": full_cpu,
               "points_per_s": rate, "points_per_cpu_s": rate_cpu, "vs_target": rate / TARGET,
               "spacing_error": err, "peak_mb": mb, "note": note}
        results.append(row)
        timed = "all" if contours == B else f"{contours}"
        print(f"{name:<15} {timed:>6} {full:>9.2f} {full_cpu:>9.2f} {rate:>11,.0f} "
              f"{rate_cpu:>11,.0f} {rate / TARGET:>8.4f} {err:>9.1e} {mb:>8.1f}  {note}",
              flush=True)

    print(f"{'method':<15} {'timed':>6} {'wall s':>9} {'cpu s':>9} {'points/s':>11} "
          f"{'per cpu-s':>11} {'x target':>8} {'spacing':>9} {'peak MB':>8}")
    check = check_of(np.arange(B))
    # The default table (tol 1e-10) and Newton, then fixed-size tables: as many intervals
    # per contour as points asked for (or half), the sizing for many small curves with a
    # few points each, where a 1e-10 table would hold more knots than points.
    fixed = {f"ragged size={k}": methods.Table(size=k) for k in (N_POINTS, N_POINTS // 2)}
    # The second variant of the target: every line's control point on its start point.
    ends = [Contour(on_end_points(d.control_points)) for d in data]
    lines = sum(int((e.control_points != d.control_points).any(-1).sum())
                for e, d in zip(ends, data, strict=True))
    end_curve = torcharc.BezierSpline.ragged([e.control_points for e in ends], degree=2,
                                             closed=True)
    cases = {"ragged table": (curve, "table"), "ragged newton": (curve, "newton"),
             **{name: (curve, m) for name, m in fixed.items()},
             "table, ends": (end_curve, "table")}
    timed = ragged_rows(cases, args.ragged_repeat)
    first = {name: row[4] for name, row in timed.items()}
    for name, (seconds, cpu, mb, t, _) in timed.items():
        note = f"one call, best of {args.ragged_repeat} (rows in turn)"
        if name == "table, ends":
            note += f"; {lines:,} lines' control points on their start points"
        report(name, B, seconds, cpu, mb, {i: t[i] for i in check.tolist()}, note,
               data=ends if name == "table, ends" else data)
    rows = subset(args.loop_contours)
    seconds, cpu, mb, ts = loop_row(data, rows, args.repeat)
    report("python loop", len(rows), seconds, cpu, mb, {i: ts[i] for i in check_of(rows).tolist()},
           "" if len(rows) == B else "extrapolated from the subset")
    rows = subset(args.padded_contours)
    padded, m = padded_batch(data, rows, M)
    seconds, cpu, mb, t = padded_row(padded, m, M, args.repeat)
    picked = check_of(np.arange(len(rows)))
    report(f"padded to {M}", len(rows), seconds, cpu, mb,
           {int(rows[j]): t[j] for j in picked.tolist()},
           "" if len(rows) == B else "extrapolated; peak MB of the subset")
    try:
        import svgpathtools  # noqa: F401
    except ImportError:
        print("svgpathtools        (not installed: pip install svgpathtools)")
    else:
        rows = subset(args.svg_contours)
        seconds, cpu, mb, ts = svg_row(data, rows, args.repeat)
        report("svgpathtools", len(rows), seconds, cpu, mb,
               {i: ts[i] for i in check_of(rows).tolist()},
               "" if len(rows) == B else "extrapolated from the subset")
    print(f"\nspacing: max over {len(check)} contours (per row, of those it timed), by "
          f"quadrature on each contour alone")
    by_name = {r["name"]: r for r in results}
    for name in ("ragged table", "table, ends"):
        r = by_name[name]
        met = r["points_per_s"] >= TARGET and r["spacing_error"] <= 1e-9
        print(f"target ({name}, default table, best of {args.ragged_repeat} calls): "
              f"{r['points_per_s']:,.0f} points/s (CPU time: {r['points_per_cpu_s']:,.0f}), "
              f"spacing {r['spacing_error']:.1e} (target >= {TARGET:,.0f} points/s at "
              f"<= 1e-9: {'met' if met else 'not met'}); the first call "
              f"{B * N_POINTS / (first[name] * B / r['contours']):,.0f} points/s")
    if args.profile:
        for method in ("table", "newton"):
            print(table_shape(curve, data, check, method))
        print("\n" + profile_ragged(curve, "table"))
    return results


if __name__ == "__main__":
    main()
