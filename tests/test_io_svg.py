"""SVG path data and documents in: exact pieces, SVG's lengths, closed subpaths, transforms."""

from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest
import torch

import torcharc
from torcharc.io import CurveData, read_svg, svg_file_segments, svg_path, svg_segments

se = pytest.importorskip("svgelements")
mpmath = pytest.importorskip("mpmath")
integrate = pytest.importorskip("scipy.integrate")

F64 = torch.float64


def package_dir(name: str) -> str | None:
    try:
        module = __import__(name)
    except ImportError:
        return None
    return os.path.dirname(module.__file__)


def shipped_svgs() -> list[str]:
    """SVG files that ship inside installed packages: matplotlib's toolbar images (always
    there with the test extra) and an even selection of mkdocs-material's icons (the docs
    extra), whose octicons draw with elliptical arcs."""
    files = []
    mpl = package_dir("matplotlib")
    if mpl:
        # (each "-symbolic" image is a copy of the plain one)
        files += sorted(f for f in glob.glob(f"{mpl}/mpl-data/images/*.svg")
                        if not f.endswith("-symbolic.svg"))
    material = package_dir("material")
    if material:
        icons = f"{material}/templates/.icons"
        octicons = sorted(glob.glob(f"{icons}/octicons/*.svg"))
        files += octicons[::90]
        for family, step in (("fontawesome/regular", 400), ("simple", 900)):
            files += sorted(glob.glob(f"{icons}/{family}/*.svg"))[::step]
    return files


FILES = shipped_svgs()


# ---------------------------------------------------------------------------- references
class RecordingPath:
    """svgelements' Path that records each arc command's endpoint parameters."""

    cls = None

    @classmethod
    def parse(cls, d: str):
        if cls.cls is None:
            class P(se.Path):
                def arc(self, *args, relative=False, **kwargs):
                    first = len(self._segments)
                    out = super().arc(*args, relative=relative, **kwargs)
                    for k, seg in enumerate(self._segments[first:]):
                        seg.recorded = args[6 * k:6 * k + 5]
                    return out
            cls.cls = P
        return cls.cls(d)


def arc_length_reference(seg) -> float:
    """SVG 1.1 F.6.5/F.6.6 written out in 50-digit arithmetic, then ∫|P'(θ)| dθ."""
    mp = mpmath.mp
    with mpmath.workdps(50):
        rx, ry, rot, large, sweep = seg.recorded
        rx, ry = abs(mp.mpf(rx)), abs(mp.mpf(ry))
        (x1, y1), (x2, y2) = (mp.mpf(v) for v in seg.start), (mp.mpf(v) for v in seg.end)
        if rx == 0 or ry == 0:
            return float(mp.hypot(x2 - x1, y2 - y1))
        phi = mp.radians(rot)
        dx, dy = (x1 - x2) / 2, (y1 - y2) / 2
        xp = mp.cos(phi) * dx + mp.sin(phi) * dy
        yp = -mp.sin(phi) * dx + mp.cos(phi) * dy
        lam = xp**2 / rx**2 + yp**2 / ry**2
        if lam > 1:
            rx, ry = rx * mp.sqrt(lam), ry * mp.sqrt(lam)
        num = rx**2 * ry**2 - rx**2 * yp**2 - ry**2 * xp**2
        coef = mp.sqrt(max(mp.mpf(0), num / (rx**2 * yp**2 + ry**2 * xp**2)))
        if bool(large) == bool(sweep):
            coef = -coef
        cxp, cyp = coef * rx * yp / ry, -coef * ry * xp / rx
        theta1 = mp.atan2((yp - cyp) / ry, (xp - cxp) / rx)
        theta2 = mp.atan2((-yp - cyp) / ry, (-xp - cxp) / rx)
        delta = (theta2 - theta1) % (2 * mp.pi)
        if not sweep:
            delta -= 2 * mp.pi
        rx, ry, theta1, delta = float(rx), float(ry), float(theta1), float(delta)
    if rx == ry:
        return rx * abs(delta)
    lo, hi = sorted((theta1, theta1 + delta))
    return integrate.quad(lambda t: math.hypot(rx * math.sin(t), ry * math.cos(t)), lo, hi,
                          epsabs=0.0, epsrel=1e-13, limit=200)[0]


