"""Real data: the glyph outlines of DejaVu Sans (shipped inside matplotlib) as closed
quadratic Bezier splines, held to the default accuracy of every method.

Each TrueType contour is read from the font's ``glyf`` table with fontTools and converted by
``reference.quadratic_contours``: implied on-curve points (the midpoints between two
off-curve points) are made explicit, and each straight line becomes a quadratic whose
control point sits on its start point (``"start"``: zero speed at the line's start, as in
the font tools that write lines this way) or at its midpoint (``"mid"``: constant speed).
The conversion is checked against fontTools' own pen decomposition.

Contours have different segment counts, so they are batched by count (one
[`BezierSpline`][torcharc.BezierSpline] batch per count). Lengths and spacing errors are
measured against ``reference.SplineGroup`` (SciPy ``quad_vec`` piece by piece, split at every
critical point of the speed), never against torcharc. The default run uses a few glyphs
(29 contours); ``TORCHARC_SLOW=1`` runs every glyph of Basic Latin, Latin-1, Latin
Extended-A, Greek and Cyrillic (829 contours, 30 segment counts) and the ``"end"`` variant.
"""

from __future__ import annotations

import functools
import os
import string
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import reference as R
import torch
from conftest import LENGTH, SPACING, time_limit
from problems import SLOW

import torcharc

fontTools = pytest.importorskip("fontTools")
from fontTools.pens.basePen import decomposeQuadraticSegment  # noqa: E402
from fontTools.pens.recordingPen import DecomposingRecordingPen  # noqa: E402
from fontTools.ttLib import TTFont  # noqa: E402

F64 = torch.float64
FONT = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"

#: Glyphs of the default run: straight lines, curves, several contours, many segment counts.
GLYPHS = "aegkmsBQRS8%&@"
#: Glyphs of the slow run: every glyph of Basic Latin, Latin-1, Latin Extended-A, Greek and
#: Cyrillic (accented letters are composite glyphs, read with their components placed).
BLOCKS = ((0x21, 0x17F), (0x391, 0x3C9), (0x410, 0x44F))

TARGETS = 1001
#: Seconds one batch of contours may take per call before it counts as a hang.
CALL_TIMEOUT = 3 * float(os.environ.get("TORCHARC_CALL_TIMEOUT", "20"))
_NO_XFAIL = os.environ.get("TORCHARC_NO_XFAIL", "") not in ("", "0")


def known(defect: str) -> tuple:
    """Marks of a run that fails today because of ``defect`` (strict: a fix flips it)."""
    return () if _NO_XFAIL else (pytest.mark.xfail(strict=True, reason=f"issue: {defect}"),)


# ---------------------------------------------------------------------------- the font
@functools.cache
def _font():
    if not FONT.exists():
        pytest.skip(f"matplotlib ships no {FONT.name}")
    return TTFont(str(FONT))


@functools.cache
def all_glyphs() -> str:
    """The characters of [`BLOCKS`][BLOCKS] that the font maps to a glyph."""
    cmap = _font().getBestCmap()
    return "".join(chr(c) for c in sorted(cmap) if any(a <= c <= b for a, b in BLOCKS))


def glyph_contours(char: str, line: str) -> list[np.ndarray]:
    """The closed quadratic splines ``(2m + 1, 2)`` of one glyph's contours."""
    font = _font()
    glyf = font["glyf"]
    glyph = glyf[font.getBestCmap()[ord(char)]]
    coords, ends, flags = glyph.getCoordinates(glyf)
    return R.quadratic_contours(np.asarray(coords, dtype=np.float64),
                                np.asarray(flags) & 1, ends, line)


