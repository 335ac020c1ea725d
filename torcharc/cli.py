"""The ``torcharc`` command line tool (also ``python -m torcharc``).

Each subcommand is one `_Command` in `_COMMANDS`: a name, a one-line help, a
function that adds its arguments to its parser and a function that runs it and returns the
exit status. Adding a subcommand is adding one entry.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from . import __version__
from .arclength import ArcLengthTable, arc_length
from .curves import BezierSpline, BSpline, CatmullRom, Curve, Polyline
from .curves.bezier import Bezier
from .motion import animation as _anim
from .motion import export as _export
from .motion import profiles as _profiles
from .reparam import sample_constant_speed

Tensor = torch.Tensor

# The demo's waypoints: two close together on the left, one far to the right. With uniform
# parameter spacing each of the two segments gets half of t although the first is short.
DEMO_WAYPOINTS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.5, 0.2), (10.0, 0.0))


@dataclass(frozen=True)
class _Command:
    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


# ---------------------------------------------------------------------------------- demo
def segment_lengths(curve: Curve, intervals: int = 256) -> Tensor:
    """Length of every piece of ``curve``, integrating its speed by composite Gauss-Legendre.

    Each piece between consecutive [`Curve.breakpoints`][torcharc.Curve.breakpoints] is split into
    ``intervals`` equal sub-intervals with a 4-point Gauss-Legendre rule on each (error ``O(h^8)``
    for a smooth speed). No node falls on a breakpoint, so pieces that meet with a corner, where the
    speed jumps, are measured correctly. (The arc-length module of torcharc is the general
    tool; this is the demo's self-contained, float64-friendly reference.)

    Args:
        curve: any curve.
        intervals: sub-intervals per piece, ``>= 1``.

    Returns:
        the length of each piece.

    Raises:
        TypeError: ``intervals`` is not an int.
        ValueError: ``intervals`` is smaller than 1.

    Shape:
        - returns: ``(*batch, K)`` for ``K`` pieces (``K + 1`` breakpoints).
    """
    if isinstance(intervals, bool) or not isinstance(intervals, int):
        raise TypeError(f"intervals must be an int, got {type(intervals).__name__}")
    if intervals < 1:
        raise ValueError(f"intervals must be >= 1, got {intervals}")
    knots = curve.breakpoints
    like = {"dtype": knots.dtype, "device": knots.device}
    nodes, weights = (torch.tensor(x, **like) for x in np.polynomial.legendre.leggauss(4))
    a = knots[:-1, None] + torch.diff(knots)[:, None] * (
        torch.arange(intervals, **like) / intervals)                         # (K, M) left ends
    h = (torch.diff(knots) / intervals)[:, None, None]                        # (K, 1, 1)
    grid = a[..., None] + h * (nodes + 1.0) / 2.0                             # (K, M, 4)
    speed = curve.speed(grid.reshape(-1)).unflatten(-1, grid.shape)          # (*batch, K, M, 4)
    return (speed * (weights * h / 2.0)).sum((-1, -2))


def _frames_per_segment(t: Tensor, knots: Tensor) -> list[int]:
    """How many of the parameters ``t`` ``(F,)`` fall on each piece (a joint: the later)."""
    index = torch.bucketize(t, knots[1:-1], right=True)
    return torch.bincount(index, minlength=len(knots) - 1).tolist()


def _fmt_point(point: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:g}" for x in point) + ")"


def _configure_demo(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--intervals", type=int, default=256, metavar="M",
        help="quadrature sub-intervals per segment for the lengths (default %(default)s)")
    parser.add_argument(
        "--frames", type=int, default=100, metavar="F",
        help="frames of the example animation, counted per segment (default %(default)s)")
    parser.add_argument(
        "--out", type=Path, default=Path("torcharc-demo"), metavar="DIR",
        help="folder for the pictures: sampling.png (constant t beside constant speed), "
             "speed.png (speed over time) and glide.gif (default %(default)s)")
    parser.add_argument("--no-images", action="store_true",
                        help="print the numbers only, write no pictures")
    parser.add_argument("--method", choices=("table", "newton", "ode"), default="table",
                        help="inversion method of the constant-speed motion (default "
                             "%(default)s)")
    parser.add_argument("--gif-frames", type=int, default=40, metavar="N",
                        help="frames of glide.gif (default %(default)s)")


def _run_demo(args: argparse.Namespace) -> int:
    if args.intervals < 1:
        print(f"torcharc demo: --intervals must be >= 1, got {args.intervals}",
              file=sys.stderr)
        return 2
    if args.frames < 2:
        print(f"torcharc demo: --frames must be >= 2, got {args.frames}", file=sys.stderr)
        return 2
    if args.gif_frames < 2:
        print(f"torcharc demo: --gif-frames must be >= 2, got {args.gif_frames}",
              file=sys.stderr)
        return 2
    waypoints = torch.tensor(DEMO_WAYPOINTS, dtype=torch.float64)
    curve = CatmullRom(waypoints, alpha=0.0)

    knots = curve.breakpoints                                    # (m + 1,)
    ends = curve(knots)                                          # (m + 1, 2)
    # Lengths by dense quadrature of the speed in float64; torcharc.arc_length, the
    # arc-length module, will replace this.
    lengths = segment_lengths(curve, args.intervals)             # (m,)
    total = lengths.sum()
    t_share = torch.diff(knots)
    s_share = lengths / total

    # Speed at constant t, on a fine uniform grid of the parameter.
    t = torch.linspace(0.0, 1.0, 10_001, dtype=torch.float64)
    speed = curve.speed(t)
    i_min, i_max = int(speed.argmin()), int(speed.argmax())
    v_min, v_max = float(speed[i_min]), float(speed[i_max])
    ratio = v_max / v_min if v_min > 0 else float("inf")

    # Frames of an animation that fall on each segment: stepping t, and moving at constant
    # speed (frames equally spaced in arc length). A joint counts for the later segment.
    t_const_t = torch.linspace(0.0, 1.0, args.frames, dtype=torch.float64)
    t_const_s = sample_constant_speed(curve, args.frames).t

    points = ", ".join(_fmt_point(p) for p in DEMO_WAYPOINTS)
    print(f"torcharc demo: uniform Catmull-Rom spline (alpha = 0) through {points}")
    print()
    starts = [_fmt_point(p) for p in ends[:-1].tolist()]
    stops = [_fmt_point(p) for p in ends[1:].tolist()]
    w = max(len(x) for x in starts + stops) + 2
    chords = torch.linalg.vector_norm(torch.diff(ends, dim=-2), dim=-1)
    print(f"{'segment':>7}  {'from':<{w}}{'to':<{w}}{'chord':>8}{'length':>9}  "
          f"{'share of t':>10}  {'share of length':>15}")
    for k in range(len(lengths)):
        print(f"{k + 1:>7}  {starts[k]:<{w}}{stops[k]:<{w}}{float(chords[k]):>8.4f}"
              f"{float(lengths[k]):>9.4f}  {float(t_share[k]):>10.4f}  "
              f"{float(s_share[k]):>15.4f}")
    print(f"{'total':>7}  {'':<{2 * w + 8}}{float(total):>9.4f}  {float(t_share.sum()):>10.4f}  "
          f"{float(s_share.sum()):>15.4f}")
    print()
    print(f"speed |dP/dt| at constant t: min {v_min:.4g} at t = {float(t[i_min]):.4f}, "
          f"max {v_max:.4g} at t = {float(t[i_max]):.4f}, max/min = {ratio:.4g}")
    print(f"frames of a {args.frames}-frame animation per segment: at constant t "
          f"{', '.join(map(str, _frames_per_segment(t_const_t, knots)))}; at constant speed "
          f"{', '.join(map(str, _frames_per_segment(t_const_s, knots)))}")
    k = int(torch.argmin(s_share / t_share))
    print(textwrap.fill(
        f"Stepping t at a constant rate spends {float(t_share[k]):.0%} of the animation on "
        f"segment {k + 1}, {float(s_share[k]):.1%} of the path, then surges. Moving at "
        f"constant arc length (u = s/L) gives each segment its share of the length instead, "
        f"at the constant speed L = {float(total):.4g}.", width=88))
    return _demo_motion(curve, args)


def _demo_motion(curve: Curve, args: argparse.Namespace) -> int:
    """The demo's second part: the surge ratio of both motions and the pictures."""
    table = None if args.method == "ode" else ArcLengthTable(curve)
    comparison = _anim.compare_speeds(curve, args.frames, method=args.method, table=table)
    print()
    print(f"surge ratio (max/min speed over {args.frames} frames, speeds measured by "
          f"quadrature between frames): at constant t {float(comparison.surge_constant_t):.4g}, "
          f"at constant speed {float(comparison.surge_constant_speed):.6f} "
          f"(method {comparison.method!r})")
    if args.no_images:
        return 0
    try:
        from . import plot
    except ImportError as err:                          # pragma: no cover - env dependent
        print(f"torcharc demo: no pictures: {err}", file=sys.stderr)
        return 1
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "sampling.png", out / "speed.png", out / "glide.gif"]
        plot.plot_sampling(curve, 21, method=args.method, table=table).savefig(
            written[0], dpi=100)
        plot.plot_speeds(curve, args.frames, method=args.method, table=table).savefig(
            written[1], dpi=100)
        plot.save_glide_gif(curve, written[2], num_frames=args.gif_frames, method=args.method,
                            table=table, dpi=60, progress=True)
    except OSError as err:
        print(f"torcharc demo: error: cannot write to {str(out)!r}: {err}", file=sys.stderr)
        return 1
    print("pictures: " + ", ".join(str(p) for p in written))
    return 0


