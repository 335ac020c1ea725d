"""Example 3: text and drawings at constant speed, each a ragged batch measured in one call.

Font glyphs and SVG drawings are collections of closed and open Bezier paths of many sizes.
torcharc reads each collection as one ragged batch (``batch_shape == (B,)``, the curves
stored packed), so every step below is one call on the whole collection:

1. ``dots.png``: the outlines of a word (DejaVu Sans, shipped with matplotlib) with dots at
   equal distances around every contour: ``sample_constant_speed(letters, spacing=h)``,
   each contour's ``h`` adjusted so that its dots close up evenly.
2. ``along.png``: the word moving along a Catmull–Rom path. As SVG's ``<textPath>`` places
   glyphs, each letter's midpoint sits at its advance distance along the path and the
   letter is turned to the path's tangent there; a rigid motion maps a Bezier curve to the
   Bezier curve of the moved control points, so the placed letters are again one exact
   ragged batch.
3. ``trace.png`` and ``trace.glb``: matplotlib's logo (an SVG file it ships) traced at one
   constant speed, every path at once, exported as a glTF 2.0 animation (one node per path,
   its translation keyed at every frame, the path itself as a line mesh).

Run ``python examples/text_outlines.py --help`` for the options; it takes a few seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import torch

import torcharc

F64 = torch.float64

QUICK = {"word": "arc", "along": "arc", "dpi": 40, "fps": 8}


def font_path() -> Path:
    import matplotlib

    return Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"


def logo_path() -> Path:
    import matplotlib

    return Path(matplotlib.get_data_path()) / "images" / "matplotlib.svg"


# ---------------------------------------------------------------------------- 1. dots
def equal_dots(letters, spacing: float) -> tuple[torcharc.PackedSamples, torch.Tensor]:
    """Dots about ``spacing`` apart around every contour of ``letters``, closing up evenly.

    Each contour ``b`` gets the spacing ``L_b / round(L_b / spacing)``, so its last dot
    lands on its first. Returns the packed samples and the per-contour spacings ``(B,)``.
    """
    L = torcharc.arc_length(letters)                                    # (B,)
    h = L / torch.clamp(torch.round(L / spacing), min=3)
    # floor(L/h) + 1 dots per contour: the last one (at L, the start again) is dropped when
    # rounding puts it there, as the start already has one.
    return torcharc.sample_constant_speed(letters, spacing=h * (1 - 1e-12)), h


def spacing_error(curve, samples: torcharc.PackedSamples, h: torch.Tensor) -> float:
    """``max |s(t_k) - k·h_b| / L_b`` with ``s`` by adaptive quadrature, contour by contour."""
    worst = 0.0
    for b, (_, t) in enumerate(samples.split()):
        c = curve[b]
        L = torcharc.arc_length(c)
        s = torcharc.arc_length(c, t)
        k = torch.arange(t.shape[0], dtype=t.dtype)
        worst = max(worst, float(((s - k * h[b] * (1 - 1e-12)).abs() / L).max()))
    return worst


# ---------------------------------------------------------------------------- 2. along
@dataclasses.dataclass
class Word:
    """The contours of a word, each character's drawn at its own origin, packed."""

    points: torch.Tensor          # (Σ n, 2) control points, in em
    offsets: torch.Tensor         # (B + 1,) rows of each contour
    owner: torch.Tensor           # (Σ n,) the character each row belongs to
    pen: torch.Tensor             # (C,) each character's pen position along the line
    advance: torch.Tensor         # (C,) each character's advance width


def read_word(font: Path, text: str, size: float = 1.0) -> Word:
    """Each character's contours at its own origin, and the advances that lay them out."""
    from fontTools.ttLib import TTFont

    points, counts, owner, advance = [], [], [], []
    with TTFont(font, lazy=True) as tt:
        cmap, hmtx = tt.getBestCmap(), tt["hmtx"]
        scale = size / tt["head"].unitsPerEm
        for i, char in enumerate(text):
            for contour in torcharc.io.glyph_contours(tt, char, size=size, dtype=F64):
                points.append(contour.control_points)
                counts.append(contour.control_points.shape[0])
                owner.append(torch.full((counts[-1],), i))
            advance.append(hmtx[cmap.get(ord(char), ".notdef")][0] * scale)
    advance = torch.tensor(advance, dtype=F64)
    offsets = torch.cumsum(torch.tensor([0, *counts]), 0)
    return Word(torch.cat(points), offsets, torch.cat(owner),
                torch.cumsum(advance, 0) - advance, advance)