@functools.cache
def groups(glyphs: str, line: str) -> dict[int, np.ndarray]:
    """Every contour of ``glyphs``, stacked by segment count: ``{m: (B_m, 2m + 1, 2)}``."""
    out: dict[int, list] = {}
    for char in glyphs:
        for ctrl in glyph_contours(char, line):
            out.setdefault((len(ctrl) - 1) // 2, []).append(ctrl)
    return {m: np.stack(v) for m, v in sorted(out.items())}


@functools.cache
def references(glyphs: str, line: str) -> dict[int, R.SplineGroup]:
    return {m: R.SplineGroup(ctrl, 2) for m, ctrl in groups(glyphs, line).items()}


def _pen_segments(char: str) -> list[tuple]:
    """Each contour's segments by fontTools' pen: ``("line", a, b)`` or ``("quad", a, c, b)``."""
    font = _font()
    glyph_set = font.getGlyphSet()
    pen = DecomposingRecordingPen(glyph_set)
    glyph_set[font.getBestCmap()[ord(char)]].draw(pen)
    contours, current, start, here = [], [], None, None
    for op, args in pen.value:
        if op == "moveTo":
            start = here = args[0]
            current = []
        elif op == "lineTo":
            current.append(("line", here, args[0]))
            here = args[0]
        elif op == "qCurveTo":
            pts = list(args)
            if pts[-1] is None:          # a contour of off-curve points only
                pts = pts[:-1]
                first = ((pts[-1][0] + pts[0][0]) / 2, (pts[-1][1] + pts[0][1]) / 2)
                start = here = first
                pts = pts + [first]
            for c, b in decomposeQuadraticSegment(pts):
                current.append(("quad", here, c, b))
                here = b
        elif op in ("closePath", "endPath"):
            if here != start:
                current.append(("line", here, start))
            if current:
                contours.append(current)
            current = []
    return contours


def _as_segments(ctrl: np.ndarray) -> list[tuple]:
    out = []
    for k in range((len(ctrl) - 1) // 2):
        a, c, b = (tuple(float(v) for v in p) for p in ctrl[2 * k: 2 * k + 3])
        out.append(("line", a, b) if c == a else ("quad", a, c, b))
    return out


def _cyclic_equal(x: list, y: list) -> bool:
    return len(x) == len(y) and any(x[i:] + x[:i] == y for i in range(max(1, len(x))))


def test_contours_match_fonttools_pen():
    """The glyf-table conversion gives exactly the segments of fontTools' pen decomposition
    (implied on-curve points included), each contour closed."""
    for char in string.ascii_letters + string.digits + string.punctuation + all_glyphs():
        mine = glyph_contours(char, "start")
        pen = _pen_segments(char)
        assert len(mine) == len(pen), char
        for ctrl, segs in zip(mine, pen, strict=True):
            np.testing.assert_array_equal(ctrl[0], ctrl[-1])
            # Repeated on-curve points (the font has a few) are zero-length lines: the curves
            # keep them, the comparison drops them on both sides.
            segs = [s for s in segs if not (s[0] == "line" and s[1] == s[2])]
            ours = [s for s in _as_segments(ctrl) if not (s[0] == "line" and s[1] == s[2])]
            assert _cyclic_equal(ours, segs), char


def test_line_variants():
    """Straight lines: the control point on the start, on the end, or at the midpoint; the
    curved segments are the same in every variant."""
    a, e, m = (glyph_contours("N", v)[0] for v in R.LINES)
    assert a.shape == e.shape == m.shape
    lines = [k for k in range((len(a) - 1) // 2) if (a[2 * k + 1] == a[2 * k]).all()]
    assert len(lines) == (len(a) - 1) // 2          # N is made of straight lines only
    for k in lines:
        np.testing.assert_array_equal(e[2 * k + 1], e[2 * k + 2])
        np.testing.assert_array_equal(m[2 * k + 1], 0.5 * (m[2 * k] + m[2 * k + 2]))
    assert sum(len(c) for c in groups(GLYPHS, "start").values()) == 29


# ---------------------------------------------------------------------------- accuracy
def _runs(methods, variants=("start", "mid"), failing=None):
    failing = failing or {}
    out = []
    for glyphs, extra in ((GLYPHS, ()), ("all", tuple(SLOW))):
        for line in variants + (("end",) if extra else ()):
            for method in methods:
                marks = extra + tuple(failing.get((method, line), ()))
                ident = f"{'all' if extra else 'some'}-{line}-{method}"
                out.append(pytest.param(glyphs, line, method, marks=marks, id=ident))
    return out


def _curves(glyphs: str, line: str):
    glyphs = all_glyphs() if glyphs == "all" else glyphs
    for m, ctrl in groups(glyphs, line).items():
        curve = torcharc.BezierSpline(torch.from_numpy(ctrl), degree=2)
        yield m, curve, references(glyphs, line)[m]


@pytest.mark.parametrize(("glyphs", "line", "method"),
                         _runs(("quadrature", "table", "ode")))
def test_glyph_lengths(glyphs, line, method):
    """Every contour's length within the method's tolerance of the reference."""
    worst = 0.0
    for m, curve, ref in _curves(glyphs, line):
        with time_limit(f"arc_length(method={method!r}) of {m}-segment contours", CALL_TIMEOUT):
            L = torcharc.arc_length(curve, method=method).numpy()
        err = np.abs(L - ref.lengths) / ref.lengths
        worst = max(worst, float(err.max()))
        assert err.max() <= LENGTH[method], (m, err.max())
    assert worst <= LENGTH[method]


@pytest.mark.parametrize(("glyphs", "line", "method"), _runs(("table", "newton", "ode")))
def test_glyph_inversion(glyphs, line, method):
    """Every contour: ``t(u)`` finite, monotone, exact ends, spacing error within the
    method's tolerance at 1001 targets."""
    u = torch.linspace(0.0, 1.0, TARGETS, dtype=F64)
    failures = []
    for m, curve, ref in _curves(glyphs, line):
        with time_limit(f"invert(method={method!r}) of {m}-segment contours", CALL_TIMEOUT):
            t = torcharc.invert(curve, u, normalized=True, method=method).numpy()
        assert np.isfinite(t).all(), m
        assert (t[:, 0] == 0).all() and (t[:, -1] == 1).all(), m
        assert (np.diff(t, axis=-1) >= 0).all(), m
        err = np.abs(ref.s(t) - u.numpy() * ref.lengths[:, None]).max(-1) / ref.lengths
        for i in np.nonzero(err > SPACING[method])[0]:
            failures.append((m, int(i), float(err[i])))
    assert not failures, (f"{len(failures)} contours over {SPACING[method]:.0e}; worst "
                          f"{sorted(failures, key=lambda f: -f[2])[:5]}")


@pytest.mark.parametrize("line", ["start", "mid"])
@pytest.mark.parametrize("per_piece", [1.2, 2, 4])
def test_fixed_size_layout_beats_uniform_knots(line, per_piece):
    """A fixed-size table puts its intervals where its measurement says the error is: on
    every group of contours its worst spacing error is below that of the same number of
    intervals spread evenly over the pieces (the layout's whole point), also when only a few
    intervals are spare (about one in six at 1.2 per piece)."""
    from torcharc.arclength.pieces import piece_edges, piece_grid

    u = torch.linspace(0.0, 1.0, 257, dtype=F64)
    for m, curve, ref in _curves(GLYPHS, line):
        size = max(m + 1, round(per_piece * m))
        table = torcharc.ArcLengthTable(curve, size=size)
        laid_out = np.abs(ref.s(table.t_of_s(u, normalized=True).numpy())
                          - u.numpy() * ref.lengths[:, None]).max(-1) / ref.lengths
        even = torcharc.ArcLengthTable(curve, size=size)
        edges = piece_edges(curve, split_slow=False)
        # The same count spread evenly: whole pieces' worth, the rest on the first pieces.
        grid = piece_grid(edges, size // m)
        if size % m:
            extra = piece_grid(edges[..., : size % m + 1], 2)[..., 1::2]
            grid = torch.sort(torch.cat([grid, extra], -1), -1).values
        even._build(grid)
        uniform = np.abs(ref.s(even.t_of_s(u, normalized=True).numpy())
                         - u.numpy() * ref.lengths[:, None]).max(-1) / ref.lengths
        assert even.size == table.size == size
        assert laid_out.max() <= uniform.max() * (1 + 1e-9), (m, laid_out.max(), uniform.max())
