"""Property tests of ragged batches: random lists of curves of one family, every method.

Hypothesis draws a list of 1 to 5 curves of one control-point family (Bezier splines and
rational Bezier splines of degree 1 to 5, polylines, Catmull-Rom splines, Hermite splines,
B-splines and NURBS of degree 1 to 5 with clamped, custom, unclamped or periodic knots),
each with its own size (1 to 9 segments), its own control points (small integer grids with
repeated and coincident points, control points on end points, zero-length segments, whole
curves of one point) and, where the family has it, its own ``closed`` flag. The list is made
into one [`RaggedCurve`][torcharc.RaggedCurve] and checked against:

- each curve alone (torcharc on the lone curve: the batching invariant), and the
  rectangular batch of its equal-size neighbours stacked by the test;
- the independent NumPy/SciPy references of ``reference.py`` (lengths, ``s(t)``, the
  spacing of inverted targets), never torcharc's own path;
- the packing contract: ``offsets``, ``curve(i)``, ``__getitem__``, iteration and
  ``from_packed`` give back the curves that were put in.

Profiles as in ``test_properties.py`` (``conftest.py``): derandomised and small by default
(CI), many random examples with ``TORCHARC_SLOW=1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import reference as R
import torch
from conftest import LENGTH, S_OF_T, SPACING, examples, time_limit
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import torcharc
from torcharc.curves.ragged import RaggedCurve

F64 = torch.float64


#: Relative difference between a curve's answer in the ragged batch and alone: lengths are
#: adaptive quadratures to 1e-13 either way; inversions are compared in arc length.
ALONE_LENGTH = {"quadrature": 1e-13, "table": 1e-13, "ode": 1e-9}
#: ... and of ``s(t)``: a table is sized for its whole bucket, so a curve's interpolant in
#: the batch and alone differ by up to twice the table's ``s(t)`` error.
ALONE_S_OF_T = {"quadrature": 1e-13, "table": 2 * S_OF_T["table"], "ode": 1e-9}


# ---------------------------------------------------------------------------- the batches
#: family -> (class, per-curve argument names, the first one holding the points)
FAMILIES = {
    "bezier_spline": (torcharc.BezierSpline, ("control_points",)),
    "rational": (torcharc.RationalBezierSpline, ("control_points", "weights")),
    "polyline": (torcharc.Polyline, ("points",)),
    "catmull_rom": (torcharc.CatmullRom, ("points",)),
    "hermite": (torcharc.Hermite, ("points", "tangents")),
    "bspline": (torcharc.BSpline, ("control_points",)),
}


@dataclass
class Batch:
    """A list of curves of one family: shared options and per-curve data.

    Attributes:
        family: a key of ``FAMILIES``.
        options: shared keyword arguments (``degree``, ``alpha``), without ``closed``.
        data: one dict of float64 NumPy arrays per curve (the family's per-curve arguments).
        closed: ``closed`` as passed to the constructor: a bool, or a list of per-curve bools.
    """

    family: str
    options: dict
    data: list[dict]
    closed: bool | list

    def __repr__(self) -> str:
        data = [{k: v.tolist() for k, v in d.items()} for d in self.data]
        return (f"Batch(family={self.family!r}, options={self.options!r}, "
                f"closed={self.closed!r}, data={data!r})")

    @property
    def size(self) -> int:
        return len(self.data)

    @property
    def cls(self):
        return FAMILIES[self.family][0]

    def flag(self, i: int) -> bool:
        return self.closed[i] if isinstance(self.closed, list) else self.closed

    def _kwargs(self, closed) -> dict:
        return {**self.options, "closed": closed}

    def ragged(self) -> RaggedCurve:
        args = {k: [torch.as_tensor(d[k]) for d in self.data] for k in self.data[0]}
        return self.cls.ragged(**args, **self._kwargs(self.closed))

    def alone(self, i: int):
        args = {k: torch.as_tensor(v) for k, v in self.data[i].items()}
        return self.cls(**args, **self._kwargs(self.flag(i)))

    def groups(self) -> list[list[int]]:
        """The curves that can share one rectangular batch (same sizes, flag and knots)."""
        keys: dict = {}
        for i, d in enumerate(self.data):
            key = (self.flag(i),) + tuple((k, v.shape, v.tobytes() if k == "knots" else b"")
                                          for k, v in sorted(d.items()))
            keys.setdefault(key, []).append(i)
        return list(keys.values())

    def stacked(self, rows: list[int]):
        """The rectangular batch ``(len(rows),)`` of curves ``rows`` (one group)."""
        args = {}
        for k in self.data[rows[0]]:
            v = [torch.as_tensor(self.data[i][k]) for i in rows]
            args[k] = v[0] if k == "knots" else torch.stack(v)
        return self.cls(**args, **self._kwargs(self.flag(rows[0])))

    def reference(self, i: int) -> R.Reference:
        return REFERENCES[self.family](self, self.data[i], self.flag(i))

    def references(self) -> list[R.Reference]:
        if not hasattr(self, "_refs"):
            self._refs = [self.reference(i) for i in range(self.size)]
        return self._refs

    def extent(self, i: int) -> float:
        """The diagonal of curve ``i``'s control polygon's bounding box (a length scale)."""
        p = next(iter(self.data[i].values()))
        return float(np.linalg.norm(p.max(0) - p.min(0)))

    def magnitude(self, i: int) -> float:
        """The largest coordinate of curve ``i``'s points and tangents: with its extent, the
        scale of its evaluation's rounding (a Hermite point adds tangents a few times the
        points' size)."""
        return max(float(np.abs(v).max()) for k, v in self.data[i].items()
                   if k in ("points", "tangents", "control_points"))


def _wrapped(a: np.ndarray, closed: bool) -> np.ndarray:
    return np.concatenate([a, a[:1]]) if closed else a


def _bezier_knots(m: int, degree: int) -> np.ndarray:
    """The knot vector of a composite Bezier path of ``m`` segments as one NURBS."""
    inner = np.repeat(np.arange(1, m) / m, degree)
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


def _rational_reference(b: Batch, d: dict, closed: bool) -> R.Reference:
    p, w, deg = _wrapped(d["control_points"], closed), _wrapped(d["weights"], closed), \
        b.options["degree"]
    return R.bspline(p, deg, _bezier_knots((len(p) - 1) // deg, deg), w)


REFERENCES = {
    "bezier_spline": lambda b, d, c: R.bezier_spline(_wrapped(d["control_points"], c),
                                                     b.options["degree"]),
    "rational": _rational_reference,
    "polyline": lambda b, d, c: R.polyline(d["points"], c),
    "catmull_rom": lambda b, d, c: R.catmull_rom(d["points"], b.options["alpha"], c),
    "hermite": lambda b, d, c: R.hermite(_wrapped(d["points"], c), _wrapped(d["tangents"], c)),
    "bspline": lambda b, d, c: R.bspline(d["control_points"], b.options["degree"],
                                         d.get("knots"), d.get("weights"), c),
}


# ---------------------------------------------------------------------------- strategies
@st.composite
def coordinates(draw, n: int, D: int, point: bool = True) -> np.ndarray:
    """``(n, D)`` points on a small integer grid (exact coincidences) or in thousandths,
    with some repeated points; if ``point``, sometimes all on one (a zero-length curve),
    else never."""
    if draw(st.booleans()):
        a = draw(hnp.arrays(np.int64, (n, D), elements=st.integers(-4, 4))).astype(np.float64)
    else:
        a = draw(hnp.arrays(np.int64, (n, D), elements=st.integers(-1000, 1000))) / 1000.0
    for i in draw(st.lists(st.integers(0, n - 1), max_size=2 if n > 2 or point else 0)):
        a[(i + 1) % n] = a[i]
    if point and n > 1 and draw(st.integers(0, 9)) == 0:
        a[:] = a[0]
    if not point and n > 1 and (a == a[0]).all():
        a[-1, 0] += 1.0
    return a


@st.composite
def segment_points(draw, degree: int, count: int, D: int, closed: bool) -> np.ndarray:
    """Control points of a composite Bezier path of ``degree``: some segments straight with
    their inner points on an end point, some of zero length."""
    pts = draw(coordinates(count, D))
    ext = _wrapped(pts, closed).copy()                # with the closing point when closed
    m = (len(ext) - 1) // degree
    for op, k in draw(st.lists(st.tuples(st.sampled_from(["on_start", "on_end", "zero"]),
                                         st.integers(0, m - 1)), max_size=3)):
        a, z = ext[degree * k], ext[degree * (k + 1)]
        inner = slice(degree * k + 1, degree * (k + 1))
        ext[inner] = {"on_start": a, "on_end": z, "zero": a}[op]
        if op == "zero":                  # (a closed path's closing point stays put)
            ext[degree * (k + 1)] = a
    return ext[:count].copy()


def _without_point_spans(pts: np.ndarray, degree: int, closed: bool) -> np.ndarray:
    """Break every run of ``degree + 1`` coincident control points (a span that is a point,
    whose speed is rounding noise: ``test_properties.py`` has its own tests for it)."""
    pts = pts.copy()
    n = len(pts)
    for i in range(n if closed else n - degree):
        window = [(i + j) % n for j in range(degree + 1)]
        if (pts[window] == pts[window[0]]).all():
            pts[window[-1], 0] += 1.0
    return pts


def _custom_knots(draw, n: int, p: int) -> np.ndarray:
    kind = draw(st.sampled_from(["clamped", "custom", "unclamped"]))
    if kind == "unclamped":
        return np.arange(n + p + 1, dtype=np.float64)
    inner = sorted(draw(st.lists(st.integers(1, 7), min_size=n - p - 1, max_size=n - p - 1)))
    if kind == "clamped" or (inner and max(inner.count(v) for v in inner) > p):
        return R.bspline_knots(n, p, False)
    span = draw(st.sampled_from([1.0, 5.0]))
    return np.array([0.0] * (p + 1) + [v / 8 for v in inner] + [1.0] * (p + 1)) * span


@st.composite
def batches(draw, families=tuple(FAMILIES), max_curves: int = 5, max_segments: int = 9,
            degenerate: bool = True) -> Batch:
    """A ragged [`Batch`][Batch]: one family, random per-curve sizes, data and flags."""
    family = draw(st.sampled_from(families))
    B = draw(st.integers(1, max_curves))
    D = draw(st.sampled_from([2, 3]))
    scale = draw(st.sampled_from([1e-3, 1.0, 1e3]))
    options: dict = {}
    if family in ("bezier_spline", "rational", "bspline"):
        options["degree"] = draw(st.integers(1, 5))
    if family == "catmull_rom":
        options["alpha"] = draw(st.sampled_from([0.0, 0.5, 1.0]))
    mode = draw(st.sampled_from(["open", "closed", "mixed"]))
    knots = family == "bspline" and mode == "open" and draw(st.booleans())
    rational = family == "bspline" and draw(st.booleans())
    flags = [mode == "closed" or (mode == "mixed" and draw(st.booleans())) for _ in range(B)]
    data = []
    for closed in flags:
        m = draw(st.integers(1, max_segments))
        d = options.get("degree", 1)
        if family in ("bezier_spline", "rational"):
            m = max(m, 2) if closed and d == 1 else m
            n = d * m + (0 if closed else 1)
            pts = (draw(segment_points(d, n, D, closed)) if degenerate
                   else draw(coordinates(n, D, point=False)))
            item = {"control_points": pts}
            if family == "rational":
                # The rational reference's speed at a point span is rounding noise.
                item["control_points"] = _without_point_spans(pts, d, closed)
                w = draw(hnp.arrays(np.int64, (n,), elements=st.integers(-2, 2)))
                item["weights"] = 2.0 ** w.astype(np.float64)
        elif family in ("polyline", "catmull_rom", "hermite"):
            least = 3 if family == "catmull_rom" else 2
            n = max(m, least) if closed else m + 1
            item = {"points": draw(coordinates(n, D, point=degenerate))}
            if family == "hermite":
                item["tangents"] = draw(coordinates(n, D, point=degenerate))
        else:
            n = d + m
            pts = _without_point_spans(draw(coordinates(n, D, point=False)), d, closed)
            item = {"control_points": pts}
            if knots:
                item["knots"] = _custom_knots(draw, n, d)
            if rational:
                w = draw(hnp.arrays(np.int64, (n,), elements=st.integers(-3, 3)))
                item["weights"] = 2.0 ** w.astype(np.float64)
        for k in ("control_points", "points", "tangents"):
            if k in item:
                item[k] = item[k] * scale
        data.append(item)
    closed = flags if mode == "mixed" or draw(st.booleans()) else flags[0]
    if not isinstance(closed, list) and any(f != closed for f in flags):
        closed = flags
    return Batch(family, options, data, closed)


# ---------------------------------------------------------------------------- helpers
def _rows(x: torch.Tensor) -> np.ndarray:
    return x.detach().to(F64).numpy()


def _table(method: str, curve):
    """The table ``method`` measures or inverts ``curve`` with (built once per curve, so
    that one test's calls share it), or ``None`` for a method without one."""
    config = torcharc.methods.NAMES[method]()
    return config.table_for(curve) if config.uses_table else None


def _per_curve_parameters(batch: Batch, seed: int) -> torch.Tensor:
    """``(B, 9)`` parameters: both ends, a breakpoint-ish 0.5 and random values."""
    g = torch.Generator().manual_seed(seed)
    t = torch.rand(batch.size, 9, generator=g, dtype=F64)
    t[:, :3] = torch.tensor([0.0, 0.5, 1.0], dtype=F64)
    return t


# ---------------------------------------------------------------------------- lengths
@pytest.mark.parametrize("method", ["quadrature", "table"])
@examples(5)
@given(batch=batches(), seed=st.integers(0, 2**16))
def test_lengths_are_each_curve_alone_and_match_the_reference(batch, method, seed):
    """``L`` and ``s(t)`` (shared and per-curve ``t``) of every curve in the ragged batch
    equal its lone answer and its size-mates' rectangular batch, and match the reference."""
    curve = batch.ragged()
    assert isinstance(curve, RaggedCurve) and curve.batch_shape == (batch.size,)
    t = _per_curve_parameters(batch, seed)
    shared = torch.linspace(0, 1, 11, dtype=F64)

    with time_limit(f"arc_length(method={method!r})"):
        table = _table(method, curve)
        L, s, s_shared = (torcharc.arc_length(curve, x, method=method, table=table)
                          for x in (None, t, shared))
    assert L.shape == (batch.size,) and s.shape == t.shape
    assert s_shared.shape == (batch.size, shared.shape[0])
    for i, ref in enumerate(batch.references()):
        alone = batch.alone(i)
        table = _table(method, alone)
        La, sa, sa_shared = (torcharc.arc_length(alone, x, method=method, table=table)
                             for x in (None, t[i], shared))
        atol = 1e-14 * batch.extent(i)
        assert abs(float(L[i] - La)) <= ALONE_LENGTH[method] * float(La) + atol, (i, L[i], La)
        near = ALONE_S_OF_T[method] * float(La) + atol
        torch.testing.assert_close(s[i], sa, rtol=0, atol=near)
        torch.testing.assert_close(s_shared[i], sa_shared, rtol=0, atol=near)
        assert abs(float(L[i]) - ref.length) <= LENGTH[method] * ref.length + atol, (
            i, float(L[i]), ref.length)
        err = np.abs(_rows(s[i]) - ref.s(t[i].numpy())).max()
        assert err <= S_OF_T[method] * ref.length + atol, (i, err, ref.length)
    for rows in batch.groups():                  # the same curves as one rectangular batch
        rect = batch.stacked(rows)
        table = _table(method, rect)
        torch.testing.assert_close(L[rows], torcharc.arc_length(rect, method=method,
                                                                table=table),
                                   rtol=1e-14, atol=0)
        torch.testing.assert_close(s[rows], torcharc.arc_length(rect, t[rows], method=method,
                                                                table=table),
                                   rtol=1e-14, atol=0)


# ---------------------------------------------------------------------------- inversion
@pytest.mark.parametrize("method", ["table", "newton"])
@examples(4)
@given(batch=batches(), seed=st.integers(0, 2**16))
def test_inversions_are_each_curve_alone_monotone_with_exact_ends(batch, method, seed):
    """Shared normalized targets: ``t`` is non-decreasing with ``t = 0`` and ``1`` exactly at
    the ends (``t = u`` on a zero-length curve). Shared and per-curve absolute targets (some
    past the end): within the method's spacing tolerance of the reference, at the arc length
    of the curve's lone answer (twice the tolerance) and of its size-mates' rectangular
    batch (rounding)."""
    curve = batch.ragged()
    u = torch.linspace(0, 1, 41, dtype=F64)
    with time_limit(f"invert(method={method!r})"):
        table = _table(method, curve)
        t = torcharc.invert(curve, u, normalized=True, method=method, table=table)
        L = torcharc.arc_length(curve)
    assert t.shape == (batch.size, u.shape[0])
    rows = _rows(t)
    assert np.isfinite(rows).all()
    for i, row in enumerate(rows):
        if float(L[i]) == 0.0:
            np.testing.assert_array_equal(row, u.numpy())
            continue
        assert row[0] == 0.0 and row[-1] == 1.0, (i, row[0], row[-1])
        assert (np.diff(row) >= 0).all(), (i, np.diff(row).min())
    g = torch.Generator().manual_seed(seed)
    s = torch.rand(batch.size, 7, generator=g, dtype=F64) * 1.2 * L[:, None]
    with time_limit(f"invert(method={method!r}) per curve"):
        t2 = _rows(torcharc.invert(curve, s, method=method, table=table))
    alone = [batch.alone(i) for i in range(batch.size)]
    ta, t2a = np.empty_like(rows), np.empty_like(t2)
    for i, a in enumerate(alone):
        table = _table(method, a)
        ta[i] = _rows(torcharc.invert(a, u, normalized=True, method=method, table=table))
        t2a[i] = _rows(torcharc.invert(a, s[i], method=method, table=table))
    rect, rect2 = np.empty_like(rows), np.empty_like(t2)
    for group in batch.groups():
        stacked = batch.stacked(group)
        table = _table(method, stacked)
        rect[group] = _rows(torcharc.invert(stacked, u, normalized=True, method=method,
                                            table=table))
        rect2[group] = _rows(torcharc.invert(stacked, s[group], method=method, table=table))
    # One reference call per curve for all six sets of parameters.
    n, k = u.shape[0], s.shape[1]
    tol = SPACING[method]
    for i, ref in enumerate(batch.references()):
        if ref.length == 0.0:
            continue
        sr = ref.s(np.concatenate([rows[i], ta[i], rect[i], t2[i], t2a[i], rect2[i]]))
        a, b, c = sr[:n], sr[n:2 * n], sr[2 * n:3 * n]
        a2, b2, c2 = sr[3 * n:3 * n + k], sr[3 * n + k:3 * n + 2 * k], sr[3 * n + 2 * k:]
        target, target2 = u.numpy() * ref.length, np.minimum(_rows(s[i]), ref.length)
        what = f"{method}, curve {i}: |Δs|/L"
        assert np.abs(a - target).max() <= tol * ref.length, (what, "spacing")
        assert np.abs(a2 - target2).max() <= tol * ref.length, (what, "per-curve targets")
        assert np.abs(a - b).max() <= 2 * tol * ref.length, (what, "vs alone")
        assert np.abs(a2 - b2).max() <= 2 * tol * ref.length, (what, "per-curve vs alone")
        assert np.abs(a - c).max() <= 1e-14 * ref.length, (what, "vs rectangular")
        assert np.abs(a2 - c2).max() <= 1e-14 * ref.length, (what, "per-curve vs rectangular")


#: A point (a zero-length curve, as a font's or a drawing's dot gives) between two lines.
WITH_A_POINT = Batch("polyline", {}, [
    {"points": np.array([[0.0, 0.0], [3.0, 4.0]])},
    {"points": np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])},
    {"points": np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])}], False)


