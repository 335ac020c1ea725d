"""Curves from any file torcharc reads, held per curve so that any run of them can be built.

A [`CurveFile`][torcharc.io.curve_file.CurveFile] holds what a file gave, control points,
SVG subpaths or glyph contours, one item per curve, and builds the whole batch or a run of
it on demand; [`CurveFile.animate`][torcharc.io.curve_file.CurveFile.animate] animates a
large file a chunk of curves at a time. This is how the command line reads its inputs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from .._progress import progress as progress_bar
from .._validation import check_positive_int
from ..curves.base import Curve
from ..entry import arc_length
from ._batch import CurveData, as_batch
from .control_points import POINTS_EXTENSIONS, curve_from_points

__all__ = ["FONT_EXTENSIONS", "SVG_EXTENSIONS", "CurveFile", "file_kind"]

SVG_EXTENSIONS = (".svg",)
FONT_EXTENSIONS = (".ttf", ".otf", ".woff", ".woff2")


def file_kind(path: str | os.PathLike) -> str:
    """``"points"``, ``"svg"`` or ``"font"``: what ``path``'s extension says it holds.

    Raises:
        ValueError: an extension torcharc does not read; the message starts with the file.
    """
    ext = Path(path).suffix.lower()
    for kind, known in (("points", POINTS_EXTENSIONS), ("svg", SVG_EXTENSIONS),
                        ("font", FONT_EXTENSIONS)):
        if ext in known:
            return kind
    every = POINTS_EXTENSIONS + SVG_EXTENSIONS + FONT_EXTENSIONS
    raise ValueError(f"{path}: unknown extension {ext!r}; use {', '.join(every[:-1])} or "
                     f"{every[-1]}")


class CurveFile:
    """The curves of one file, one item per curve, built into curves on demand.

    Make one with [`of_points`][torcharc.io.curve_file.CurveFile.of_points],
    [`of_svg`][torcharc.io.curve_file.CurveFile.of_svg] or
    [`of_glyphs`][torcharc.io.curve_file.CurveFile.of_glyphs].

    Args:
        items: the per-curve data, ``B`` of it (sliced to build a run of curves).
        build: makes a curve of batch ``(k,)`` from ``k`` items.
        single: the file holds one curve without a batch (a ``.npy`` of shape ``(n, D)``):
            [`curve`][torcharc.io.curve_file.CurveFile.curve] and
            [`animate`][torcharc.io.curve_file.CurveFile.animate] drop the batch.
    """

    def __init__(self, items: Sequence, build: Callable[[Sequence], Curve], *,
                 single: bool = False) -> None:
        if len(items) < 1:
            raise ValueError("a CurveFile needs at least one curve")
        self.items, self.build, self.single = items, build, single

    @classmethod
    def of_points(cls, points, family: str = "catmull-rom", *,
                  dtype: torch.dtype = torch.float64, **options) -> CurveFile:
        """Control points as [`load_control_points`][torcharc.io.load_control_points]
        gives them, as curves of ``family`` with ``options``
        ([`curve_from_points`][torcharc.io.curve_from_points]; its errors are raised here,
        once, for the whole file)."""
        single = not isinstance(points, list) and np.ndim(points) == 2
        items = points[None] if single else points

        def build(run):                          # an array (k, n, D), or k arrays
            return curve_from_points(run, family, dtype=dtype, **options)

        made = cls(items, build, single=single)
        made.curves(0, len(items))                       # every error now, for the file
        return made

    @classmethod
    def of_svg(cls, path: str | os.PathLike, *, flip_y: bool = False,
               dtype: torch.dtype = torch.float64) -> CurveFile:
        """The subpaths of an SVG document ([`read_svg`][torcharc.io.read_svg]).

        Raises:
            ValueError: the document draws no path.
        """
        from .svg import svg_file_segments

        items = svg_file_segments(path, flip_y=flip_y, dtype=dtype)
        if not items:
            raise ValueError(f"{path}: the document holds no path or shape to read")
        return cls(items, as_batch)

    @classmethod
    def of_glyphs(cls, path: str | os.PathLike, text: str, *, size: float | None = None,
                  dtype: torch.dtype = torch.float64) -> CurveFile:
        """The glyph contours of ``text`` in a font ([`read_glyphs`][torcharc.io.read_glyphs]).

        Raises:
            ValueError: the text draws nothing (spaces only, or glyphs without contours).
        """
        from .fonts import glyph_contours

        items = glyph_contours(path, text, size=size, dtype=dtype)
        if not items:
            raise ValueError(f"{path}: the text {text!r} draws no contour in this font")
        return cls(items, as_batch)

    def __len__(self) -> int:
        """The number of curves ``B``."""
        return len(self.items)

    def curves(self, start: int, stop: int) -> Curve:
        """Curves ``start`` to ``stop - 1`` as one batch ``(k,)``."""
        return self.build(self.items[start:stop])

    def curve(self) -> Curve:
        """Every curve of the file: batch ``(B,)``, or no batch for a single curve."""
        return self.build(self.items[0]) if self.single else self.curves(0, len(self))

    def animate(self, profile, *, chunk: int = 256, progress: bool = False, **options):
        """[`animate`][torcharc.animate] every curve, ``chunk`` curves at a time, into one
        [`Animation`][torcharc.Animation] of batch ``(B,)`` (no batch for a single curve).

        Every chunk gets the same number of frames: ``options["num_frames"]`` or, without
        it, one playback cycle of the longest curve of the file.

        Args:
            profile: the speed profile.
            chunk: curves per call of ``animate`` (bounds the memory of one call).
            progress: a progress bar over the chunks (on a terminal, with tqdm).
            **options: of [`animate`][torcharc.animate] (``fps``, ``mode``, ``method``,
                ``frame``, ...).

        Returns:
            the animation.
        """
        from ..motion.animation import Animation, animate
        from ..motion.profiles import Timeline

        chunk = check_positive_int("chunk", chunk)
        if options.get("num_frames") is None:
            whole = self.curves(0, len(self))
            bound = profile.to(dtype=whole.dtype).bind(arc_length(whole))
            options["num_frames"] = Timeline(bound, mode=options.get("mode", "once"),
                                             fps=options.get("fps", 30.0)).frame_count()
        starts = range(0, len(self), chunk)
        items = self.items
        if len(starts) > 1 and len({getattr(c, "closed", False) for c in items}) > 1:
            # A batch of open and closed paths animates as open (Animation.closed is one
            # flag): each closed path joins the chunks as the same path, drawn open.
            items = [_opened(c) for c in items]
        if progress and len(starts) > 1:
            starts = progress_bar(starts, desc="animating", unit="batch")
        anim = Animation.concat([animate(self.build(items[i:i + chunk]), profile, **options)
                                 for i in starts])
        return anim[0] if self.single else anim


def _opened(c: CurveData) -> CurveData:
    """A closed path as the same path, open: its first point repeated at the end."""
    if not c.closed:
        return c
    points = torch.cat([c.control_points, c.control_points[:1]])
    weights = None if c.weights is None else torch.cat([c.weights, c.weights[:1]])
    return CurveData(points, weights, c.degree, False)

