"""Previews with matplotlib: the lurch of constant-``t`` motion and its cure, as pictures.

matplotlib (and Pillow for GIFs) are imported when a function here is called, never when
``torcharc`` is imported; install them with ``pip install 'torch-arclength[plot]'``. Figures are
built on matplotlib's object API (no ``pyplot``, no global backend change), so they work
headless; save them with ``fig.savefig(path)``.

- [`plot_sampling`][torcharc.plot.plot_sampling]: the path with equal-time dots, constant ``t``
  beside constant speed.
- [`plot_speeds`][torcharc.plot.plot_speeds]: apparent speed over time for both.
- [`plot_samples`][torcharc.plot.plot_samples]: samples already taken (``n`` per curve, or
  a count per curve from ``spacing=`` on a ragged batch) on their paths, and the gaps
  between neighbours.
- [`save_glide_gif`][torcharc.plot.save_glide_gif]: an animated GIF of both followers side by side.
- [`save_animation_gif`][torcharc.plot.save_animation_gif]: an animated GIF of any
  [`Animation`][torcharc.Animation].

Curves in 3-D are drawn on 3-D axes; curves in more dimensions by their first two
coordinates. Every curve of a batch is drawn, also of a ragged batch (curves of different
sizes, a [`RaggedCurve`][torcharc.RaggedCurve]).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from ._progress import progress as _progress_bar
from ._queries import check_curve
from ._validation import check_bool, check_positive_int
from .curves.base import Curve
from .diagnostics.speeds import compare_speeds
from .motion.animation import Animation
from .reparam import ConstantSpeedSamples, PackedSamples

Tensor = torch.Tensor

__all__ = ["plot_samples", "plot_sampling", "plot_speeds", "save_animation_gif",
           "save_glide_gif"]

_COLOURS = ("#d62728", "#1f77b4")                 # constant t, constant speed
_LABELS = ("constant t", "constant speed")


def _matplotlib():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:                       # pragma: no cover - depends on the env
        raise ImportError("torcharc.plot needs matplotlib: pip install 'torch-arclength[plot]'"
                          ) from err
    return Figure, FigureCanvasAgg


def _flat(x: Tensor, dims: int) -> Tensor:
    """``(*batch, N, k)`` -> ``(B, N, k)`` on the CPU as float64 (detached)."""
    x = x.detach().to("cpu", torch.float64)
    return x.reshape(-1, *x.shape[x.ndim - dims:])


def _axes(fig, position, dim: int, to_scale: bool = True):
    if dim == 3:
        return fig.add_subplot(*position, projection="3d")
    ax = fig.add_subplot(*position)
    if to_scale:
        ax.set_aspect("equal", adjustable="datalim")
    else:
        ax.set_ylabel("(stretched)")
    return ax


def _layout(path: Tensor, dim: int, panel: float = 4.5) -> tuple[int, int, tuple, bool]:
    """``(rows, cols, figsize, to_scale)``: two panels in a row, or stacked and stretched
    across for a path more than four times as wide as high (where equal axes would show
    a thin line)."""
    if dim == 3:
        return 1, 2, (2 * panel + 1, panel), True
    span = (path[..., :2].amax((0, 1)) - path[..., :2].amin((0, 1))).clamp(min=1e-12)
    if float(span[0] / span[1]) > 4.0:
        return 2, 1, (2 * panel, panel + 1.0), False
    return 1, 2, (2 * panel + 1, panel), True


def _coords(points: Tensor, dim: int) -> list[Tensor]:
    return [points[..., i] for i in range(3 if dim == 3 else 2)]


def _draw_path(ax, path: Tensor, dim: int, **kw) -> None:
    for curve in path:
        ax.plot(*_coords(curve, dim), color="0.6", lw=1.2, **kw)


def _samples(curve: Curve, num: int, method, table, options):
    comparison = compare_speeds(curve, num, method=method, table=table, **options)
    dense = curve(torch.linspace(0, 1, 600, dtype=curve.dtype, device=curve.device))
    return comparison, dense, curve(comparison.t_constant_t), curve(comparison.t_constant_speed)


def plot_sampling(curve: Curve, num: int = 21, *, method="table", table=None, fig=None,
                  surge: bool = True, **options):
    """The path with ``num`` equal-time dots: constant ``t`` (left) and constant speed (right).

    Dots that bunch up on the left are frames where a constant-``t`` animation crawls; the
    right panel's dots are equally spaced along the path. With ``surge`` the titles give
    the surge ratio (max/min apparent speed over the ``num`` frames) of each.

    Args:
        curve: any [`Curve`][torcharc.Curve] (``D >= 2``).
        num: dots per curve, ``>= 2``.
        method, table, **options: inversion method for the constant-speed dots.
        fig: a matplotlib ``Figure`` to draw into (default: a new one; the panels are
            side by side and to scale, or stacked and stretched vertically when the path
            is more than four times as wide as high).
        surge: give the surge ratios in the titles.

    Returns:
        the ``matplotlib.figure.Figure``.

    Raises:
        TypeError: ``curve`` is not a Curve; ``surge`` is not a bool.
        ValueError: a curve with ``D < 2``, ``num < 2``.
        ImportError: matplotlib is not installed.
    """
    check_curve(curve)
    check_bool("surge", surge)
    if curve.dim < 2:
        raise ValueError(f"plot_sampling needs a curve with D >= 2, got dim = {curve.dim}")
    Figure, _ = _matplotlib()
    comparison, dense, dots_t, dots_s = _samples(curve, num, method, table, options)
    path = _flat(dense, 2)
    rows, cols, size, to_scale = _layout(path, curve.dim)
    fig = fig if fig is not None else Figure(figsize=size, layout="constrained")
    for i, (dots, ratio) in enumerate(((dots_t, comparison.surge_constant_t),
                                       (dots_s, comparison.surge_constant_speed))):
        ax = _axes(fig, (rows, cols, i + 1), curve.dim, to_scale)
        _draw_path(ax, path, curve.dim)
        for d in _flat(dots, 2):
            ax.plot(*_coords(d, curve.dim), "o", color=_COLOURS[i], ms=5, alpha=0.8)
        title = f"{_LABELS[i]}: {num} frames"
        if surge:
            title += f", speed max/min = {float(ratio.detach().max()):.2f}"
        ax.set_title(title)
    fig.suptitle("equal time steps along the path")
    return fig


def plot_speeds(curve: Curve, num_frames: int = 200, *, duration: float = 1.0,
                method="table", table=None, fig=None, **options):
    """Apparent speed over time of a constant-``t`` and a constant-speed animation.

    Both cover the curve in ``duration`` seconds; speeds are arc length per frame interval
    over its time step
    ([`apparent_speed`][torcharc.diagnostics.apparent_speed]), the constant speed is
    ``L / duration``.

    Args:
        curve: any [`Curve`][torcharc.Curve].
        num_frames: frames per animation, ``>= 2``.
        duration: seconds.
        method, table, **options: inversion method for the constant-speed frames.
        fig: a matplotlib ``Figure`` (default: a new 8×4 in one).

    Returns:
        the ``matplotlib.figure.Figure``.

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: ``num_frames < 2``, ``duration <= 0``.
        ImportError: matplotlib is not installed.
    """
    check_curve(curve)
    Figure, _ = _matplotlib()
    c = compare_speeds(curve, num_frames, duration=duration, method=method, table=table,
                       **options)
    fig = fig if fig is not None else Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    tau = c.tau.detach().cpu().double()
    mid = 0.5 * (tau[1:] + tau[:-1])
    for i, speeds in enumerate((c.constant_t, c.constant_speed)):
        for k, v in enumerate(_flat(speeds, 1)):
            ax.plot(mid, v, color=_COLOURS[i], lw=1.6, label=_LABELS[i] if k == 0 else None)
    ax.set_xlabel("time τ (s)")
    ax.set_ylabel("speed (length / s)")
    ax.set_ylim(bottom=0)
    worst_t = float(c.surge_constant_t.detach().max())
    worst_s = float(c.surge_constant_speed.detach().max())
    ax.set_title(f"speed max/min: constant t {worst_t:.2f}, constant speed {worst_s:.4f} "
                 f"(method {c.method!r})")
    ax.legend()
    return fig


def _packed_rows(samples) -> tuple[Tensor, Tensor]:
    """Samples as packed rows ``(Σ n_b, D)`` (float64, CPU) and counts ``(B,)``."""
    if isinstance(samples, PackedSamples):
        points = samples.points.detach().to("cpu", torch.float64)
        counts = samples.offsets.detach().cpu().diff()
        if points.ndim != 2 or int(counts.sum()) != points.shape[0]:
            raise ValueError(f"samples.points must be (Σ n_b, D) with Σ n_b = offsets[-1] = "
                             f"{int(counts.sum())}, got shape {tuple(points.shape)}")
        return points, counts
    if isinstance(samples, ConstantSpeedSamples):
        if samples.points.ndim < 2:
            raise ValueError(f"samples.points must be (*batch, n, D), got shape "
                             f"{tuple(samples.points.shape)}")
        points = _flat(samples.points, 2)                                   # (B, n, D)
        counts = torch.full((points.shape[0],), points.shape[1], dtype=torch.int64)
        return points.reshape(-1, points.shape[-1]), counts
    raise TypeError(f"samples must be ConstantSpeedSamples or PackedSamples (what "
                    f"sample_constant_speed returns), got {type(samples).__name__}")


def _gaps(points: Tensor, counts: Tensor) -> Tensor:
    """Chords ``‖p_{k+1} - p_k‖`` between neighbours of the same curve, packed
    ``(Σ max(n_b - 1, 0),)`` (one pass over every row, none across two curves)."""
    owner = torch.repeat_interleave(torch.arange(counts.shape[0]), counts)
    same = owner[1:] == owner[:-1]
    return torch.linalg.vector_norm(points.diff(dim=0), dim=-1)[same]


def plot_samples(samples, curve: Curve | None = None, *, max_curves: int = 64, fig=None):
    """Samples already taken, as dots on their paths (left), and the gap between each
    sample and the next (right).

    Takes what [`sample_constant_speed`][torcharc.sample_constant_speed] returns:
    [`ConstantSpeedSamples`][torcharc.ConstantSpeedSamples] (``n`` points per curve) or
    [`PackedSamples`][torcharc.PackedSamples] (a count per curve, from ``spacing=`` on a
    ragged batch). Samples equally spaced in arc length have gaps that are equal up to the
    chord/arc difference in turns (a flat line at about ``spacing`` per curve).

    Each drawn curve gets one line on the right panel (its gaps against their index ``k``,
    none for a curve of one sample) and on the left its path (when ``curve`` is given, in
    grey) and one line of dots; colours cycle with the curve.

    Args:
        samples: the points to draw.
        curve: the sampled [`Curve`][torcharc.Curve] (as many curves as ``samples``), drawn
            under the dots; optional.
        max_curves: draw the first ``max_curves`` curves only.
        fig: a matplotlib ``Figure`` to draw into (default: a new one).

    Returns:
        the ``matplotlib.figure.Figure``.

    Raises:
        TypeError: ``samples`` is neither kind of samples; ``curve`` is not a Curve.
        ValueError: points with ``D < 2``; packed points that do not match their offsets;
            a ``curve`` with another number of curves; ``max_curves < 1``.
        ImportError: matplotlib is not installed.

    Shape:
        - ``samples.points``: ``(*batch, n, D)`` or packed ``(Σ n_b, D)``.
    """
    points, counts = _packed_rows(samples)
    max_curves = check_positive_int("max_curves", max_curves)
    dim = points.shape[-1]
    if dim < 2:
        raise ValueError(f"plot_samples needs points with D >= 2, got D = {dim}")
    paths = None
    if curve is not None:
        check_curve(curve)
        if curve.batch_shape.numel() != counts.shape[0]:
            raise ValueError(f"curve has {curve.batch_shape.numel()} curve(s) (batch shape "
                             f"{tuple(curve.batch_shape)}) but samples has {counts.shape[0]}")
        dense = torch.linspace(0, 1, 600, dtype=curve.dtype, device=curve.device)
        paths = _flat(curve(dense), 2)
    Figure, _ = _matplotlib()
    fig = fig if fig is not None else Figure(figsize=(10, 4.5), layout="constrained")
    ax, right = _axes(fig, (1, 2, 1), dim), fig.add_subplot(1, 2, 2)
    gaps = _gaps(points, counts).split((counts - 1).clamp(min=0).tolist())
    shown = min(max_curves, counts.shape[0])
    for b, (rows, gap) in enumerate(zip(points.split(counts.tolist()), gaps, strict=True)):
        if b == shown:
            break
        colour = f"C{b % 10}"
        if paths is not None:
            ax.plot(*_coords(paths[b], dim), color="0.6", lw=1.2, zorder=1)
        ax.plot(*_coords(rows, dim), "o", color=colour, ms=4, zorder=3)
        right.plot(torch.arange(gap.shape[0]), gap, color=colour, lw=1.4)
    ax.set_title(f"{shown} of {counts.shape[0]} curve(s), {int(counts[:shown].sum())} samples")
    right.set_xlabel("sample k")
    right.set_ylabel("gap ‖p[k+1] - p[k]‖")
    right.set_ylim(bottom=0)
    right.set_title("gap between neighbours")
    return fig


def _write_gif(frames: list, path: Path, fps: float) -> Path:
    try:
        from PIL import Image
    except ImportError as err:                       # pragma: no cover - depends on the env
        raise ImportError("saving GIFs needs Pillow: pip install 'torch-arclength[plot]'") from err
    images = [Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE, colors=64)
              for f in frames]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=max(20, round(1000 / fps)), disposal=2)
    return path


def _render(fig, canvas, markers: list, tracks: list[Tensor], dim: int, count: int,
            progress: bool) -> list:
    """Move each marker along its track ``(B, F, k)`` and grab ``count`` RGB frames.

    The static picture is drawn once; each frame restores it and draws only the markers
    (blitting), which is many times faster than redrawing the figure.
    """
    import numpy as np

    for marker in markers:
        marker.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    steps = range(count)
    if progress:
        steps = _progress_bar(steps, desc="rendering GIF", unit="frame", leave=False)
    for f in steps:
        canvas.restore_region(background)
        for marker, track in zip(markers, tracks, strict=True):
            xyz = _coords(track[:, f], dim)
            if dim == 3:
                marker.set_data_3d(*xyz)
            else:
                marker.set_data(*xyz)
            marker.axes.draw_artist(marker)
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames


def save_glide_gif(curve: Curve, path: str | os.PathLike, *, num_frames: int = 60,
                   fps: float = 20.0, method="table", table=None, dpi: int = 80,
                   progress: bool = False, **options) -> Path:
    """An animated GIF of two followers, one stepping ``t`` and one at constant speed.

    Args:
        curve: any [`Curve`][torcharc.Curve] (``D >= 2``).
        path: output ``.gif``; parent folders are created.
        num_frames: frames of the loop, ``>= 2``.
        fps: playback rate.
        method, table, **options: inversion method for the constant-speed follower.
        dpi: resolution (the frames are about 8 in wide).
        progress: show a progress bar while rendering (when tqdm is installed and standard
            error is a terminal; otherwise the GIF is written without one).

    Returns:
        the path written.

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: a curve with ``D < 2``, ``num_frames < 2``.
        ImportError: matplotlib or Pillow is not installed.
    """
    check_curve(curve)
    if curve.dim < 2:
        raise ValueError(f"save_glide_gif needs a curve with D >= 2, got dim = {curve.dim}")
    Figure, Canvas = _matplotlib()
    comparison, dense, dots_t, dots_s = _samples(curve, num_frames, method, table, options)
    path_pts = _flat(dense, 2)
    rows, cols, size, to_scale = _layout(path_pts, curve.dim, panel=4.0)
    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    canvas = Canvas(fig)
    markers, tracks = [], []
    for i, dots in enumerate((dots_t, dots_s)):
        ax = _axes(fig, (rows, cols, i + 1), curve.dim, to_scale)
        _draw_path(ax, path_pts, curve.dim)
        track = _flat(dots, 2)
        (marker,) = ax.plot(*_coords(track[:, 0], curve.dim), "o", color=_COLOURS[i], ms=9)
        ax.set_title(_LABELS[i])
        markers.append(marker)
        tracks.append(track)
    frames = _render(fig, canvas, markers, tracks, curve.dim, num_frames, progress)
    return _write_gif(frames, Path(path), fps)


def save_animation_gif(animation: Animation, path: str | os.PathLike, *,
                       fps: float | None = None, max_curves: int = 16, dpi: int = 80,
                       progress: bool = False) -> Path:
    """An animated GIF of the followers of an [`Animation`][torcharc.Animation].

    Each frame shows every path (drawn from the frames' positions) and a dot per follower.

    Args:
        animation: the frames, e.g. from [`torcharc.animate`][torcharc.animate].
        path: output ``.gif``; parent folders are created.
        fps: playback rate (default the animation's).
        max_curves: draw at most this many curves of the batch.
        dpi: resolution of the 5×5 in frames.
        progress: show a progress bar while rendering (when tqdm is installed and standard
            error is a terminal; otherwise the GIF is written without one).

    Returns:
        the path written.

    Raises:
        TypeError: ``animation`` is not an Animation.
        ValueError: an animation with ``D < 2``.
        ImportError: matplotlib or Pillow is not installed.
    """
    if not isinstance(animation, Animation):
        raise TypeError(f"animation must be an Animation, got {type(animation).__name__}")
    dim = animation.dim
    if dim < 2:
        raise ValueError(f"save_animation_gif needs positions with D >= 2, got D = {dim}")
    Figure, Canvas = _matplotlib()
    fig = Figure(figsize=(5, 5), dpi=dpi, layout="constrained")
    canvas = Canvas(fig)
    track = _flat(animation.positions, 2)[:max_curves]
    ax = _axes(fig, (1, 1, 1), dim, _layout(track, dim)[3])
    for curve in track:
        ax.plot(*_coords(curve, dim), color="0.6", lw=1.0)
    (marker,) = ax.plot(*_coords(track[:, 0], dim), "o", color=_COLOURS[1], ms=7)
    ax.set_title(f"{animation.num_frames} frames at {animation.fps:g} fps ({animation.mode})")
    frames = _render(fig, canvas, [marker], [track], dim, animation.num_frames, progress)
    return _write_gif(frames, Path(path), fps or animation.fps)
