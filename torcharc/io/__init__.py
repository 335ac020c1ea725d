"""Curves in and out of files: SVG paths and documents, font glyphs, glTF animation.

Each format's library is an optional extra imported only when its function is called:
``torcharc[svg]`` (svgelements), ``torcharc[fonts]`` (fontTools), ``torcharc[gltf]``
(pygltflib). Readers return one ragged batch with a curve per subpath or contour
([`as_batch`][torcharc.io.as_batch]); the per-curve data
([`CurveData`][torcharc.io.CurveData]) is available from the ``*_segments`` and
``glyph_contours`` functions.
"""

from ._batch import CurveData, as_batch
from .fonts import glyph_contours, read_glyphs
from .gltf import save_gltf
from .svg import read_svg, svg_file_segments, svg_path, svg_segments

__all__ = [
    "CurveData",
    "as_batch",
    "glyph_contours",
    "read_glyphs",
    "read_svg",
    "save_gltf",
    "svg_file_segments",
    "svg_path",
    "svg_segments",
]
