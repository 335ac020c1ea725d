"""The ``torcharc`` command line tool (also ``python -m torcharc``): a thin client of the library.

Each command parses its arguments, rejects options that do not apply, calls the library and
formats the result. Every failure is one line on standard error, ``torcharc COMMAND: WHAT:
problem``, where ``WHAT`` is a file or an option, with the exit status of [`EXIT_STATUS`].
Outputs are all or nothing: each is written under a temporary name beside it and renamed
once every output of the run is complete.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from . import __version__
from .arclength.table import default_table_tol
from .curves import RaggedCurve
from .demo import DEMO_WAYPOINTS, demo_report
from .entry import arc_length
from .io import (
    ANIMATION_SCHEMA,
    SCHEMA_VERSION,
    load_control_points,
    save_animation,
    save_samples,
    staged_outputs,
    write_samples_csv,
)
from .io.control_points import CURVE_FAMILIES, POINTS_EXTENSIONS, POINTS_OPTIONS
from .io.curve_file import FONT_EXTENSIONS, SVG_EXTENSIONS, CurveFile, file_kind
from .io.samples import sample_distances
from .motion import animation as _anim
from .motion import profiles as _profiles
from .reparam import sample_constant_speed

OK, DATA_ERROR, USAGE_ERROR, INTERRUPTED = 0, 1, 2, 130
EXIT_STATUS = """exit status:
  0  success
  1  a file cannot be used: an input that is missing, unreadable or invalid, or an
     output that cannot be written (no output of the run is left behind)
  2  the command line is wrong: an unknown or invalid option, an option that does not
     apply, or a request for results larger than --max-gib (or than the memory)
  130  interrupted (Ctrl-C); no output of the run is left behind
every error is one line on standard error: torcharc COMMAND: FILE or OPTION: problem"""

# Seconds of motion for the duration and ease profiles when --duration is not given.
DEFAULT_DURATION = 5.0
# Memory of one GIF frame while it is held for writing: an RGB image of about 400 x 400
# pixels, the size of the previews at their default resolution.
GIF_FRAME_BYTES = 400 * 400 * 3
# Values held per frame by the demo's two motions: parameters, points and speeds of each and
# the quadrature between frames that measures the speeds.
DEMO_VALUES_PER_FRAME = 16

INPUT_FORMATS = """\
input formats (one curve, or a batch of curves; the curves may differ in size):
  .npy   control points, a real array of shape (n, D) for one curve or (B, n, D)
  .npz   an array "points" (n, D) or (B, n, D), or packed points (sum of n_b, D) with
         integer "offsets" (B + 1,) for curves of different sizes
  .csv   one point per row, comma-separated numbers, optional header row naming every
         column; a column named "curve" (integer ids) splits the rows into curves
  .json  [[x, y], ...] or [[[x, y], ...], ...] (the curves' lists may differ in length),
         or an object {"points": ..., "curve": "catmull-rom", "alpha": 0.5,
         "closed": false, "degree": 3} whose options are defaults for the flags
  .svg   every path and shape of the drawing, a curve per subpath (exact Bezier and
         arc pieces); --flip-y turns SVG's downward y up
  .ttf, .otf, .woff, .woff2
         the glyph outlines of --text in the font, a closed curve per contour
curve families of control points (--curve): catmull-rom (through the points, default),
  polyline, bezier (one curve of degree n-1), bezier-spline (segments of --degree),
  bspline; --alpha applies to catmull-rom, --closed to catmull-rom, polyline and bspline,
  --degree to bezier-spline and bspline"""


class UsageError(Exception):
    """The command line is wrong (exit status 2); the message starts with the option."""


class DataError(Exception):
    """A file cannot be used (exit status 1); the message starts with the file."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        self.exit(USAGE_ERROR, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _number(low: float, *, integer: bool = False, strict: bool = True) -> Callable:
    """An argparse type: a finite number above ``low`` (``>= low`` unless ``strict``)."""
    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if integer else 'a number'}, got {text!r}") from None
        if not math.isfinite(value) or value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {low:g}, got "
                                             f"{text}")
        return value
    return parse