def bezier_length_reference(points: np.ndarray) -> float:
    d = points.shape[0] - 1
    diffs = d * np.diff(points, axis=0)

    def speed(t):
        b = sum(math.comb(d - 1, i) * t**i * (1 - t) ** (d - 1 - i) * diffs[i] for i in range(d))
        return float(np.hypot(*b))

    return integrate.quad(speed, 0.0, 1.0, epsabs=0.0, epsrel=1e-13, limit=200)[0]


def segment_length_reference(seg) -> float:
    xy = lambda p: np.array([p.x, p.y], dtype=np.float64)  # noqa: E731
    if isinstance(seg, se.Arc):
        if seg.start == seg.end:
            return 0.0
        return arc_length_reference(seg)
    if isinstance(seg, (se.Line, se.Close)):
        return float(np.hypot(*(xy(seg.end) - xy(seg.start))))
    if isinstance(seg, se.QuadraticBezier):
        return bezier_length_reference(np.stack([xy(seg.start), xy(seg.control), xy(seg.end)]))
    if isinstance(seg, se.CubicBezier):
        return bezier_length_reference(np.stack([xy(seg.start), xy(seg.control1),
                                                 xy(seg.control2), xy(seg.end)]))
    raise TypeError(type(seg))


def reference_subpaths(d: str) -> list[tuple[float, bool, float]]:
    """``(length, closed, svgelements' own length)`` of each subpath of positive length."""
    out = []
    for sub in RecordingPath.parse(d).as_subpaths():
        segs = [s for s in sub if not isinstance(s, se.Move)]
        length = sum(segment_length_reference(s) for s in segs)
        if length > 0:
            own = sum(s.length(error=1e-12) for s in segs)
            out.append((length, any(isinstance(s, se.Close) for s in segs), own))
    return out


def lengths(curves: list[CurveData]) -> list[float]:
    """``torcharc.arc_length`` of every path, curves of one shape measured as one batch."""
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(curves):
        groups.setdefault((tuple(c.control_points.shape), c.degree, c.closed), []).append(i)
    out = [0.0] * len(curves)
    for (_, degree, closed), index in groups.items():
        pts = torch.stack([curves[i].control_points for i in index])
        w = torch.stack([curves[i].weights if curves[i].weights is not None
                         else torch.ones(pts.shape[1], dtype=pts.dtype) for i in index])
        L = torcharc.arc_length(torcharc.RationalBezierSpline(pts, w, degree, closed=closed))
        for i, value in zip(index, L.tolist(), strict=True):
            out[i] = value
    return out


def path_data(file: str) -> list[str]:
    return [e.values["d"] for e in se.SVG.parse(file, reify=False).elements()
            if isinstance(e, se.Path) and e.values.get("d")]


# ---------------------------------------------------------------------------- shipped files
@pytest.mark.skipif(not FILES, reason="no SVG files shipped by installed packages")
def test_lengths_of_shipped_files_match_svg_lengths():
    """Every subpath of every path of the shipped files: the length SVG's getTotalLength()
    means (the exact outline), to 1e-9 relative; closed subpaths (Z) closed."""
    ds = [d for f in FILES for d in path_data(f)]
    curves = [c for d in ds for c in svg_segments(d, dtype=F64)]
    refs = [r for d in ds for r in reference_subpaths(d)]
    assert len(curves) == len(refs) > 50
    got = [float(torcharc.arc_length(c.curve())) for c in curves]
    worst_own = 0.0
    for c, L, (want, closed, own) in zip(curves, got, refs, strict=True):
        assert abs(L - want) <= 1e-9 * want, (L, want)
        assert c.closed == closed
        worst_own = max(worst_own, abs(L - own) / want)
    # svgelements' own lengths agree too, to the accuracy of its arc centres (which lose
    # about 1e-8 of the radius for arcs near a half turn).
    assert worst_own <= 5e-8
    assert {c.degree for c in curves} == {2, 3} and any(c.closed for c in curves)
    if any("octicons" in f for f in FILES):
        assert sum(c.weights is not None for c in curves) > 20     # elliptical arcs