# ---------------------------------------------------------------------------- input files
INPUT_FORMATS = """\
input formats (control points of one curve, or of a batch of curves with equal counts):
  .npy   a float array of shape (n, D) for one curve or (B, n, D) for B curves
  .csv   one point per row, comma-separated numbers, optional header row; a column
         named "curve" (integer ids) splits the rows into curves of equal length
  .json  [[x, y], ...] or [[[x, y], ...], ...], or an object
         {"points": ..., "curve": "catmull-rom", "alpha": 0.5, "closed": false,
          "degree": 3} whose options are defaults for the command-line flags
curve families (--curve): catmull-rom (through the points, default), polyline,
  bezier (one curve of degree n-1), bezier-spline (segments of --degree), bspline"""

CURVE_FAMILIES = ("catmull-rom", "polyline", "bezier", "bezier-spline", "bspline")


class InputError(Exception):
    """A problem with an input file; the message names the file."""


def _csv_points(path: Path) -> np.ndarray:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{path}: the file is empty")
    header = None
    try:
        [float(c) for c in rows[0]]
    except ValueError:
        header, rows = [c.strip().lower() for c in rows[0]], rows[1:]
    if not rows:
        raise InputError(f"{path}: a header but no points")
    width = len(rows[0])
    values = []
    for i, row in enumerate(rows, start=2 if header else 1):
        if len(row) != width:
            raise InputError(f"{path}: line {i} has {len(row)} columns, expected {width}")
        try:
            values.append([float(c) for c in row])
        except ValueError:
            raise InputError(f"{path}: line {i} holds a value that is not a number: "
                             f"{row}") from None
    data = np.asarray(values, dtype=np.float64)
    if header and "curve" in header:
        col = header.index("curve")
        ids = data[:, col]
        data = np.delete(data, col, axis=1)
        groups = [data[ids == k] for k in dict.fromkeys(ids.tolist())]
        sizes = {len(g) for g in groups}
        if len(sizes) != 1:
            raise InputError(f"{path}: every curve needs the same number of points, got "
                             f"{sorted(sizes)}")
        return np.stack(groups)
    return data