def _vector(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise argparse.ArgumentTypeError(f"expected three numbers like 0,0,1, got {text!r}")
    return values


def _applies(args: argparse.Namespace, rules: Sequence[tuple[str, bool, str]]) -> None:
    """Reject every option given on the command line whose rule says it does not apply."""
    for name, applies, where in rules:
        if getattr(args, name) is not None and not applies:
            raise UsageError(f"--{name.replace('_', '-')} applies only {where}")


def _check_size(args, option: str, values: float, itemsize: int = 8, extra: float = 0) -> None:
    """Fail fast when the results of a request (``values`` numbers and ``extra`` bytes)
    would take more than ``--max-gib``."""
    need = values * itemsize + extra
    if need > args.max_gib * 2**30:
        raise UsageError(f"{option}: this request needs about {need / 2**30:.3g} GiB for its "
                         f"results, more than --max-gib {args.max_gib:g}")


def _either(names: Sequence[str]) -> str:
    return " or ".join([", ".join(names[:-1])] * (len(names) > 1) + [names[-1]])


def _check_extension(path: Path, allowed: tuple[str, ...]) -> None:
    if path.suffix.lower() not in allowed:
        raise UsageError(f"{path}: unknown output extension {path.suffix!r}; use "
                         f"{_either(allowed)}")


# ---------------------------------------------------------------------------- input files
@contextlib.contextmanager
def _outputs(*paths: Path):
    """All-or-nothing outputs ([`staged_outputs`][torcharc.io.staged_outputs])."""
    try:
        with staged_outputs(*paths) as temps:
            yield temps
    except OSError as err:
        named = str(err).startswith(tuple(f"{p}: " for p in paths))
        raise DataError(err if named else f"{', '.join(map(str, paths))}: cannot write: "
                                          f"{err.strerror or err}") from None


def _read_curves(args: argparse.Namespace) -> CurveFile:
    """The input file's curves, with the options of the command line and of the file."""
    try:
        kind = file_kind(args.input)
    except ValueError as err:
        raise DataError(err) from None
    given = {k: (getattr(args, k), f"--{k}") for k in POINTS_OPTIONS
             if getattr(args, k) is not None}
    points_files = _either(POINTS_EXTENSIONS)
    _applies(args, [("text", kind == "font", f"to font files ({_either(FONT_EXTENSIONS)})"),
                    ("flip_y", kind == "svg", f"to {_either(SVG_EXTENSIONS)} drawings")]
             + [(k, kind == "points", f"to files of control points ({points_files})")
                for k in given])
    if kind == "font" and args.text is None:
        raise UsageError(f"{args.input}: a font file needs --text, the characters to draw")
    dtype = torch.float32 if args.dtype == "float32" else torch.float64
    try:
        if kind == "svg":
            return CurveFile.of_svg(args.input, flip_y=bool(args.flip_y), dtype=dtype)
        if kind == "font":
            return CurveFile.of_glyphs(args.input, args.text, dtype=dtype)
        points, options = load_control_points(args.input)
    except (OSError, ValueError, ImportError) as err:
        named = str(err).startswith(f"{args.input}: ")
        raise DataError(err if named else f"{args.input}: {err}") from None
    except Exception as err:        # the format's own parser: a file it cannot read
        raise DataError(f"{args.input}: cannot read it: {err}") from None
    settings = {k: (v, f'{args.input}: "{k}"') for k, v in options.items()} | given
    family = settings.pop("curve", ("catmull-rom",))[0]
    if family not in CURVE_FAMILIES:
        raise DataError(f'{args.input}: "curve" must be one of {list(CURVE_FAMILIES)}, got '
                        f'{family!r}')
    for key, (_, source) in settings.items():
        families = POINTS_OPTIONS[key].families
        if family not in families:
            error = UsageError if source.startswith("--") else DataError
            raise error(f"{source} applies only to {_either(families)} curves, not {family}")
    try:
        return CurveFile.of_points(points, family, dtype=dtype,
                                   **{k: v for k, (v, _) in settings.items()})
    except (TypeError, ValueError) as err:     # blame a flag if the library names it first
        flag = next((f"--{k}" for k in given if str(err).startswith(k)), None)
        raise (UsageError(f"{flag}: {err}") if flag else DataError(f"{args.input}: {err}")) \
            from None


def _add_common(parser: argparse.ArgumentParser, curves: bool = True) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    if curves:
        parser.add_argument("input", type=Path,
                            help="control points (.npy, .npz, .csv, .json), an SVG drawing "
                                 "or a font file with --text")
        parser.add_argument("--text", default=None,
                            help="the characters whose glyph outlines a font input gives")
        parser.add_argument("--flip-y", action="store_const", const=True, default=None,
                            help="SVG input: map y to -y (SVG's y axis points down)")
        parser.add_argument("--curve", choices=tuple(CURVE_FAMILIES), default=None,
                            help="curve family of control points (default: the file's, else "
                                 "catmull-rom)")
        parser.add_argument("--alpha", type=float, default=None,
                            help="Catmull-Rom knot exponent: 0 uniform, 0.5 centripetal "
                                 "(default)")
        parser.add_argument("--closed", action=argparse.BooleanOptionalAction, default=None,
                            help="join the last point back to the first (default: open)")
        parser.add_argument("--degree", type=_number(1, integer=True, strict=False),
                            default=None, help="degree of bezier-spline / bspline segments "
                                               "(default 3)")
        parser.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                            help="floating-point precision (default %(default)s)")
    parser.add_argument("--method", choices=("table", "newton", "ode"), default="table",
                        help="arc-length inversion method (default %(default)s)")
    parser.add_argument("--tol", type=_number(0), default=None,
                        help=f"target relative spacing error of the arc-length table, "
                             f"--method table only (default: the library's, "
                             f"{default_table_tol(torch.float64):g} for float64, "
                             f"{default_table_tol(torch.float32):g} for float32)")
    parser.add_argument("--max-gib", type=_number(0), default=1.0, metavar="G",
                        help="largest results to build in memory, in GiB (default %(default)s)")


