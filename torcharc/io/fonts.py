"""Font glyph outlines in: one closed Bezier path per contour, laid out by the advances.

Outlines are read through fontTools (extra ``torch-arclength[fonts]``): TrueType ``glyf``
quadratics (implied on-curve points made explicit by fontTools' pen protocol, composite
glyphs decomposed) and CFF/CFF2 cubics alike.
"""

from __future__ import annotations

import os
from typing import IO

import numpy as np
import torch

from ._batch import CurveData, as_batch
from ._pieces import assemble, polynomial

__all__ = ["glyph_contours", "read_glyphs"]


def _fonttools():
    try:
        from fontTools.pens.basePen import BasePen
        from fontTools.ttLib import TTFont
    except ImportError as err:              # pragma: no cover - depends on the environment
        raise ImportError("reading fonts needs fontTools: pip install 'torch-arclength[fonts]'"
                          ) from err
    return BasePen, TTFont


def _pen_class(base):
    class OutlinePen(base):
        """Collects each contour's exact pieces (font units)."""

        def __init__(self, glyph_set) -> None:
            super().__init__(glyph_set)
            self.contours: list[tuple[list[np.ndarray], bool]] = []
            self._pieces: list[np.ndarray] = []
            self._start = None

        def _moveTo(self, pt) -> None:
            self._pieces, self._start = [], pt

        def _lineTo(self, pt) -> None:
            self._pieces.append(polynomial(self._getCurrentPoint(), pt))

        def _qCurveToOne(self, pt1, pt2) -> None:
            self._pieces.append(polynomial(self._getCurrentPoint(), pt1, pt2))

        def _curveToOne(self, pt1, pt2, pt3) -> None:
            self._pieces.append(polynomial(self._getCurrentPoint(), pt1, pt2, pt3))

        def _closePath(self) -> None:
            current = self._getCurrentPoint()
            if current is not None and tuple(current) != tuple(self._start):
                self._pieces.append(polynomial(current, self._start))
            self.contours.append((self._pieces, True))
            self._pieces = []

        def _endPath(self) -> None:
            self.contours.append((self._pieces, False))
            self._pieces = []

    return OutlinePen


def glyph_contours(font, text: str, *, size: float | None = None,
                   dtype: torch.dtype | None = None,
                   device: torch.device | str | None = None) -> list[CurveData]:
    """The contours of a line of text as per-curve data (see
    [`read_glyphs`][torcharc.io.read_glyphs])."""
    BasePen, TTFont = _fonttools()
    if not isinstance(text, str):
        raise TypeError(f"text must be a string, got {type(text).__name__}")
    if size is not None:
        if isinstance(size, bool) or not isinstance(size, (int, float)) or not (
                np.isfinite(size) and size > 0):
            raise ValueError(f"size must be a finite number > 0 (the em size), got {size!r}")
    if isinstance(font, TTFont):
        return _layout(font, text, size, BasePen, dtype, device)
    if isinstance(font, (str, os.PathLike)):
        with TTFont(os.fspath(font), lazy=True) as tt:      # closes the file it opened
            return _layout(tt, text, size, BasePen, dtype, device)
    if hasattr(font, "read"):                               # the caller's file stays open
        return _layout(TTFont(font, lazy=True), text, size, BasePen, dtype, device)
    raise TypeError(f"font must be a path, a binary file object or a fontTools TTFont, got "
                    f"{type(font).__name__}")


def _layout(tt, text: str, size: float | None, base_pen, dtype, device) -> list[CurveData]:
    """Draw each character's glyph of ``tt`` at its pen position (see ``read_glyphs``)."""
    glyph_set = tt.getGlyphSet()
    cmap = tt.getBestCmap() or {}
    missing = tt.getGlyphOrder()[0]                 # .notdef, drawn for unmapped characters
    metrics = tt["hmtx"]
    hhea = tt["hhea"]
    upm = float(tt["head"].unitsPerEm)
    line_height = hhea.ascent - hhea.descent + hhea.lineGap
    scale = 1.0 if size is None else float(size) / upm
    pen_class = _pen_class(base_pen)
    degree = 2 if "glyf" in tt else 3               # the outline format's own degree

    out: list[CurveData] = []
    x = y = 0.0
    for char in text:
        if char == "\n":
            x, y = 0.0, y - line_height
            continue
        name = cmap.get(ord(char), missing)
        pen = pen_class(glyph_set)
        glyph_set[name].draw(pen)
        matrix = np.array([[scale, 0.0, scale * x], [0.0, scale, scale * y]])
        for pieces, closed in pen.contours:
            data = assemble(pieces, closed, degree=degree, scale=upm, matrix=matrix,
                            dtype=dtype, device=device)
            if data is not None:
                out.append(data)
        x += metrics[name][0]
    return out


def read_glyphs(font: str | os.PathLike | IO, text: str, *, size: float | None = None,
                dtype: torch.dtype | None = None, device: torch.device | str | None = None):
    """Closed curves of the glyph outlines of a line of text, one per contour.

    Each character's glyph (the font's ``.notdef`` for a character it lacks) is drawn by
    fontTools and placed by the horizontal advances of the font's ``hmtx`` table, without
    kerning; ``"\\n"`` starts a new line one ``hhea`` line height (ascent - descent + line
    gap) lower. Coordinates are font units, ``y`` up, the first baseline at ``y = 0``, or,
    with ``size``, scaled so that one em measures ``size``. Every contour of a TrueType font
    becomes a closed path of degree 2, of a CFF font one of degree 3 (lines, and a CFF
    font's quadratics if any, raised exactly), so one font gives one degree. Zero-length
    contours (a lone point) are left out.

    Args:
        font: a ``.ttf``/``.otf`` file path, a binary file object, or a fontTools ``TTFont``.
        text: the characters to lay out.
        size: the em size in output units (default: font units).
        dtype, device: of the curves (default ``torch.get_default_dtype()``, CPU).

    Returns:
        one ragged batch of closed [`BezierSpline`][torcharc.BezierSpline] curves (see
            [`as_batch`][torcharc.io.as_batch]), character by character in the glyphs' contour
            order; ``None`` when the text draws nothing.

    Raises:
        ImportError: fontTools is not installed (``pip install 'torch-arclength[fonts]'``).
        TypeError: ``font`` or ``text`` of the wrong kind.
        ValueError: ``size`` not a finite number ``> 0``.

    Example:
        >>> import matplotlib
        >>> path = f"{matplotlib.get_data_path()}/fonts/ttf/DejaVuSans.ttf"
        >>> contours = torcharc.io.read_glyphs(path, "Bo", size=1.0)
        >>> len(contours), all(c.closed for c in contours)            # B: 3, o: 2
        (5, True)
    """
    return as_batch(glyph_contours(font, text, size=size, dtype=dtype, device=device))