def load_control_points(path: Path) -> tuple[np.ndarray, dict]:
    """Control points ``(n, D)`` or ``(B, n, D)`` from NPY, CSV or JSON, and file options.

    Raises:
        InputError: a missing or unreadable file, an unknown extension, non-numeric or
            non-finite values, a wrong shape; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    ext = path.suffix.lower()
    options: dict = {}
    try:
        if ext == ".npy":
            data = np.load(path, allow_pickle=False)
        elif ext == ".csv":
            data = _csv_points(path)
        elif ext == ".json":
            with open(path, encoding="utf-8") as fh:
                doc = json.load(fh)
            if isinstance(doc, dict):
                if "points" not in doc:
                    raise InputError(f"{path}: a JSON object needs a 'points' entry")
                options = {k: v for k, v in doc.items() if k != "points"}
                doc = doc["points"]
            data = np.asarray(doc, dtype=np.float64)
        else:
            raise InputError(f"{path}: unknown extension {ext!r}; use .npy, .csv or .json")
    except InputError:
        raise
    except (OSError, ValueError, TypeError) as err:
        raise InputError(f"{path}: cannot read it: {err}") from None
    if not np.issubdtype(data.dtype, np.number):
        raise InputError(f"{path}: expected numbers, got an array of {data.dtype}")
    data = data.astype(np.float64)
    if data.ndim not in (2, 3):
        raise InputError(f"{path}: expected control points of shape (n, D) or (B, n, D), "
                         f"got shape {data.shape}")
    if data.shape[-1] < 1 or data.shape[-2] < 2:
        raise InputError(f"{path}: need at least 2 points with at least 1 coordinate, got "
                         f"shape {data.shape}")
    if not np.isfinite(data).all():
        raise InputError(f"{path}: {int((~np.isfinite(data)).sum())} values are NaN or "
                         f"infinite")
    return data, options


def _option(args: argparse.Namespace, options: dict, name: str, default):
    value = getattr(args, name, None)
    if value is not None:
        return value
    return options.get(name, default)


def build_curve(points: np.ndarray, args: argparse.Namespace, options: dict,
                path: Path) -> Curve:
    """The curve family chosen by ``--curve`` (or the file) through/with ``points``."""
    dtype = torch.float32 if getattr(args, "dtype", "float64") == "float32" else torch.float64
    pts = torch.as_tensor(points, dtype=dtype)
    family = _option(args, options, "curve", "catmull-rom")
    if family not in CURVE_FAMILIES:
        raise InputError(f"{path}: unknown curve family {family!r}; use one of "
                         f"{list(CURVE_FAMILIES)}")
    closed = bool(_option(args, options, "closed", False))
    try:
        if family == "catmull-rom":
            return CatmullRom(pts, alpha=float(_option(args, options, "alpha", 0.5)),
                              closed=closed)
        if family == "polyline":
            return Polyline(pts, closed=closed)
        if family == "bezier":
            return Bezier(pts)
        degree = int(_option(args, options, "degree", 3))
        if family == "bezier-spline":
            return BezierSpline(pts, degree=degree)
        return BSpline(pts, degree=degree, closed=closed)
    except (TypeError, ValueError) as err:
        raise InputError(f"{path}: {err}") from None


def _add_curve_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", type=Path, help="control points: .npy, .csv or .json")
    parser.add_argument("--curve", choices=CURVE_FAMILIES, default=None,
                        help="curve family (default: the file's, else catmull-rom)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="Catmull-Rom knot exponent: 0 uniform, 0.5 centripetal (default)")
    parser.add_argument("--closed", action="store_true", default=None,
                        help="join the last point back to the first")
    parser.add_argument("--degree", type=int, default=None,
                        help="degree of bezier-spline / bspline segments (default 3)")
    parser.add_argument("--method", choices=("table", "newton", "ode"), default="table",
                        help="arc-length inversion method (default %(default)s)")
    parser.add_argument("--tol", type=float, default=1e-9,
                        help="target relative spacing error of the arc-length table, for "
                             "--method table (default %(default)s)")
    parser.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                        help="floating-point precision (default %(default)s)")


def _method_options(args: argparse.Namespace) -> dict:
    if args.method != "table":
        return {}
    if not args.tol > 0:
        raise InputError(f"--tol must be > 0, got {args.tol}")
    return {"tol": args.tol}


def _fail(command: str, err: Exception) -> int:
    print(f"torcharc {command}: error: {err}", file=sys.stderr)
    return 1


# ---------------------------------------------------------------------------------- sample
def _configure_sample(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = INPUT_FORMATS + """