def _method_options(args: argparse.Namespace) -> dict:
    _applies(args, [("tol", args.method == "table", "with --method table")])
    return {} if args.tol is None else {"tol": args.tol}


# ---------------------------------------------------------------------------------- demo
def _fmt_point(point: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:g}" for x in point) + ")"


def _configure_demo(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--frames", type=_number(2, integer=True, strict=False), default=100, metavar="F",
        help="frames of the example animation, counted per segment (default %(default)s)")
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR",
        help="folder for the pictures: sampling.png (constant t beside constant speed), "
             "speed.png (speed over time) and glide.gif (default torcharc-demo)")
    parser.add_argument("--no-images", action="store_true",
                        help="print the numbers only, write no pictures")
    parser.add_argument("--gif-frames", type=_number(2, integer=True, strict=False),
                        default=None, metavar="N", help="frames of glide.gif (default 40)")
    _add_common(parser, curves=False)


def _run_demo(args: argparse.Namespace) -> None:
    _applies(args, [(name, not args.no_images, "when pictures are written (no --no-images)")
                    for name in ("out", "gif_frames")])
    opts = _method_options(args)
    gif_frames = args.gif_frames or 40
    _check_size(args, "--frames", DEMO_VALUES_PER_FRAME * args.frames)
    _check_size(args, "--gif-frames", 0, extra=gif_frames * GIF_FRAME_BYTES)
    report = demo_report(args.frames, method=args.method, **opts)
    lengths, t_share, s_share, total = (report.lengths, report.t_share, report.s_share,
                                        report.total)
    print(f"torcharc demo: uniform Catmull-Rom spline (alpha = 0) through "
          f"{', '.join(map(_fmt_point, DEMO_WAYPOINTS))}\n")
    starts, stops = ([_fmt_point(p) for p in x.tolist()]
                     for x in (report.ends[:-1], report.ends[1:]))
    w = max(len(x) for x in starts + stops) + 2
    print(f"{'segment':>7}  {'from':<{w}}{'to':<{w}}{'chord':>8}{'length':>9}  "
          f"{'share of t':>10}  {'share of length':>15}")
    for k in range(len(lengths)):
        print(f"{k + 1:>7}  {starts[k]:<{w}}{stops[k]:<{w}}{float(report.chords[k]):>8.4f}"
              f"{float(lengths[k]):>9.4f}  {float(t_share[k]):>10.4f}  "
              f"{float(s_share[k]):>15.4f}")
    print(f"{'total':>7}  {'':<{2 * w + 8}}{total:>9.4f}  {float(t_share.sum()):>10.4f}  "
          f"{float(s_share.sum()):>15.4f}\n")
    print(f"frames of a {args.frames}-frame animation per segment: at constant t "
          f"{', '.join(map(str, report.frames_at_t))}; at constant speed "
          f"{', '.join(map(str, report.frames_at_speed))}")
    k = int(torch.argmin(s_share / t_share))
    low, high = report.speed_range
    print(textwrap.fill(
        f"Stepping t at a constant rate spends {float(t_share[k]):.0%} of the animation on "
        f"segment {k + 1}, {float(s_share[k]):.1%} of the path, then surges: its speed "
        f"goes from {low:.2f} to {high:.2f}, {report.surge:.0f} times faster. Moving at "
        f"constant arc length (u = s/L) gives each segment its share of the length instead, "
        f"at the constant speed L = {total:.4g}.", width=88))
    print(f"\nsurge ratio (max/min speed over {args.frames} frames, speeds measured by "
          f"quadrature between frames): at constant t {report.surge:.4g}, "
          f"at constant speed {report.surge_constant_speed:.6f} "
          f"(method {report.speeds.method!r})")
    if args.no_images:
        return
    from . import plot
    out = args.out or Path("torcharc-demo")
    written = [out / "sampling.png", out / "speed.png", out / "glide.gif"]
    kw = {"method": args.method, **opts}
    with _outputs(*written) as temps:
        # The ratios of speed.png are the report's (the same frames); sampling.png's 21 dots
        # show the spacing only, so that one figure is shown for the surge.
        plot.plot_sampling(report.curve, 21, surge=False, **kw).savefig(temps[0], dpi=100)
        plot.plot_speeds(report.curve, args.frames, **kw).savefig(temps[1], dpi=100)
        plot.save_glide_gif(report.curve, temps[2], num_frames=gif_frames, dpi=60,
                            progress=True, **kw)
    print("pictures: " + ", ".join(map(str, written)))