@examples(2)
@given(batch=batches(families=("bezier_spline", "catmull_rom", "polyline", "hermite"),
                     max_curves=3, max_segments=4, degenerate=False))
@example(batch=WITH_A_POINT)
def test_ode_is_each_curve_alone(batch):
    """The ODE (lengths and inversion) on a ragged batch: each curve as alone, within its
    tolerances of the reference. Few, non-degenerate examples: the ODE is the slowest
    method, and its give-ups on zero-speed joints are ``test_properties.py``'s."""
    curve = batch.ragged()
    u = torch.linspace(0, 1, 33, dtype=F64)
    with time_limit("ode", 60):
        L = torcharc.arc_length(curve, method="ode")
        t = _rows(torcharc.invert(curve, u, normalized=True, method="ode"))
    refs = batch.references()
    for i, ref in enumerate(refs):
        La = float(torcharc.arc_length(batch.alone(i), method="ode"))
        assert abs(float(L[i]) - La) <= ALONE_LENGTH["ode"] * La, (i, float(L[i]), La)
        assert abs(float(L[i]) - ref.length) <= LENGTH["ode"] * ref.length, (i, ref.length)
        if ref.length == 0.0:
            np.testing.assert_array_equal(t[i], u.numpy())          # t = u on a point
        assert t[i, 0] == 0.0 and t[i, -1] == 1.0 and (np.diff(t[i]) >= 0).all()
    ta = np.stack([_rows(torcharc.invert(batch.alone(i), u, normalized=True, method="ode"))
                   for i in range(batch.size)])
    tol, n = SPACING["ode"], u.shape[0]
    for i, ref in enumerate(refs):
        if ref.length == 0.0:
            continue
        sr = ref.s(np.concatenate([t[i], ta[i]]))
        assert np.abs(sr[:n] - u.numpy() * ref.length).max() <= tol * ref.length, i
        assert np.abs(sr[:n] - sr[n:]).max() <= 2 * tol * ref.length, i