def place_along(word: Word, path: torcharc.Curve, start: float):
    """The word's letters on ``path``, the text starting at distance ``start``.

    Letter ``i``'s midpoint goes to the path point at distance ``start + pen_i + advance_i/2``
    and the letter turns to the tangent there: ``x -> P + (x - advance_i/2)·T + y·N``.
    Returns the placed contours (one ragged batch of closed quadratic splines) and the
    anchor points ``(C, 2)``.
    """
    s = start + word.pen + word.advance / 2                             # (C,)
    t = torcharc.invert(path, s)                                        # one call
    anchor, velocity = path(t), path.velocity(t)                        # (C, 2)
    tangent = velocity / velocity.norm(dim=-1, keepdim=True)
    normal = torch.stack([-tangent[:, 1], tangent[:, 0]], -1)
    i = word.owner
    x = word.points[:, :1] - word.advance[i, None] / 2
    y = word.points[:, 1:]
    placed = anchor[i] + x * tangent[i] + y * normal[i]                 # (Σ n, 2)
    return torcharc.BezierSpline.from_packed(placed, word.offsets, degree=2, closed=True), anchor


def text_path() -> torcharc.CatmullRom:
    """A wave to write on (centripetal Catmull–Rom through seven points), in em."""
    waypoints = torch.tensor([[0.0, 0.0], [3.5, 1.8], [7.0, 0.4], [10.5, -1.2], [14.0, -0.2],
                              [17.5, 1.6], [21.0, 0.6]], dtype=F64)
    return torcharc.CatmullRom(waypoints)


# ---------------------------------------------------------------------------- 3. trace
def read_drawing(file: Path):
    """The drawing's paths with ``y`` up (SVG's ``y`` points down, glTF's up)."""
    flip = torch.tensor([1.0, -1.0], dtype=F64)
    paths = torcharc.io.svg_file_segments(file, dtype=F64)
    return torcharc.io.as_batch([dataclasses.replace(p, control_points=p.control_points * flip)
                                 for p in paths])


def trace(drawing, duration: float, fps: float) -> torcharc.Animation:
    """Every path drawn at one constant speed: the longest takes ``duration`` seconds."""
    speed = float(torcharc.arc_length(drawing).max()) / duration
    return torcharc.animate(drawing, torcharc.ConstantSpeed(speed), fps=fps)