@pytest.mark.skipif(not FILES, reason="no SVG files shipped by installed packages")
def test_closed_subpaths_are_closed_curves():
    for f in FILES[:12]:
        for curve in read_svg(f, dtype=F64):
            ends = curve(torch.tensor([0.0, 1.0], dtype=F64))
            if curve.closed:
                torch.testing.assert_close(ends[0], ends[1], rtol=1e-14, atol=1e-12)


@pytest.mark.skipif(not FILES, reason="no SVG files shipped by installed packages")
def test_read_svg_applies_the_document_transform():
    f = FILES[0]
    local = svg_file_segments(f, transform=False, dtype=F64)
    placed = svg_file_segments(f, dtype=F64)
    assert len(local) == len(placed) > 0
    for a, b in zip(local, placed, strict=True):
        assert a.degree == b.degree and a.closed == b.closed
    # matplotlib's toolbar images are 72pt on a 72-unit viewBox: 1pt = 4/3 px.
    if "mpl-data" in f:
        ratio = np.array(lengths(placed)) / np.array(lengths(local))
        np.testing.assert_allclose(ratio, 4 / 3, rtol=1e-12)


# ---------------------------------------------------------------------------- path data
def as_curve(d: str):
    (curve,) = svg_path(d, dtype=F64)
    return curve


def test_every_command_absolute_and_relative_agrees_with_svgelements():
    d = ("M 1 2 L 4 6 l 1 -1 H 8 h 1 V 3 v 2 C 10 6 11 7 12 5 c 1 -1 2 0 3 1 "
         "S 17 8 18 6 s 1 -2 2 0 Q 21 4 22 6 q 1 1 2 0 T 26 6 t 2 0 "
         "A 2 1 30 0 1 32 5 a 1.5 1.5 0 1 0 3 0 Z")
    (data,) = svg_segments(d, dtype=F64)
    assert data.degree == 3 and data.closed and data.weights is not None
    curve = data.curve()
    segments = [s for s in RecordingPath.parse(d) if not isinstance(s, se.Move)]
    m = curve.num_segments
    # Each Line/Quadratic/Cubic is one segment of the same parameter (raising the degree keeps
    # t); each arc is one or more rational pieces on the ellipse.
    k = 0
    u = torch.linspace(0, 1, 7, dtype=F64)
    for seg in segments:
        if isinstance(seg, se.Arc):
            pieces = max(1, math.ceil(abs(seg.sweep) / (math.pi / 2) - 1e-9))
            start = curve(torch.tensor(k / m, dtype=F64))
            np.testing.assert_allclose(start.numpy(), list(seg.start), rtol=0, atol=1e-12)
            k += pieces
            continue
        want = np.array(seg.npoint(u.numpy()))
        got = curve((k + u) / m).numpy()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        k += 1
    assert k == m
    want = sum(r[0] for r in reference_subpaths(d))
    assert abs(float(torcharc.arc_length(curve)) - want) <= 1e-12 * want


@pytest.mark.parametrize("d, degree, rational, closed, segments", [
    ("M 0 0 L 10 0 L 10 10 Z", 2, False, True, 3),
    ("M 0 0 L 10 0 L 10 10 L 0 0 Z", 2, False, True, 3),       # Z at the start: no extra
    ("M 0 0 L 10 0 L 10 10", 2, False, False, 2),
    ("M 0 0 Q 5 5 10 0 L 10 10", 2, False, False, 2),
    ("M 0 0 H 10 A 5 5 0 0 1 0 0 Z", 2, True, True, 3),        # half circle: two pieces
    ("M 0 0 L 10 0 C 10 5 5 5 0 0", 3, False, False, 2),
    ("M 0 0 L 5 0 L 5 0 L 10 0", 2, False, False, 2),          # a zero-length L is left out
])
def test_degree_rational_closed(d, degree, rational, closed, segments):
    (data,) = svg_segments(d, dtype=F64)
    assert (data.degree, data.weights is not None, data.closed, data.num_segments) == (
        degree, rational, closed, segments)