# ---------------------------------------------------------------------------------- sample
def _configure_sample(parser: argparse.ArgumentParser) -> None:
    _add_common(parser)
    parser.epilog = INPUT_FORMATS + """

output (by the extension of --output; CSV on standard output without it):
  .npz / .json   schema torcharc.samples v1: points (*batch, n, D), t and s (*batch, n)
  .csv           columns curve, index, t, s, x, y[, z]"""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-n", "--count", type=_number(2, integer=True, strict=False),
                       default=None, metavar="N",
                       help="points per curve, from start to end (default 100)")
    group.add_argument("--spacing", type=_number(0), default=None, metavar="DS",
                       help="distance between points instead of a count")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output file: .npz, .json or .csv (default: CSV to stdout)")


def _run_sample(args: argparse.Namespace) -> None:
    if args.output is not None:
        _check_extension(args.output, (".npz", ".json", ".csv"))
    opts = _method_options(args)
    curve = _read_curves(args).curve()
    count = args.count or 100
    if args.spacing is not None:
        count = float(arc_length(curve).max()) / args.spacing + 1
    curves = math.prod(curve.batch_shape)
    _check_size(args, "--spacing" if args.spacing else "--count",    # points, t and s
                curves * count * (curve.dim + 2), curve.dtype.itemsize)
    packed = args.spacing is not None and isinstance(curve, RaggedCurve)
    if packed and args.output is not None and args.output.suffix.lower() != ".csv":
        raise UsageError("--spacing on curves of different sizes gives each its own count: "
                         "write CSV (an --output ending in .csv, or standard output)")
    with _outputs(*[args.output] if args.output else []) as temps:
        samples = sample_constant_speed(curve, None if args.spacing else count,
                                        spacing=args.spacing, method=args.method, **opts)
        offsets = samples.offsets if packed else None
        s = sample_distances(curve, samples.t, offsets)
        meta = {"input": str(args.input), "curve": type(curve).__name__, "method": args.method}
        if temps and packed:
            with open(temps[0], "w", newline="", encoding="utf-8") as fh:
                write_samples_csv(fh, samples.points, samples.t, s, offsets=offsets)
        elif temps:
            save_samples(temps[0], samples.points, samples.t, s, metadata=meta)
    if not temps:
        write_samples_csv(sys.stdout, samples.points, samples.t, s, offsets=offsets)
        return
    counts = (offsets.diff().tolist() if packed else [samples.points.shape[-2]] * curves)
    print(f"wrote {_counts(counts)} for {curves} curve(s) to {args.output}")


