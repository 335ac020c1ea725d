"""Font glyphs in: contour counts, closed contours and lengths against independent decodings."""

from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest
import torch

import torcharc
from torcharc.io import glyph_contours, read_glyphs

fontTools = pytest.importorskip("fontTools")
matplotlib = pytest.importorskip("matplotlib")
integrate = pytest.importorskip("scipy.integrate")

from fontTools.pens.recordingPen import DecomposingRecordingPen  # noqa: E402
from fontTools.ttLib import TTFont  # noqa: E402

F64 = torch.float64
DEJAVU = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSans.ttf")
# Letters with holes, a composite (é), a glyph with a stray one-point contour (u), one whose
# contour has no on-curve point at all (◔, U+25D4), a space and a character DejaVu lacks.
TEXT = "Bgu&é◔ 8\u4e00"


def segment_length(points: np.ndarray) -> float:
    """Length of one polynomial Bezier segment by adaptive quadrature (lines exactly)."""
    d = points.shape[0] - 1
    if d == 1:
        return float(np.hypot(*(points[1] - points[0])))
    diffs = d * np.diff(points, axis=0)

    def speed(t):
        b = sum(math.comb(d - 1, i) * t**i * (1 - t) ** (d - 1 - i) * diffs[i] for i in range(d))
        return float(np.hypot(*b))

    return integrate.quad(speed, 0.0, 1.0, epsabs=0.0, epsrel=1e-13, limit=200)[0]


def truetype_contours(font: TTFont, name: str) -> list[list[np.ndarray]]:
    """Each contour's segments, decoded from the raw ``glyf`` points and on-curve flags by
    the TrueType rules (an implied on-curve point between two off-curve points), without a
    pen. Contours of one point (hinting anchors) are left out."""
    glyf = font["glyf"]
    coords, ends, flags = glyf[name].getCoordinates(glyf)
    coords = np.asarray(coords, dtype=np.float64)
    out, start = [], 0
    for end in ends:
        pts, on = coords[start:end + 1], [bool(f & 1) for f in flags[start:end + 1]]
        start = end + 1
        if np.ptp(pts, axis=0).max() == 0:
            continue
        if not any(on):                         # all off-curve: start at an implied point
            pts = np.concatenate([[(pts[-1] + pts[0]) / 2], pts])
            on = [True] + on
        first = on.index(True)
        pts, on = np.roll(pts, -first, axis=0), on[first:] + on[:first]
        pts, on = np.concatenate([pts, pts[:1]]), on + [True]
        segments, current, control = [], pts[0], None
        for p, is_on in zip(pts[1:], on[1:], strict=True):
            if is_on:
                segments.append(np.stack([current, p]) if control is None
                                else np.stack([current, control, p]))
                current, control = p, None
            elif control is None:
                control = p
            else:
                mid = (control + p) / 2
                segments.append(np.stack([current, control, mid]))
                current, control = mid, p
        out.append([s for s in segments if np.ptp(s, axis=0).max() > 0])
    return out


def curve_length(curve) -> float:
    return float(torcharc.arc_length(curve))


def check_closed(curves) -> None:
    for c in curves:
        assert c.closed
        ends = c(torch.tensor([0.0, 1.0], dtype=c.dtype))
        torch.testing.assert_close(ends[0], ends[1], rtol=1e-14, atol=1e-9)


# ---------------------------------------------------------------------------- TrueType
def test_truetype_glyphs_against_the_raw_glyf_table():
    font = TTFont(DEJAVU)
    cmap = font.getBestCmap()
    curves = read_glyphs(DEJAVU, TEXT, dtype=F64)
    check_closed(curves)
    want = []
    x = 0.0
    for char in TEXT:
        name = cmap.get(ord(char), ".notdef")
        assert char != "\u4e00" or name == ".notdef"
        glyph = font["glyf"][name]
        raw = truetype_contours(font, name)
        n_contours = len(glyph.getCoordinates(font["glyf"])[1])
        if char == "u":
            assert len(raw) == n_contours - 1           # its stray point is no curve
        else:
            assert len(raw) == n_contours
        want += [(x, contour) for contour in raw]
        x += font["hmtx"][name][0]
    assert len(curves) == len(want) > 10
    for curve, (offset, segments) in zip(curves, want, strict=True):
        assert curve.degree == 2
        assert curve.num_segments == len(segments)
        assert isinstance(curve, torcharc.BezierSpline)          # polynomial: no weights
        # The contour's first point, moved by the advances so far.
        first = torch.tensor(segments[0][0] + [offset, 0.0], dtype=F64)
        assert any(torch.allclose(first, p, rtol=0, atol=1e-9) for p in curve.control_points)
        reference = sum(segment_length(s) for s in segments)
        assert abs(curve_length(curve) - reference) <= 1e-9 * reference


def test_size_scales_and_lines_stack():
    font = TTFont(DEJAVU)
    upm = font["head"].unitsPerEm
    hhea = font["hhea"]
    units = glyph_contours(DEJAVU, "o", dtype=F64)
    scaled = glyph_contours(DEJAVU, "o", size=12.0, dtype=F64)
    for a, b in zip(units, scaled, strict=True):
        torch.testing.assert_close(b.control_points, a.control_points * (12.0 / upm))
    two = glyph_contours(DEJAVU, "oo\no", dtype=F64)
    advance = font["hmtx"]["o"][0]
    line = hhea.ascent - hhea.descent + hhea.lineGap
    torch.testing.assert_close(two[2].control_points,
                               units[0].control_points + torch.tensor([advance, 0.0], dtype=F64))
    torch.testing.assert_close(two[4].control_points,
                               units[0].control_points + torch.tensor([0.0, -line], dtype=F64))
    assert glyph_contours(DEJAVU, " \n ") == []