output (by the extension of --output; CSV on standard output without it):
  .npz / .json   schema torcharc.samples v1: points (*batch, n, D), t and s (*batch, n)
  .csv           columns curve, index, t, s, x, y[, z]"""
    _add_curve_options(parser)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-n", "--count", type=int, default=None, metavar="N",
                       help="points per curve, from start to end (default 100)")
    group.add_argument("--spacing", type=float, default=None, metavar="DS",
                       help="distance between points instead of a count")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output file: .npz, .json or .csv (default: CSV to stdout)")


def _run_sample(args: argparse.Namespace) -> int:
    try:
        if args.count is not None and args.count < 2:
            raise InputError(f"--count must be >= 2, got {args.count}")
        if args.spacing is not None and not args.spacing > 0:
            raise InputError(f"--spacing must be > 0, got {args.spacing}")
        if args.output is not None and args.output.suffix.lower() not in (".npz", ".json",
                                                                           ".csv"):
            raise InputError(f"{args.output}: unknown output extension "
                             f"{args.output.suffix!r}; use .npz, .json or .csv")
        points, options = load_control_points(args.input)
        curve = build_curve(points, args, options, args.input)
        opts = _method_options(args)
        if args.spacing is not None:
            samples = sample_constant_speed(curve, spacing=args.spacing, method=args.method,
                                            **opts)
        else:
            samples = sample_constant_speed(curve, args.count or 100, method=args.method,
                                            **opts)
        s = arc_length(curve, samples.t)
        meta = {"input": str(args.input), "curve": type(curve).__name__,
                "method": args.method}
        if args.output is None:
            _write_csv(sys.stdout, samples.points, samples.t, s)
        else:
            _export.save_samples(args.output, samples.points, samples.t, s, metadata=meta)
            print(f"wrote {samples.points.shape[-2]} points per curve for "
                  f"{int(np.prod(curve.batch_shape))} curve(s) to {args.output}")
    except (InputError, OSError, ValueError) as err:
        return _fail("sample", err)
    return 0


def _write_csv(stream, points: Tensor, t: Tensor, s: Tensor) -> None:
    dim = points.shape[-1]
    names = list("xyz"[:dim]) if dim <= 3 else [f"x{i}" for i in range(dim)]
    writer = csv.writer(stream)
    writer.writerow(["curve", "index", "t", "s", *names])
    p = points.detach().reshape(-1, *points.shape[-2:]).double().numpy()
    tt = t.detach().reshape(-1, t.shape[-1]).double().numpy()
    ss = s.detach().reshape(-1, s.shape[-1]).double().numpy()
    for c in range(p.shape[0]):
        for i in range(p.shape[1]):
            writer.writerow([c, i, repr(float(tt[c, i])), repr(float(ss[c, i])),
                             *(repr(float(x)) for x in p[c, i])])


# --------------------------------------------------------------------------------- animate
PROFILES = ("duration", "constant", "ease", "trapezoid")


def _configure_animate(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = INPUT_FORMATS + """