# ---------------------------------------------------------------------------- spacing
@examples(5)
@given(batch=batches(), method=st.sampled_from(["table", "newton"]),
       parts=st.lists(st.integers(1, 12), min_size=5, max_size=5), per_curve=st.booleans())
def test_spacing_gives_each_curve_its_documented_count_packed(batch, method, parts,
                                                              per_curve):
    """``spacing=`` (one number, or one per curve) on a ragged batch:
    ``floor(L_b / spacing_b) + 1`` points per curve (the docstring's count, ``L_b`` from the
    reference), ``offsets`` their running sum, each curve's points at ``s = k·spacing_b``
    (reference) and equal to the curve alone at its ``t``, which rises from exactly 0."""
    refs = batch.references()
    Lr = np.array([ref.length for ref in refs])
    if Lr.max() == 0.0:
        return                               # every curve a point: see the count test below
    if per_curve:                            # a point's spacing: a part of the longest curve
        each = np.where(Lr > 0, Lr, Lr.max()) / np.array(parts[:batch.size]) * 0.9871
    else:
        each = np.full(batch.size, Lr.max() / parts[0] * 0.9871)
    spacing = torch.tensor(each, dtype=F64) if per_curve else float(each[0])
    curve = batch.ragged()
    with time_limit(f"sample_constant_speed(spacing=, method={method!r})"):
        samples = torcharc.sample_constant_speed(curve, spacing=spacing, method=method)
    assert isinstance(samples, torcharc.PackedSamples)
    points, t, offsets = samples
    assert offsets.dtype == torch.int64 and offsets.shape == (batch.size + 1,)
    assert int(offsets[0]) == 0 and int(offsets[-1]) == t.shape[0] == points.shape[0]
    assert points.shape[1:] == (curve.dim,) and t.ndim == 1
    counts = offsets.diff().tolist()
    split = samples.split()
    assert len(split) == batch.size
    for i, (ref, (p, tb)) in enumerate(zip(refs, split, strict=True)):
        ratio = ref.length / each[i]
        want = {math.floor(ratio) + 1}
        if abs(ratio - round(ratio)) <= 1e-10 * max(ratio, 1.0):
            want = {round(ratio), round(ratio) + 1}              # rounding decides
        assert counts[i] in want, (i, counts[i], ratio)
        assert p.shape == (counts[i], curve.dim) and tb.shape == (counts[i],)
        assert float(tb[0]) == 0.0 and bool((tb.diff() >= 0).all()) and float(tb[-1]) <= 1.0
        torch.testing.assert_close(p, batch.alone(i)(tb), rtol=0, atol=1e-13 * (
            batch.extent(i) + batch.magnitude(i)))
        if ref.length > 0:
            err = np.abs(ref.s(_rows(tb)) - each[i] * np.arange(counts[i])).max()
            assert err <= SPACING[method] * ref.length, (i, err / ref.length)


