"""The ``torcharc`` command line tool (also ``python -m torcharc``).

Each subcommand is one :class:`_Command` in :data:`_COMMANDS`: a name, a one-line help, a
function that adds its arguments to its parser and a function that runs it and returns the
exit status. Adding a subcommand is adding one entry.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from . import __version__
from .curves import CatmullRom, Curve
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

    Each piece between consecutive :attr:`Curve.breakpoints` is split into ``intervals``
    equal sub-intervals with a 4-point Gauss-Legendre rule on each (error ``O(h^8)`` for a
    smooth speed). No node falls on a breakpoint, so pieces that meet with a corner, where the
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


def _run_demo(args: argparse.Namespace) -> int:
    if args.intervals < 1:
        print(f"torcharc demo: --intervals must be >= 1, got {args.intervals}",
              file=sys.stderr)
        return 2
    if args.frames < 2:
        print(f"torcharc demo: --frames must be >= 2, got {args.frames}", file=sys.stderr)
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
    return 0


_COMMANDS: tuple[_Command, ...] = (
    _Command(
        name="demo",
        help="show the lurch of constant-t motion on a built-in Catmull-Rom spline",
        configure=_configure_demo,
        run=_run_demo,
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
