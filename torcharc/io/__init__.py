"""Curves in and out of files: SVG paths and documents, font glyphs, glTF animation, and
torcharc's own ``.npz``/JSON/CSV formats for animations, samples and control points.

Each format's library is an optional extra imported only when its function is called:
``torch-arclength[svg]`` (svgelements), ``torch-arclength[fonts]`` (fontTools),
``torch-arclength[gltf]`` (pygltflib). Readers return one ragged batch with a curve per
subpath or contour ([`as_batch`][torcharc.io.as_batch]); the per-curve data
([`CurveData`][torcharc.io.CurveData]) is available from the ``*_segments`` and
``glyph_contours`` functions.
"""

from ._batch import CurveData, as_batch
from .control_points import curve_from_points, load_control_points
from .fonts import glyph_contours, read_glyphs
from .gltf import save_gltf
from .samples import SAMPLES_SCHEMA, load_samples, save_samples, write_samples_csv
from .schema import ANIMATION_SCHEMA, SCHEMA_VERSION, load_animation, save_animation
from .staging import staged_outputs
from .svg import read_svg, svg_file_segments, svg_path, svg_segments

__all__ = [
    "ANIMATION_SCHEMA",
    "SAMPLES_SCHEMA",
    "SCHEMA_VERSION",
    "load_animation",
    "load_control_points",
    "load_samples",
    "save_animation",
    "save_samples",
    "staged_outputs",
    "write_samples_csv",
    "CurveData",
    "as_batch",
    "curve_from_points",
    "glyph_contours",
    "read_glyphs",
    "read_svg",
    "save_gltf",
    "svg_file_segments",
    "svg_path",
    "svg_segments",
]