# ---------------------------------------------------------------------------- pictures
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _outline_patch(curve, spacing: float, **style):
    """The contours of ``curve`` as one filled matplotlib path (holes by winding)."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    vertices, codes = [], []
    for points, _ in torcharc.sample_constant_speed(curve, spacing=spacing).split():
        p = points.numpy()
        vertices += [*p, p[0]]
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(p) - 1) + [MplPath.CLOSEPOLY]
    return PathPatch(MplPath(vertices, codes), **style)


def draw_dots(letters, samples, path: Path, dpi: int) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 2.6))
    ax.add_patch(_outline_patch(letters, 0.004, facecolor="#e8eaf6", edgecolor="#9fa8da",
                                lw=0.6))
    p = samples.points.numpy()
    ax.scatter(p[:, 0], p[:, 1], s=5, color="#283593", zorder=3, linewidths=0)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.axis("off")
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def draw_along(path_curve, placements, path: Path, dpi: int) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 2.4))
    line = path_curve(torch.linspace(0, 1, 400, dtype=F64)).numpy()
    ax.plot(line[:, 0], line[:, 1], color="#9e9e9e", lw=1)
    for k, (letters, anchors) in enumerate(placements):
        last = k == len(placements) - 1
        ax.add_patch(_outline_patch(letters, 0.004, facecolor="#283593" if last else "#c5cae9",
                                    edgecolor="none", zorder=2 + k))
        a = anchors.numpy()
        ax.scatter(a[:, 0], a[:, 1], s=6, color="#e53935" if last else "#ef9a9a",
                   zorder=10, linewidths=0)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.axis("off")
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def draw_trace(drawing, animation, path: Path, dpi: int) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.4, 4.5))
    line = drawing(torch.linspace(0, 1, 600, dtype=F64)).numpy()          # (B, 600, 2)
    for p in line:
        ax.plot(p[:, 0], p[:, 1], color="#bdbdbd", lw=0.8)
    frames = animation.positions.numpy()                                  # (B, F, 2)
    when = animation.tau.numpy()
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(plt.get_cmap("plasma")(torch.linspace(0, 0.85, 256).numpy()))
    for p in frames:
        dots = ax.scatter(p[:, 0], p[:, 1], c=when, cmap=cmap, vmin=0, vmax=when[-1], s=7,
                          linewidths=0, zorder=3)
    fig.colorbar(dots, ax=ax, shrink=0.7, label="time τ (s) of each frame")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.axis("off")
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


# ---------------------------------------------------------------------------- main
def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--word", default="torcharc", help="the text of the dots picture")
    p.add_argument("--along", default="along a curve", help="the text moved along the path")
    p.add_argument("--spacing", type=float, default=0.025,
                   help="distance between the dots, in em")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second of the trace")
    p.add_argument("--duration", type=float, default=4.0,
                   help="seconds the trace's longest path takes")
    p.add_argument("--output", default="text_outlines", help="folder for the files written")
    p.add_argument("--dpi", type=int, default=110)
    p.add_argument("--quick", action="store_true",
                   help="a tiny run: " + " ".join(f"--{k} {v}" for k, v in QUICK.items()))
    if p.parse_known_args(argv)[0].quick:
        p.set_defaults(**QUICK)
    return p.parse_args(argv)


def main(argv=None) -> dict:
    """Write the three pictures and the glTF file; returns what was measured (also printed)."""
    args = parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    result: dict = {}

    # 1. Equal-distance dots around every letter: one ragged batch, one call.
    letters = torcharc.io.read_glyphs(font_path(), args.word, size=1.0, dtype=F64)
    dots, h = equal_dots(letters, args.spacing)
    result["contours"] = len(letters)
    result["dots"] = int(dots.offsets[-1])
    result["dots_spacing_error"] = spacing_error(letters, dots, h)
    draw_dots(letters, dots, out / "dots.png", args.dpi)
    print(f"{args.word!r}: {len(letters)} contours, {result['dots']} dots about "
          f"{args.spacing} em apart; spacing error {result['dots_spacing_error']:.1e} of "
          f"each contour's length")

    # 2. The text along a path, at three moments of its motion.
    word = read_word(font_path(), args.along)
    path = text_path()
    room = float(torcharc.arc_length(path)) - float(word.advance.sum())
    placements = [place_along(word, path, start=f * room) for f in (0.0, 0.5, 1.0)]
    moved, anchors = placements[-1]
    alone = torcharc.BezierSpline.from_packed(word.points, word.offsets, degree=2, closed=True)
    result["along_length_change"] = float(
        (torcharc.arc_length(moved) / torcharc.arc_length(alone) - 1).abs().max())
    result["anchors"] = anchors
    draw_along(path, placements, out / "along.png", args.dpi)
    print(f"{args.along!r}: {len(moved)} contours placed along the path "
          f"(lengths kept to {result['along_length_change']:.1e})")

    # 3. A drawing traced at constant speed, exported to glTF.
    drawing = read_drawing(logo_path())
    animation = trace(drawing, args.duration, args.fps)
    result["paths"] = len(drawing)
    result["animation"] = animation
    result["gltf"] = torcharc.io.save_gltf(animation, out / "trace.glb")
    draw_trace(drawing, animation, out / "trace.png", args.dpi)
    print(f"{logo_path().name}: {len(drawing)} paths traced in {animation.tau.shape[0]} frames "
          f"-> {result['gltf']}")
    result["figures"] = [out / name for name in ("dots.png", "along.png", "trace.png")]
    print(f"wrote {', '.join(str(f) for f in result['figures'])} in "
          f"{time.perf_counter() - start:.1f} s")
    return result


if __name__ == "__main__":
    main()