def _counts(counts: list[int]) -> str:
    """``"100 points per curve"``, ``"15 and 21 points"`` or ``"3 to 40 points per curve
    (812 in all)"``: the points each curve got."""
    if len(set(counts)) == 1:
        return f"{counts[0]} points per curve"
    if len(counts) <= 3:
        return f"{_either([str(c) for c in counts]).replace(' or ', ' and ')} points"
    return f"{min(counts)} to {max(counts)} points per curve ({sum(counts)} in all)"


# --------------------------------------------------------------------------------- animate
PROFILES = {"duration": _profiles.FixedDuration, "constant": _profiles.ConstantSpeed,
            "ease": _profiles.Ease, "trapezoid": _profiles.Trapezoid}
# The profile options (argument names of the profiles) and the profiles each applies to.
PROFILE_OPTIONS = {"duration": ("duration", "ease", "trapezoid"), "speed": ("constant",),
                   "kind": ("ease",), "ease": ("ease",), "a_max": ("trapezoid",),
                   "v_max": ("trapezoid",)}


def _configure_animate(parser: argparse.ArgumentParser) -> None:
    _add_common(parser)
    parser.epilog = INPUT_FORMATS + """

speed profiles (--profile):
  duration   constant speed covering the curve in --duration seconds (default)
  constant   constant speed --speed; the duration follows from the length
  ease       --kind smoothstep|cubic|sine, --ease in-out|in|out over --duration
  trapezoid  accelerate at --a-max to --v-max (or fit --duration), cruise, decelerate

output: .npz or .json, schema torcharc.animation v1 (positions, tangents, normals,
binormals, orientations as x, y, z, w quaternions, t, s, speed per frame), or .glb /
.gltf, a glTF 2.0 animation (binary, or JSON with its buffer embedded: a node per curve,
translation and rotation keyframes, a camera per node with --orientation camera, the path
as a line; needs torch-arclength[gltf])"""
    positive = _number(0)
    parser.add_argument("-o", "--output", type=Path, required=True,
                        help="output file: .npz, .json, .glb or .gltf (glTF)")
    parser.add_argument("--profile", choices=tuple(PROFILES), default="duration",
                        help="speed profile (default %(default)s)")
    parser.add_argument("--duration", type=positive, default=None, metavar="T",
                        help=f"seconds (default {DEFAULT_DURATION:g} for duration and ease)")
    parser.add_argument("--speed", type=positive, default=None, metavar="V",
                        help="speed of the constant profile")
    parser.add_argument("--kind", choices=_profiles.EASINGS, default=None,
                        help="easing curve (default smoothstep)")
    parser.add_argument("--ease", choices=_profiles.EASE_ENDS, default=None,
                        help="which ends are eased (default in-out)")
    parser.add_argument("--a-max", type=positive, default=None, help="trapezoid acceleration")
    parser.add_argument("--v-max", type=positive, default=None, help="trapezoid top speed")
    parser.add_argument("--fps", type=positive, default=30.0, help="frames per second (30)")
    parser.add_argument("--frames", type=_number(1, integer=True, strict=False), default=None,
                        metavar="F", help="number of frames (default: one playback cycle)")
    parser.add_argument("--mode", choices=_profiles.LOOP_MODES, default="once",
                        help="playback (default %(default)s)")
    parser.add_argument("--frame", choices=_anim.FRAMES, default="rmf",
                        help="orientation frame for 3-D curves (default %(default)s)")
    parser.add_argument("--orientation", choices=_anim.ORIENTATIONS, default=None,
                        help="quaternions of the frame (default), or of a camera looking "
                             "along the path")
    parser.add_argument("--up", type=_vector, default=None, metavar="X,Y,Z",
                        help="up vector, e.g. 0,0,1")
    parser.add_argument("--gif", type=Path, default=None, metavar="PATH",
                        help="also write a preview GIF")
    parser.add_argument("--chunk", type=_number(1, integer=True, strict=False), default=256,
                        metavar="B", help="curves per batch (a progress bar shows the batches)")


