"""SVG path data and documents in: one exact (rational) Bezier path per subpath.

Parsing is svgelements' (extra ``torch-arclength[svg]``): absolute and relative commands, ``H``/
``V``, smooth ``S``/``T`` and arc radii correction follow the SVG specification there. This
module only converts the parsed segments, exactly: lines and quadratics are raised to the
subpath's degree, and each elliptical arc becomes rational quadratics of at most 90°.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from typing import IO

import numpy as np
import torch

from .._validation import check_bool
from ._batch import CurveData, as_batch
from ._pieces import assemble, conic_arc, polynomial

__all__ = ["read_svg", "svg_file_segments", "svg_path", "svg_segments"]

#: Elements of a document that are read (``<path>`` and the basic shapes).
SHAPES = ("Path", "Rect", "Circle", "Ellipse", "SimpleLine", "Polyline", "Polygon")


def _svgelements():
    try:
        import svgelements
    except ImportError as err:              # pragma: no cover - depends on the environment
        raise ImportError("reading SVG needs svgelements: "
                          "pip install 'torch-arclength[svg]'") from err
    return svgelements


@functools.cache
def _path_class():
    """svgelements' ``Path`` that keeps each arc's own parameters from the path data.

    svgelements converts an arc command to a centre form with a square root of a difference
    that is ill-conditioned for arcs near a half turn (their centres come out wrong by
    1e-8 of the radius); the endpoint parameters it was given are kept here so that the
    centre is computed stably (see `_endpoint_to_center`).
    """
    se = _svgelements()

    class ArcParameterPath(se.Path):
        def arc(self, *arc_args, relative=False, **kwargs):
            first = len(self._segments)
            out = super().arc(*arc_args, relative=relative, **kwargs)
            for k, seg in enumerate(self._segments[first:]):
                rx, ry, rotation, large, sweep = arc_args[6 * k:6 * k + 5]
                seg.torcharc_parameters = (abs(float(rx)), abs(float(ry)), float(rotation),
                                           bool(large), bool(sweep))
            return out

    return ArcParameterPath


def svg_segments(d: str, *, dtype: torch.dtype | None = None,
                 device: torch.device | str | None = None) -> list[CurveData]:
    """The subpaths of SVG path data as per-curve data (see [`svg_path`][torcharc.io.svg_path]).

    Args:
        d: path data, the ``d`` attribute of a ``<path>``.
        dtype, device: of the tensors (default ``torch.get_default_dtype()``, CPU).

    Returns:
        one [`CurveData`][torcharc.io.CurveData] per subpath of positive length.

    Raises:
        TypeError: ``d`` is not a string.
        ValueError: ``d`` is not valid path data (e.g. it does not start with a moveto).
    """
    if not isinstance(d, str):
        raise TypeError(f"d must be a string of SVG path data, got {type(d).__name__}")
    se = _svgelements()
    try:
        path = _path_class()(d)
    except (ValueError, AttributeError, IndexError, TypeError) as err:
        raise ValueError(f"d is not valid SVG path data: {d[:60]!r} ({err or type(err).__name__})"
                         ) from None
    return _subpaths(se, list(path), None, dtype, device)


def svg_path(d: str, *, dtype: torch.dtype | None = None,
             device: torch.device | str | None = None):
    """Curves of SVG path data, one per subpath, exact.

    Each subpath (a moveto and what follows, up to the next moveto) becomes one composite
    Bezier path of a single degree: degree 2 when it has only lines, quadratics and
    elliptical arcs (arcs are rational quadratic pieces of at most 90°, exactly the ellipse;
    lines are raised exactly), 3 when it has cubics (lines, quadratics and arcs raised
    exactly). A subpath closed by ``Z`` is a closed curve (its last segment ends at its
    first point). Zero-length segments and subpaths are left out: they add no length.

    Lengths and distances are those of SVG's ``getTotalLength()`` and
    ``getPointAtLength()``: the arc length of the outline in the path's user units, a
    moveto adding none; the total length of the path is the sum over its subpaths.

    Args:
        d: path data, the ``d`` attribute of a ``<path>`` (e.g. ``"M 0 0 h 10 a 5 5 0 0 1
            0 10 z"``).
        dtype, device: of the curves (default ``torch.get_default_dtype()``, CPU; use
            ``torch.float64`` for lengths to 1e-12).

    Returns:
        one ragged batch of the curves, one per subpath, in order
            (see [`as_batch`][torcharc.io.as_batch]), or ``None`` when there is none.

    Raises:
        ImportError: svgelements is not installed (``pip install 'torch-arclength[svg]'``).
        TypeError: ``d`` is not a string.
        ValueError: ``d`` is not valid path data.

    Example:
        >>> (curve,) = torcharc.io.svg_path("M 0 0 H 10 A 5 5 0 0 1 0 0 Z", dtype=torch.float64)
        >>> round(float(torcharc.arc_length(curve)), 9), curve.closed    # 10 + 5π
        (25.707963268, True)
    """
    return as_batch(svg_segments(d, dtype=dtype, device=device))


def svg_file_segments(file: str | os.PathLike | IO, *, transform: bool = True,
                      flip_y: bool = False, dtype: torch.dtype | None = None,
                      device: torch.device | str | None = None) -> list[CurveData]:
    """The subpaths of every path and basic shape of an SVG document, as per-curve data.

    See [`read_svg`][torcharc.io.read_svg] for the arguments.
    """
    check_bool("flip_y", flip_y)
    se = _svgelements()
    source = os.fspath(file) if isinstance(file, (str, os.PathLike)) else file
    # reify=False keeps every element in its own coordinates with its full transform (its
    # own, its parents' and the viewBox's), which is applied here to the exact pieces.
    document = se.SVG.parse(source, reify=False)
    out: list[CurveData] = []
    for element in document.elements():
        if type(element).__name__ not in SHAPES or not isinstance(element, se.Shape):
            continue
        if element.values.get("display") == "none" or element.values.get("visibility") == (
                "hidden"):
            continue
        if isinstance(element, se.Path):
            segments = list(_path_class()(element.values.get("d", "")))
        else:
            segments = list(element.segments(transformed=False))
        matrix = _matrix(element.transform) if transform else None
        out.extend(_subpaths(se, segments, matrix, dtype, device))
    if flip_y:                           # y -> -y: lengths kept, the drawing now y up
        out = [dataclasses.replace(c, control_points=c.control_points * torch.tensor(
            [1.0, -1.0], dtype=c.control_points.dtype, device=c.control_points.device))
            for c in out]
    return out


def read_svg(file: str | os.PathLike | IO, *, transform: bool = True, flip_y: bool = False,
             dtype: torch.dtype | None = None, device: torch.device | str | None = None):
    """Curves of every path and basic shape of an SVG document, one per subpath.

    ``<path>``, ``<rect>`` (rounded corners are elliptical arcs), ``<circle>``,
    ``<ellipse>``, ``<line>``, ``<polyline>`` and ``<polygon>`` are read in document order,
    ``<use>`` references included, hidden ones (``display="none"``,
    ``visibility="hidden"``) left out; each becomes curves as in
    [`svg_path`][torcharc.io.svg_path] (closed shapes are closed curves). With
    ``transform=True`` every element's transform (its own, its groups' and the viewBox's)
    is applied exactly to the control points: coordinates are those the document is drawn
    in. With ``transform=False`` each element keeps its own user units, the units of its
    ``getTotalLength()``.

    Args:
        file: a path to an ``.svg`` file or an open file object.
        transform: apply the elements' transforms.
        flip_y: map ``y`` to ``-y`` (after the transforms): SVG's ``y`` axis points down,
            so this gives the drawing the right way up in ``y``-up coordinates (lengths
            unchanged).
        dtype, device: of the curves (default ``torch.get_default_dtype()``, CPU).

    Returns:
        one ragged batch of the curves in document order
            (see [`as_batch`][torcharc.io.as_batch]), or ``None`` when there is none.

    Raises:
        ImportError: svgelements is not installed (``pip install 'torch-arclength[svg]'``).
        FileNotFoundError: no such file.
    """
    return as_batch(svg_file_segments(file, transform=transform, flip_y=flip_y, dtype=dtype,
                                      device=device))


# ---------------------------------------------------------------------------- conversion
def _matrix(m) -> np.ndarray:
    """svgelements' ``Matrix`` (``x' = a x + c y + e``, ``y' = b x + d y + f``) as 2 × 3."""
    return np.array([[m.a, m.c, m.e], [m.b, m.d, m.f]], dtype=np.float64)


def _xy(point) -> np.ndarray:
    return np.array([point.x, point.y], dtype=np.float64)


def _subpaths(se, segments, matrix, dtype, device) -> list[CurveData]:
    """Split svgelements' segments at every moveto and convert each subpath."""
    out: list[CurveData] = []
    pieces: list[np.ndarray] = []
    closed = False

    def flush() -> None:
        nonlocal pieces, closed
        data = assemble(pieces, closed, degree=2, matrix=matrix, dtype=dtype, device=device)
        if data is not None:
            out.append(data)
        pieces, closed = [], False

    for seg in segments:
        if isinstance(seg, se.Move):
            flush()
            continue
        if closed:
            # Drawing on after Z without a moveto starts a new subpath at the same point.
            flush()
        if seg.start is None:
            raise ValueError("d is not valid SVG path data: it must begin with a moveto "
                             "(M or m)")
        if isinstance(seg, se.Close):
            pieces.append(polynomial(_xy(seg.start), _xy(seg.end)))
            closed = True
        elif isinstance(seg, se.Line):
            pieces.append(polynomial(_xy(seg.start), _xy(seg.end)))
        elif isinstance(seg, se.QuadraticBezier):
            pieces.append(polynomial(_xy(seg.start), _xy(seg.control), _xy(seg.end)))
        elif isinstance(seg, se.CubicBezier):
            pieces.append(polynomial(_xy(seg.start), _xy(seg.control1), _xy(seg.control2),
                                     _xy(seg.end)))
        elif isinstance(seg, se.Arc):
            pieces.extend(_arc(seg))
        else:                               # pragma: no cover - svgelements' segment kinds
            raise ValueError(f"unsupported SVG path segment {type(seg).__name__}")
    flush()
    return out


def _arc(arc) -> list[np.ndarray]:
    """svgelements' ``Arc`` as exact rational quadratic pieces.

    An arc read from path data carries its endpoint parameters (radii, rotation, flags),
    from which the centre is computed here; an arc of a basic shape (a rounded corner, an
    ellipse) is built by svgelements from its exact centre and axis points ``prx`` and
    ``pry`` (at parameters 0 and π/2, ``pry`` a quarter turn counter-clockwise from ``prx``
    in the usual axes), used as they are.
    """
    start, end = _xy(arc.start), _xy(arc.end)
    if not float(np.abs(end - start).max()) > 0.0:
        return []                           # the same end points: the arc is left out
    parameters = getattr(arc, "torcharc_parameters", None)
    if parameters is not None:
        rx, ry, rotation, large, positive = parameters
        if rx == 0.0 or ry == 0.0:
            return [polynomial(start, end)]
        c, u, v, sweep = _endpoint_to_center(start, end, rx, ry, rotation, large, positive)
        return conic_arc(start, end, c, u, v, sweep)
    if arc.center is None or arc.prx is None or arc.pry is None or not arc.sweep:
        return [polynomial(start, end)]
    c = _xy(arc.center)
    u, v = _xy(arc.prx) - c, _xy(arc.pry) - c
    sweep = float(arc.sweep)
    if u[0] * v[1] - u[1] * v[0] < 0:       # pry a quarter turn the other way: t runs back
        sweep = -sweep
    return conic_arc(start, end, c, u, v, sweep)


def _endpoint_to_center(start, end, rx: float, ry: float, rotation: float, large: bool,
                        positive: bool):
    """SVG's endpoint arc parameters to the centre form (SVG 1.1, F.6.5 and F.6.6).

    Returns the centre, the semi-axis vectors ``u = R(φ)(rx, 0)`` and ``v = R(φ)(0, ry)``
    and the signed sweep, so that the arc is ``c + u·cos θ + v·sin θ``. Radii too small to
    reach the end point are scaled up (F.6.6) and the centre is then the chord's midpoint
    exactly; angles come from ``atan2`` (no ``acos`` near ±1).
    """
    phi = math.radians(rotation % 360.0)
    cos_p, sin_p = math.cos(phi), math.sin(phi)
    hx, hy = (start - end) / 2.0
    x1 = cos_p * hx + sin_p * hy                      # the half chord in the ellipse's axes
    y1 = -sin_p * hx + cos_p * hy
    lam = (x1 / rx) ** 2 + (y1 / ry) ** 2
    if lam >= 1.0:
        rx, ry = rx * math.sqrt(lam), ry * math.sqrt(lam)
        cx1 = cy1 = 0.0
    else:
        den = (rx * y1) ** 2 + (ry * x1) ** 2
        coef = math.sqrt(max(0.0, (rx * ry) ** 2 * (1.0 - lam) / den))
        if large == positive:
            coef = -coef
        cx1, cy1 = coef * rx * y1 / ry, -coef * ry * x1 / rx
    mid = (start + end) / 2.0
    c = np.array([cos_p * cx1 - sin_p * cy1, sin_p * cx1 + cos_p * cy1]) + mid
    ux, uy = (x1 - cx1) / rx, (y1 - cy1) / ry           # start and end on the unit circle
    vx, vy = (-x1 - cx1) / rx, (-y1 - cy1) / ry
    sweep = math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)
    if lam >= 1.0:
        sweep = math.pi if positive else -math.pi
    elif not positive and sweep > 0:
        sweep -= 2 * math.pi
    elif positive and sweep < 0:
        sweep += 2 * math.pi
    u = np.array([cos_p * rx, sin_p * rx])
    v = np.array([-sin_p * ry, cos_p * ry])
    return c, u, v, sweep