speed profiles (--profile):
  duration   constant speed covering the curve in --duration seconds (default)
  constant   constant speed --speed; the duration follows from the length
  ease       --kind smoothstep|cubic|sine, --ease in-out|in|out over --duration
  trapezoid  accelerate at --a-max to --v-max (or fit --duration), cruise, decelerate

output: .npz or .json, schema torcharc.animation v1 (positions, tangents, normals,
binormals, orientations as x, y, z, w quaternions, t, s, speed per frame)"""
    _add_curve_options(parser)
    parser.add_argument("-o", "--output", type=Path, required=True,
                        help="output file: .npz or .json")
    parser.add_argument("--profile", choices=PROFILES, default="duration",
                        help="speed profile (default %(default)s)")
    parser.add_argument("--duration", type=float, default=None, metavar="T",
                        help="seconds (default 5 for duration and ease)")
    parser.add_argument("--speed", type=float, default=None, metavar="V",
                        help="speed of the constant profile")
    parser.add_argument("--kind", choices=_profiles.EASINGS, default="smoothstep",
                        help="easing curve (default %(default)s)")
    parser.add_argument("--ease", choices=_profiles.EASE_ENDS, default="in-out",
                        help="which ends are eased (default %(default)s)")
    parser.add_argument("--a-max", type=float, default=None, help="trapezoid acceleration")
    parser.add_argument("--v-max", type=float, default=None, help="trapezoid top speed")
    parser.add_argument("--fps", type=float, default=30.0, help="frames per second (30)")
    parser.add_argument("--frames", type=int, default=None, metavar="F",
                        help="number of frames (default: one playback cycle)")
    parser.add_argument("--mode", choices=_profiles.LOOP_MODES, default="once",
                        help="playback (default %(default)s)")
    parser.add_argument("--frame", choices=_anim.FRAMES, default="rmf",
                        help="orientation frame for 3-D curves (default %(default)s)")
    parser.add_argument("--orientation", choices=_anim.ORIENTATIONS, default="frame",
                        help="quaternions of the frame, or of a camera looking along the path")
    parser.add_argument("--up", type=str, default=None, metavar="X,Y,Z",
                        help="up vector, e.g. 0,0,1")
    parser.add_argument("--gif", type=Path, default=None, metavar="PATH",
                        help="also write a preview GIF")
    parser.add_argument("--chunk", type=int, default=256, metavar="B",
                        help="curves per batch (a progress bar shows the batches)")


def _profile_from(args: argparse.Namespace):
    name = args.profile
    if name == "constant":
        if args.speed is None:
            raise InputError("--profile constant needs --speed")
        return _profiles.ConstantSpeed(args.speed)
    if name == "trapezoid":
        return _profiles.Trapezoid(a_max=args.a_max, v_max=args.v_max, duration=args.duration)
    duration = 5.0 if args.duration is None else args.duration
    if name == "ease":
        return _profiles.Ease(duration, kind=args.kind, ease=args.ease)
    return _profiles.FixedDuration(duration)


def _concat(parts: list) -> _anim.Animation:
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    values = {}
    for f in fields(_anim.Animation):
        value = getattr(first, f.name)
        if f.name != "tau" and isinstance(value, Tensor):
            value = torch.cat([getattr(p, f.name) for p in parts], dim=0)
        values[f.name] = value
    return _anim.Animation(**values)


def _run_animate(args: argparse.Namespace) -> int:
    try:
        if args.output.suffix.lower() not in (".npz", ".json"):
            raise InputError(f"{args.output}: unknown output extension "
                             f"{args.output.suffix!r}; use .npz or .json")
        if args.frames is not None and args.frames < 1:
            raise InputError(f"--frames must be >= 1, got {args.frames}")
        if args.chunk < 1:
            raise InputError(f"--chunk must be >= 1, got {args.chunk}")
        up = None
        if args.up is not None:
            try:
                up = [float(x) for x in args.up.split(",")]
            except ValueError:
                raise InputError(f"--up must be three numbers like 0,0,1, got "
                                 f"{args.up!r}") from None
        profile = _profile_from(args)
        opts = _method_options(args)
        points, options = load_control_points(args.input)
        batch = points if points.ndim == 3 else points[None]
        chunks = range(0, batch.shape[0], args.chunk)
        if len(chunks) > 1:
            from tqdm.auto import tqdm
            chunks = tqdm(chunks, desc="animating", unit="batch", disable=None)
        parts = []
        for start in chunks:
            curve = build_curve(batch[start:start + args.chunk], args, options, args.input)
            parts.append(_anim.animate(
                curve, profile, fps=args.fps, num_frames=args.frames, mode=args.mode,
                method=args.method, frame=args.frame, orientation=args.orientation, up=up,
                metadata={"input": str(args.input), "curve": type(curve).__name__,
                          "profile": args.profile, "method": args.method}, **opts))
        anim = _concat(parts)
        if points.ndim == 2:
            anim = _squeeze(anim)
        _export.save_animation(anim, args.output)
        print(f"wrote {anim.num_frames} frames of {batch.shape[0]} curve(s) at {args.fps:g} "
              f"fps to {args.output} (schema {_export.ANIMATION_SCHEMA} "
              f"v{_export.SCHEMA_VERSION})")
        if args.gif is not None:
            from . import plot
            plot.save_animation_gif(anim, args.gif, progress=True)
            print(f"preview: {args.gif}")
    except (InputError, OSError, ValueError, TypeError) as err:
        return _fail("animate", err)
    return 0


def _squeeze(anim: _anim.Animation) -> _anim.Animation:
    """Drop the batch dimension of a one-curve animation read from an ``(n, D)`` file."""
    values = {}
    for f in fields(_anim.Animation):
        value = getattr(anim, f.name)
        if f.name != "tau" and isinstance(value, Tensor) and value.ndim >= 1:
            value = value[0]
        values[f.name] = value
    return _anim.Animation(**values)


_COMMANDS: tuple[_Command, ...] = (
    _Command(
        name="demo",
        help="show the lurch of constant-t motion on a built-in Catmull-Rom spline",
        configure=_configure_demo,
        run=_run_demo,
    ),
    _Command(
        name="sample",
        help="write points equally spaced in arc length along curves read from a file",
        configure=_configure_sample,
        run=_run_sample,
    ),
    _Command(
        name="animate",
        help="write the frames of a speed profile along curves read from a file",
        configure=_configure_animate,
        run=_run_animate,
    ),
)


# ---------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``torcharc`` command, one subparser per subcommand."""
    parser = argparse.ArgumentParser(
        prog="torcharc",
        description="Arc-length reparametrisation of parametric curves in PyTorch.",
    )
    parser.add_argument("--version", action="version", version=f"torcharc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for command in _COMMANDS:
        p = sub.add_parser(command.name, help=command.help, description=command.help)
        command.configure(p)
        p.set_defaults(run=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``torcharc`` command with arguments ``argv`` (default ``sys.argv[1:]``).

    Returns:
        the exit status: 0 on success, 2 for a usage error (unknown command, bad option,
        no command), as argparse does; ``--help`` and ``--version`` return 0.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exit_:           # --help, --version and usage errors
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    return int(args.run(args))