def _profile_from(args: argparse.Namespace) -> _profiles.SpeedProfile:
    name = args.profile
    _applies(args, [(k, name in names, f"with --profile {_either(names)}")
                    for k, names in PROFILE_OPTIONS.items()])
    options = {k: getattr(args, k) for k in PROFILE_OPTIONS if getattr(args, k) is not None}
    if name in ("duration", "ease"):
        options.setdefault("duration", DEFAULT_DURATION)
    if name == "constant" and args.speed is None:
        raise UsageError("--profile constant needs --speed")
    try:
        return PROFILES[name](**options)
    except (TypeError, ValueError) as err:
        raise UsageError(f"--profile {name}: {err}") from None


def _run_animate(args: argparse.Namespace) -> None:
    _check_extension(args.output, (".npz", ".json", ".glb", ".gltf"))
    if args.gif is not None:
        _check_extension(args.gif, (".gif",))
    opts = _method_options(args)
    profile = _profile_from(args)
    source = _read_curves(args)
    whole = source.curves(0, len(source))
    three_d = whole.dim == 3 and args.frame != "none"
    _applies(args, [(name, three_d, "to 3-D curves with --frame rmf, frenet or up")
                    for name in ("up", "orientation")])
    try:             # one playback cycle of the longest curve, the same for every chunk
        bound = profile.to(dtype=whole.dtype).bind(arc_length(whole))
    except ValueError as err:
        raise UsageError(f"--profile {args.profile}: {err}") from None
    frames = args.frames or _profiles.Timeline(bound, mode=args.mode,
                                               fps=args.fps).frame_count()
    # Per frame and curve: t, s, s_unwrapped, speed, a quaternion and four D-vectors.
    _check_size(args, "--frames" if args.frames else "--fps and --duration",
                frames * len(source) * (8 + 4 * whole.dim), whole.dtype.itemsize,
                extra=frames * GIF_FRAME_BYTES * bool(args.gif))
    meta = {"input": str(args.input), "curve": type(whole).__name__,
            "profile": args.profile, "method": args.method}
    given = {k: getattr(args, k) for k in ("orientation", "up") if getattr(args, k)}
    with _outputs(args.output, *[args.gif] if args.gif else []) as temps:
        try:
            anim = source.animate(profile, chunk=args.chunk, progress=True, fps=args.fps,
                                  num_frames=frames, mode=args.mode, method=args.method,
                                  frame=args.frame, metadata=meta, **given, **opts)
        except ValueError as err:   # an option the library names first is to blame
            flag = next((f"--{k}" for k in ("up", "orientation", "frame", "mode", "fps")
                         if str(err).startswith(k)), None)
            raise (UsageError(f"{flag}: {err}") if flag else
                   DataError(f"{args.input}: {err}")) from None
        gltf = args.output.suffix.lower() in (".glb", ".gltf")
        if gltf:                 # a .gltf embeds its buffer: one file, all or nothing
            from .io import save_gltf
            save_gltf(anim, temps[0], embed=args.output.suffix.lower() == ".gltf")
        else:
            save_animation(anim, temps[0])
        if args.gif is not None:
            from . import plot
            plot.save_animation_gif(anim, temps[1], progress=True)
    kind = ("glTF 2.0" if gltf else
            f"schema {ANIMATION_SCHEMA} v{SCHEMA_VERSION}")
    print(f"wrote {anim.num_frames} frames of {len(source)} curve(s) at {args.fps:g} fps to "
          f"{args.output} ({kind})"
          + ("" if args.gif is None else f"; preview: {args.gif}"))


# --------------------------------------------------------------------------------- compare
def _configure_compare(parser: argparse.ArgumentParser) -> None:
    _add_common(parser)
    parser.set_defaults(method=None)      # compare runs --methods, not one --method
    parser.epilog = INPUT_FORMATS + """

output (in --output DIR, all or nothing): report.md, a table with one row per curve and
method (spacing error, largest |dt| to the other methods, time, cost counters), and the
plots error.png (error along the curve per method), steps.png (the ODE's step sizes) and
speed.png (each curve's speed), which need torch-arclength[plot] (or --no-plots)"""
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="DIR",
                        help="folder for report.md and the plots")
    parser.add_argument("--methods", nargs="+", choices=("table", "newton", "ode"),
                        default=None, help="inversion methods to compare (default: all three)")
    parser.add_argument("-n", "--count", type=_number(2, integer=True, strict=False),
                        default=1001, metavar="N", help="targets per curve (default 1001)")
    parser.add_argument("--plotted", type=_number(1, integer=True, strict=False), default=8,
                        metavar="K", help="curves the plots draw, the first ones (default 8)")
    parser.add_argument("--no-plots", action="store_true", help="write report.md only")