def test_font_object_and_file_object():
    a = glyph_contours(TTFont(DEJAVU), "g", dtype=F64)
    with open(DEJAVU, "rb") as fh:
        b = glyph_contours(fh, "g", dtype=F64)
        assert not fh.closed
    assert len(a) == len(b) == 2
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x.control_points, y.control_points)
    (c, _) = read_glyphs(DEJAVU, "g", dtype=torch.float32)
    assert c.dtype == torch.float32


def test_errors():
    with pytest.raises(TypeError, match=r"text must be a string, got int"):
        read_glyphs(DEJAVU, 5)
    with pytest.raises(TypeError, match=r"font must be a path, a binary file object or a "
                                        r"fontTools TTFont, got float"):
        read_glyphs(1.5, "a")
    for bad in (0, -1.0, math.inf, True):
        with pytest.raises(ValueError, match=r"size must be a finite number > 0"):
            read_glyphs(DEJAVU, "a", size=bad)
    with pytest.raises(FileNotFoundError):
        read_glyphs("/nonexistent/font.ttf", "a")


# ---------------------------------------------------------------------------- CFF
def shipped_otf() -> str | None:
    """An OpenType/CFF font shipped by an installed package, if any."""
    roots = {os.path.dirname(os.path.dirname(matplotlib.__file__))}
    for root in roots:
        for path in glob.glob(f"{root}/**/*.otf", recursive=True):
            try:
                if "CFF " in TTFont(path, lazy=True):
                    return path
            except Exception:           # noqa: BLE001 - any unreadable file is skipped
                continue
    return None


@pytest.fixture(scope="module")
def cff_font(tmp_path_factory) -> str:
    """A real CFF font: one shipped by a package, else one built here by fontTools'
    FontBuilder from DejaVu Sans's outlines (quadratics raised to cubics, as type 2
    charstrings, coordinates rounded as CFF compilers do)."""
    found = shipped_otf()
    if found:
        return found
    from fontTools.fontBuilder import FontBuilder
    from fontTools.pens.t2CharStringPen import T2CharStringPen

    source = TTFont(DEJAVU)
    glyph_set = source.getGlyphSet()
    cmap = source.getBestCmap()
    chars = "Bgo&8@"
    order = [".notdef", "space"] + [cmap[ord(c)] for c in chars]
    charstrings, metrics = {}, {}
    for name in order:
        width, lsb = source["hmtx"][name]
        pen = T2CharStringPen(width, glyph_set)
        glyph_set[name].draw(pen)
        charstrings[name] = pen.getCharString()
        metrics[name] = (width, lsb)
    builder = FontBuilder(source["head"].unitsPerEm, isTTF=False)
    builder.setupGlyphOrder(order)
    builder.setupCharacterMap({ord(" "): "space", **{ord(c): cmap[ord(c)] for c in chars}})
    builder.setupCFF("TorcharcTestCFF", {"FullName": "torcharc test CFF"}, charstrings, {})
    builder.setupHorizontalMetrics(metrics)
    hhea = source["hhea"]
    builder.setupHorizontalHeader(ascent=hhea.ascent, descent=hhea.descent)
    builder.setupNameTable({"familyName": "TorcharcTestCFF", "styleName": "Regular"})
    builder.setupOS2()
    builder.setupPost()
    path = tmp_path_factory.mktemp("fonts") / "cff-test.otf"
    builder.save(str(path))
    return str(path)


def recorded_contours(font: TTFont, name: str) -> list[list[np.ndarray]]:
    """Each contour's segments as fontTools records them from the charstring."""
    pen = DecomposingRecordingPen(font.getGlyphSet())
    font.getGlyphSet()[name].draw(pen)
    out, segments, current, start = [], [], None, None
    for op, args in pen.value:
        if op == "moveTo":
            segments, current = [], np.array(args[0], dtype=np.float64)
            start = current
        elif op in ("lineTo", "curveTo"):
            pts = np.array(args, dtype=np.float64)
            assert op == "lineTo" or len(pts) == 3
            segments.append(np.concatenate([[current], pts]))
            current = pts[-1]
        elif op == "closePath":
            if np.ptp(np.stack([current, start]), axis=0).max() > 0:
                segments.append(np.stack([current, start]))
            out.append(segments)
    return out


def test_cff_glyphs(cff_font):
    font = TTFont(cff_font)
    assert "CFF " in font
    cmap = font.getBestCmap()
    text = "".join(chr(c) for c in sorted(cmap) if c != 32)[:6]
    curves = read_glyphs(cff_font, text, size=1.0, dtype=F64)
    check_closed(curves)
    upm = font["head"].unitsPerEm
    want = [c for ch in text for c in recorded_contours(font, cmap[ord(ch)])]
    assert len(curves) == len(want) > 5
    for curve, segments in zip(curves, want, strict=True):
        assert curve.num_segments == len(segments)
        assert curve.degree == 3
        reference = sum(segment_length(s) for s in segments) / upm
        assert abs(curve_length(curve) - reference) <= 1e-9 * reference