def test_spacing_on_zero_length_curves_gives_one_point_each():
    """A curve of length 0 gets ``floor(0 / spacing) + 1 = 1`` point, at ``t = 0``."""
    dot = torch.tensor([[1.0, 2.0]] * 3, dtype=F64)
    line = torch.tensor([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [3.0, 4.0]], dtype=F64)
    curve = torcharc.Polyline.ragged([dot, line, dot[:2]])
    points, t, offsets = torcharc.sample_constant_speed(curve, spacing=2.0, method="newton")
    assert offsets.tolist() == [0, 1, 5, 6]                      # 7 / 2 -> 4 points
    torch.testing.assert_close(points[[0, 5]], dot[:2])
    assert t[[0, 1, 5]].tolist() == [0.0, 0.0, 0.0]
    torch.testing.assert_close(points[1:5], torch.tensor(
        [[0.0, 0.0], [2.0, 0.0], [3.0, 1.0], [3.0, 3.0]], dtype=F64), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- packing
def _same_curve(a, b, closed: bool, names) -> None:
    assert type(a) is type(b) and a.batch_shape == () and a.closed == closed
    for name in names:
        torch.testing.assert_close(getattr(a, name), getattr(b, name), rtol=0, atol=0)


@examples(15)
@given(batch=batches(), seed=st.integers(0, 2**16), data=st.data())
def test_indexing_iteration_and_from_packed_give_back_the_curves(batch, seed, data):
    """``curve(i)``, ``ragged[i]`` (also negative ``i``) and iteration give back each curve as
    made alone (same class, data and flag); evaluation (shared and per-curve ``t``) is each
    curve's; the packed storage is the curves' rows in order with offsets their running
    count, and ``from_packed`` of it is the same batch; a permuted list permutes every
    answer."""
    curve = batch.ragged()
    B = batch.size
    names = list(batch.data[0])
    assert len(curve) == B and curve.family is batch.cls
    alone = [batch.alone(i) for i in range(B)]
    items = list(curve)
    assert len(items) == B
    t = _per_curve_parameters(batch, seed)
    shared = torch.linspace(0, 1, 7, dtype=F64)
    d_shared = curve.derivatives(shared, 1)
    d_each = curve.derivatives(t, 1)
    for i in range(B):
        for got in (curve.curve(i), curve[i], curve[i - B], items[i]):
            _same_curve(got, alone[i], batch.flag(i), names)
        # batched and lone evaluation agree to rounding (batched kernels may round apart;
        # a rational derivative cancels terms of the size of its largest values)
        for k, d in enumerate(alone[i].derivatives(shared, 1)):
            torch.testing.assert_close(d_shared[k][i], d, rtol=1e-14, atol=1e-12 * float(
                d.abs().max()))
        for k, d in enumerate(alone[i].derivatives(t[i], 1)):
            torch.testing.assert_close(d_each[k][i], d, rtol=1e-14, atol=1e-12 * float(
                d.abs().max()))
    torch.testing.assert_close(curve.num_segments, torch.tensor(
        [a.breakpoints.shape[-1] - 1 for a in alone]))
    assert curve.closed == all(batch.flag(i) for i in range(B))
    for bad in (B, -B - 1):
        with pytest.raises(IndexError, match=f"curve index {bad} out of range for a batch "
                                             f"of {B}"):
            curve[bad]
    with pytest.raises(TypeError, match="indexed by an int"):
        curve[0:1]
    # packed storage and from_packed
    packed = {}
    for name in names:
        values, offsets = getattr(curve, name), getattr(curve, f"{name}_offsets")
        counts = [len(d[name]) for d in batch.data]
        assert offsets.tolist() == np.concatenate([[0], np.cumsum(counts)]).tolist()
        np.testing.assert_array_equal(values.numpy(), np.concatenate(
            [d[name] for d in batch.data]))
        packed[name] = (values, offsets)
    first = names[0]
    rest = {k: v for k, v in packed.items() if k != first}
    again = batch.cls.from_packed(*packed[first], **rest, **batch._kwargs(batch.closed))
    assert isinstance(again, RaggedCurve) and again.batch_shape == (B,)
    torch.testing.assert_close(again(t), curve(t), rtol=0, atol=0)
    for i in range(B):
        _same_curve(again[i], alone[i], batch.flag(i), names)
    # a permuted list is the permuted batch
    order = data.draw(st.permutations(range(B)))
    permuted = Batch(batch.family, batch.options, [batch.data[i] for i in order],
                     [batch.flag(i) for i in order]
                     if isinstance(batch.closed, list) else batch.closed)
    other = permuted.ragged()
    torch.testing.assert_close(other(shared), curve(shared)[list(order)], rtol=0, atol=0)
    with time_limit("arc_length"):
        torch.testing.assert_close(torcharc.arc_length(other),
                                   torcharc.arc_length(curve)[list(order)], rtol=1e-14, atol=0)