def _run_compare(args: argparse.Namespace) -> None:
    from .diagnostics import write_comparison_report

    _applies(args, [("method", False, "to sample and animate; compare takes --methods")])
    chosen = tuple(dict.fromkeys(args.methods or ("table", "newton", "ode")))
    _applies(args, [("tol", "table" in chosen, "when --methods includes table")])
    if not args.no_plots:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise UsageError("the plots need matplotlib: pip install 'torch-arclength[plot]', "
                             "or --no-plots for report.md alone") from None
    source = _read_curves(args)
    _check_size(args, "--count", len(source) * args.count * (2 * len(chosen) + 2))
    options = {} if args.tol is None else {"table": {"tol": args.tol}}
    curves = [source.curves(i, i + 1) for i in range(len(source))]
    try:
        report = write_comparison_report(curves, args.output, n=args.count, methods=chosen,
                                         plots=not args.no_plots, plotted=args.plotted,
                                         progress=True, **options)
    except OSError as err:
        raise DataError(err if str(err).startswith(f"{args.output}") else
                        f"{args.output}: cannot write: {err.strerror or err}") from None
    worst = {m: max(r["spacing_error"] for r in report["rows"] if r["method"] == m)
             for m in chosen}
    print(f"compared {', '.join(chosen)} on {len(source)} curve(s); largest spacing error / L: "
          + ", ".join(f"{m} {e:.2e}" for m, e in worst.items()))
    print("wrote " + ", ".join(map(str, report["files"])))


# ---------------------------------------------------------------------------------- parser
_COMMANDS: dict[str, tuple[str, Callable, Callable]] = {
    "demo": ("show the lurch of constant-t motion on a built-in Catmull-Rom spline",
             _configure_demo, _run_demo),
    "sample": ("write points equally spaced in arc length along curves read from a file",
               _configure_sample, _run_sample),
    "animate": ("write the frames of a speed profile along curves read from a file",
                _configure_animate, _run_animate),
    "compare": ("compare the inversion methods on curves read from a file: a report",
                _configure_compare, _run_compare),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``torcharc`` command, one subparser per subcommand."""
    parser = _Parser(prog="torcharc", epilog=EXIT_STATUS,
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Arc-length reparametrisation of parametric curves in PyTorch.")
    parser.add_argument("--version", action="version", version=f"torcharc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, (summary, configure, run) in _COMMANDS.items():
        p = sub.add_parser(name, help=summary, description=summary)
        configure(p)
        p.epilog = (p.epilog + "\n\n" if p.epilog else "") + EXIT_STATUS
        p.set_defaults(run=run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``torcharc`` command with arguments ``argv`` (default ``sys.argv[1:]``).

    Returns:
        the exit status: 0 on success (``--help`` and ``--version`` included), 1 for a file
            that cannot be used, 2 for a wrong command line (see [`EXIT_STATUS`]).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exit_:           # --help, --version and usage errors
        code = exit_.code
        return code if isinstance(code, int) else (OK if code is None else USAGE_ERROR)
    if args.command is None:
        parser.print_help(sys.stderr)
        return USAGE_ERROR
    try:
        args.run(args)
    except (UsageError, DataError) as err:
        print(f"torcharc {args.command}: {err}", file=sys.stderr)
        return USAGE_ERROR if isinstance(err, UsageError) else DATA_ERROR
    except BrokenPipeError:               # the reader of stdout stopped early, as `head` does
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return DATA_ERROR
    except KeyboardInterrupt:             # Ctrl-C: the outputs were staged, none is left
        print(f"torcharc {args.command}: interrupted; no output written", file=sys.stderr)
        return INTERRUPTED
    except (MemoryError, torch.OutOfMemoryError):
        print(f"torcharc {args.command}: out of memory; ask for fewer points, frames or curves "
              f"per --chunk", file=sys.stderr)
        return USAGE_ERROR
    return OK