def test_point_at_length_means_svg_get_point_at_length():
    curve = as_curve("M 0 0 H 10 V 10 h -10")
    s = torch.tensor([0.0, 5.0, 15.0, 25.0, 30.0], dtype=F64)
    points = curve(torcharc.invert(curve, s))
    want = torch.tensor([[0, 0], [5, 0], [10, 5], [5, 10], [0, 10]], dtype=F64)
    torch.testing.assert_close(points, want, rtol=0, atol=1e-12)


def test_arcs_exact():
    # A full rotated ellipse as two arcs: its perimeter is 4a·E(e²).
    a, b = 5.0, 2.0
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    x0, y0 = a * c, a * s
    curve = as_curve(f"M {x0} {y0} A {a} {b} 30 0 1 {-x0} {-y0} A {a} {b} 30 0 1 {x0} {y0} Z")
    assert curve.closed and curve.num_segments == 4
    want = float(4 * a * mpmath.ellipe(1 - (b / a) ** 2))
    assert abs(float(torcharc.arc_length(curve)) - want) <= 1e-12 * want
    p = curve(torch.linspace(0, 1, 101, dtype=F64))
    xr, yr = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
    torch.testing.assert_close((xr / a) ** 2 + (yr / b) ** 2, torch.ones(101, dtype=F64))
    # A 300° arc is four pieces of 75°, each a standard conic (weights cos 37.5°).
    (data,) = svg_segments("M 10 0 A 10 10 0 1 1 5 -8.660254037844386", dtype=F64)
    assert data.num_segments == 4
    np.testing.assert_allclose(data.weights[1::2].numpy(), math.cos(math.radians(37.5)))
    assert abs(float(torcharc.arc_length(data.curve())) - 10 * math.radians(300)) < 1e-11
    # Radii too small to reach the end point are scaled up: a half circle on the chord.
    curve = as_curve("M 0 0 A 1 1 0 0 1 10 0")
    assert abs(float(torcharc.arc_length(curve)) - 5 * math.pi) < 1e-12
    # A zero radius is a straight line; an arc to the current point is left out.
    assert abs(float(torcharc.arc_length(as_curve("M 0 0 A 0 5 0 0 1 10 0"))) - 10) < 1e-12
    assert svg_segments("M 0 0 A 5 5 0 0 1 0 0") == []


def test_subpaths_and_moves():
    curves = svg_segments("M 0 0 L 1 0 Z L 0 1 M 5 5 m 1 1 l 1 0 M 3 3 Z", dtype=F64)
    # Z then L: a new subpath from the closed one's start; "M 5 5 m 1 1" draws nothing;
    # a lone "M 3 3 Z" has no length.
    assert [(c.closed, c.num_segments) for c in curves] == [(True, 2), (False, 1), (False, 1)]
    torch.testing.assert_close(curves[1].control_points,
                               torch.tensor([[0.0, 0.0], [0.0, 0.5], [0.0, 1.0]], dtype=F64))
    torch.testing.assert_close(curves[2].control_points,
                               torch.tensor([[6.0, 6.0], [6.5, 6.0], [7.0, 6.0]], dtype=F64))
    assert svg_segments("") == []


def test_dtype_device_and_default_dtype():
    (c,) = svg_segments("M 0 0 Q 1 1 2 0")
    assert c.control_points.dtype == torch.get_default_dtype()
    (c,) = svg_path("M 0 0 A 1 1 0 0 1 2 0", dtype=torch.float32)
    assert c.dtype == torch.float32 and c.weights.dtype == torch.float32


def test_errors():
    with pytest.raises(TypeError, match=r"d must be a string of SVG path data, got bytes"):
        svg_path(b"M 0 0 L 1 1")
    for bad in ("M 0 0 L 1", "hello"):
        with pytest.raises(ValueError, match=r"d is not valid SVG path data"):
            svg_path(bad)
    with pytest.raises(ValueError, match=r"must begin with a moveto"):
        svg_path("L 1 1")
    with pytest.raises(FileNotFoundError):
        read_svg("/nonexistent/drawing.svg")


# ---------------------------------------------------------------------------- documents
DOCUMENT = """<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink"
     width="200" height="100" viewBox="0 0 100 50">
  <defs><path id="p" d="M 0 0 l 3 4"/></defs>
  <g transform="translate(10 5) skewX(20)">
    <circle cx="1" cy="2" r="3" transform="scale(1 2)"/>
    <ellipse cx="0" cy="0" rx="4" ry="1"/>
    <rect x="1" y="1" width="4" height="3" rx="1"/>
    <line x1="0" y1="0" x2="3" y2="4"/>
    <polyline points="0 0 3 0 3 4"/>
    <polygon points="0 0 3 0 3 4"/>
    <path d="M 0 0 A 5 3 30 1 1 10 0"/>
    <use xlink:href="#p" transform="translate(1 1)"/>
    <circle cx="0" cy="0" r="1" display="none"/>
    <path d="M 0 0 L 9 9" style="visibility:hidden"/>
    <g style="display:none"><rect x="0" y="0" width="1" height="1"/></g>
  </g>
</svg>
"""


def test_read_svg_shapes_and_transforms(tmp_path):
    file = tmp_path / "shapes.svg"
    file.write_text(DOCUMENT)
    curves = read_svg(file, dtype=F64)
    local = read_svg(file, transform=False, dtype=F64)
    names = ["circle", "ellipse", "rect", "line", "polyline", "polygon", "path", "use"]
    assert len(curves) == len(local) == len(names)
    closed = [c.closed for c in curves]
    assert closed == [True, True, True, False, False, True, False, False]
    # Local lengths are the closed forms.
    want = [6 * math.pi, float(4 * 4 * mpmath.ellipe(1 - (1 / 4) ** 2)),
            2 * 2 + 2 * 1 + 2 * math.pi, 5.0, 7.0, 12.0, None, 5.0]
    for name, curve, w in zip(names, local, want, strict=True):
        if w is not None:
            assert abs(float(torcharc.arc_length(curve)) - w) <= 1e-12 * w, name
    # The document transform: viewBox scale 2, translate, skewX(20) (and the circle's
    # scale). Its inverse takes the placed circle back onto its own circle of radius 3.
    A = np.array([[1, math.tan(math.radians(20))], [0, 1]]) * 2.0
    b = np.array([20.0, 10.0])
    circle = (A @ np.diag([1.0, 2.0]))
    p = curves[0](torch.linspace(0, 1, 61, dtype=F64)).numpy()
    q = np.linalg.solve(circle, (p - b).T).T
    np.testing.assert_allclose(np.hypot(q[:, 0] - 1, q[:, 1] - 2), 3.0, rtol=1e-12)
    # Its length is the affine image's, by quadrature of the transformed circle's speed.
    M = circle * 3.0
    ref = integrate.quad(lambda t: float(np.hypot(*(M @ [-math.sin(t), math.cos(t)]))),
                         0, 2 * math.pi, epsabs=0, epsrel=1e-13, limit=200)[0]
    assert abs(float(torcharc.arc_length(curves[0])) - ref) <= 1e-10 * ref
    # The line and the <use> copy: exactly the transformed end points (a line is raised to
    # degree 2: its middle control point is the midpoint).
    for curve, local_ends in ((curves[3], [[0, 0], [3, 4]]), (curves[7], [[1, 1], [4, 5]])):
        ends = (A @ np.array(local_ends, dtype=np.float64).T).T + b
        want = np.stack([ends[0], ends.mean(0), ends[1]])
        np.testing.assert_allclose(curve.control_points.numpy(), want, rtol=0, atol=1e-12)
    # A file object reads the same.
    with open(file, "rb") as fh:
        again = svg_file_segments(fh, dtype=F64)
    assert [c.num_segments for c in again] == [c.num_segments for c in curves]
