"""Property-based tests: random curves of every family, every method, independent references.

Hypothesis draws batches of curves of one family and structure — Bezier curves of degree 1
to 7, Bezier splines of degree 1 to 3, Catmull-Rom (uniform, centripetal, chordal; open and
closed), Hermite, B-splines and NURBS (clamped, custom and periodic knots), polylines, arcs,
circles, helices and function curves — with repeated, collinear and coincident control
points, zero-length pieces, control points on end points, near-coincident nudges and scales
from 1e-8 to 1e8, in random batch shapes. Every answer is checked against the NumPy/SciPy
references of ``reference.py`` (closed forms, or ``scipy.integrate.quad_vec`` piece by piece
and split at every critical point of the speed), never against torcharc itself.

Profiles (registered in ``conftest.py``): the default ``properties`` profile is
derandomised and small, for CI; ``TORCHARC_SLOW=1`` or ``HYPOTHESIS_PROFILE=slow`` runs
many more examples with shrinking; ``HYPOTHESIS_PROFILE=dev`` is derandomised with
shrinking, to find minimal failing examples. Every call into torcharc runs under a
``SIGALRM`` guard, so a call that does not return fails its test instead of blocking.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field

import numpy as np
import pytest
import reference as R
import torch
from conftest import LENGTH, S_OF_T, SPACING, CallTimeout, examples, time_limit
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import torcharc
from torcharc import methods

F64 = torch.float64
F32 = torch.float32



#: float32: relative length and spacing error of every method on well-conditioned curves.
FLOAT32 = 1e-5
#: Uniform targets of every spacing measurement.
TARGETS = 1001

INVERSIONS = ("table", "newton", "ode")
LENGTHS = ("quadrature", "table", "ode")


# ---------------------------------------------------------------------------- cases
def _fmt(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _fmt(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_fmt(v) for v in value)
    return value


@dataclass
class Case:
    """A batch of curves of one family and structure.

    Attributes:
        family: a key of ``BUILDERS``.
        structure: what the batch shares (degree, segment count, knots, flags).
        data: one dict of float64 NumPy arrays per curve.
        batch_shape: the batch shape the curves are arranged in (``()`` for one curve).
    """

    family: str
    structure: dict
    data: list[dict]
    batch_shape: tuple = ()
    refs: list = field(default=None, repr=False, compare=False)

    def __repr__(self) -> str:
        return (f"Case(family={self.family!r}, structure={_fmt(self.structure)!r}, "
                f"batch_shape={self.batch_shape!r}, data={_fmt(self.data)!r})")

    @property
    def size(self) -> int:
        return len(self.data)

    def single(self, i: int) -> Case:
        return Case(self.family, self.structure, [self.data[i]], (),
                    None if self.refs is None else [self.refs[i]])

    def curve(self, dtype=F64, requires_grad: bool = False):
        """The torcharc curve of the batch; with ``requires_grad`` also its leaf tensors."""
        stacked = {k: torch.as_tensor(np.stack([d[k] for d in self.data]), dtype=F64).to(dtype)
                   for k in self.data[0]}
        stacked = {k: v.reshape(tuple(self.batch_shape) + tuple(v.shape[1:]))
                   for k, v in stacked.items()}
        if requires_grad:
            stacked = {k: v.requires_grad_(True) for k, v in stacked.items()}
        curve = BUILDERS[self.family](self.structure, stacked)
        return (curve, list(stacked.values())) if requires_grad else curve

    def references(self, dtype=F64) -> list[R.Reference]:
        """One independent reference per curve (of the data rounded to ``dtype``)."""
        if dtype == F64 and self.refs is not None:
            return self.refs
        out = []
        for d in self.data:
            if dtype != F64:
                d = {k: np.asarray(v, dtype=np.float32).astype(np.float64) for k, v in d.items()}
            out.append(REFERENCES[self.family](self.structure, d))
        if dtype == F64:
            self.refs = out
        return out

    def flat(self, x: torch.Tensor) -> np.ndarray:
        """``(*batch, N)`` -> ``(B, N)`` float64 NumPy, rows in the order of ``data``."""
        return x.detach().to(F64).reshape(self.size, -1).numpy()


def _bezier_spline(s, d):
    return torcharc.BezierSpline(d["points"], degree=s["degree"])


def _bspline(s, d):
    return torcharc.BSpline(d["points"], degree=s["degree"], knots=s.get("knots"),
                            weights=d.get("weights"), closed=s["closed"])


def _function(s, d):
    p = d["params"]
    fn = FUNCTIONS[s["template"]][0]
    return torcharc.FunctionCurve(lambda t: fn(p, t), batch_shape=p.shape[:-1], dtype=p.dtype)


BUILDERS = {
    "bezier": lambda s, d: torcharc.Bezier(d["points"]),
    "bezier_spline": _bezier_spline,
    "catmull_rom": lambda s, d: torcharc.CatmullRom(d["points"], alpha=s["alpha"],
                                                    closed=s["closed"]),
    "hermite": lambda s, d: torcharc.Hermite(d["points"], d["tangents"]),
    "bspline": _bspline,
    "polyline": lambda s, d: torcharc.Polyline(d["points"], closed=s["closed"]),
    "arc": lambda s, d: torcharc.Arc(d["radius"], center=d["center"],
                                     start_angle=d["start"], sweep=d["sweep"]),
    "circle": lambda s, d: torcharc.Circle(d["radius"], center=d["center"],
                                           start_angle=d["start"]),
    "helix": lambda s, d: torcharc.Helix(d["radius"], d["pitch"], d["turns"]),
    "function": _function,
}

REFERENCES = {
    "bezier": lambda s, d: R.bezier(d["points"]),
    "bezier_spline": lambda s, d: R.bezier_spline(d["points"], s["degree"]),
    "catmull_rom": lambda s, d: R.catmull_rom(d["points"], s["alpha"], s["closed"]),
    "hermite": lambda s, d: R.hermite(d["points"], d["tangents"]),
    "bspline": lambda s, d: R.bspline(d["points"], s["degree"], s.get("knots"),
                                      d.get("weights"), s["closed"]),
    "polyline": lambda s, d: R.polyline(d["points"], s["closed"]),
    "arc": lambda s, d: R.arc(float(d["radius"]), float(d["sweep"])),
    "circle": lambda s, d: R.arc(float(d["radius"]), 2 * math.pi),
    "helix": lambda s, d: R.helix(float(d["radius"]), float(d["pitch"]), float(d["turns"])),
    "function": lambda s, d: R.function_reference(*FUNCTIONS[s["template"]][1](d["params"])),
}


# Function curves: (torch fn(params, t), numpy (velocity, acceleration) from params).
def _lissajous_torch(p, t):
    A, B, a, b, phi = (p[..., i, None] for i in range(5))
    return torch.stack([A * torch.sin(2 * math.pi * a * t + phi),
                        B * torch.sin(2 * math.pi * b * t)], -1)


def _lissajous_np(p):
    A, B, a, b, phi = p
    wa, wb = 2 * math.pi * a, 2 * math.pi * b

    def v(t):
        return np.stack([A * wa * np.cos(wa * t + phi), B * wb * np.cos(wb * t)], -1)

    def acc(t):
        return np.stack([-A * wa**2 * np.sin(wa * t + phi), -B * wb**2 * np.sin(wb * t)], -1)

    return v, acc


def _spiral_torch(p, t):
    r0, k, w = (p[..., i, None] for i in range(3))
    r = r0 + k * t
    return torch.stack([r * torch.cos(w * t), r * torch.sin(w * t)], -1)


def _spiral_np(p):
    r0, k, w = p

    def v(t):
        r = r0 + k * t
        c, s = np.cos(w * t), np.sin(w * t)
        return np.stack([k * c - r * w * s, k * s + r * w * c], -1)

    def acc(t):
        r = r0 + k * t
        c, s = np.cos(w * t), np.sin(w * t)
        return np.stack([-2 * k * w * s - r * w**2 * c, 2 * k * w * c - r * w**2 * s], -1)

    return v, acc


def _cusp_torch(p, t):
    c, t0 = p[..., 0, None], p[..., 1, None]
    x = t - t0
    return torch.stack([c * x * x, c * x * x * x], -1)


def _cusp_np(p):
    c, t0 = p
    return (lambda t: np.stack([2 * c * (t - t0), 3 * c * (t - t0) ** 2], -1),
            lambda t: np.stack([2 * c * np.ones_like(t), 6 * c * (t - t0)], -1))


FUNCTIONS = {"lissajous": (_lissajous_torch, _lissajous_np),
             "spiral": (_spiral_torch, _spiral_np),
             "cusp": (_cusp_torch, _cusp_np)}


# ---------------------------------------------------------------------------- strategies
DEGENERACIES = ("repeat", "coincident", "collinear", "nudge", "on_neighbour")


@st.composite
def coordinates(draw, n: int, D: int, scale: float, coincident: bool = True) -> np.ndarray:
    """``(n, D)`` points: a small integer grid (exact coincidences and collinearities) or
    thousandths, then a few degeneracies (all points on one only if ``coincident``), times
    ``scale`` plus an offset."""
    if draw(st.booleans()):
        a = draw(hnp.arrays(np.int64, (n, D), elements=st.integers(-4, 4))).astype(np.float64)
    else:
        a = draw(hnp.arrays(np.int64, (n, D), elements=st.integers(-1000, 1000))) / 1000.0
    kinds = DEGENERACIES if coincident else tuple(d for d in DEGENERACIES if d != "coincident")
    ops = draw(st.lists(st.tuples(st.sampled_from(kinds), st.integers(0, n - 1),
                                  st.integers(3, 12)), max_size=3))
    for op, i, k in ops:
        j = (i + 1) % n
        if op == "repeat":
            a[j] = a[i]
        elif op == "coincident":
            a[:] = a[i]
        elif op == "collinear":
            d = a[j] - a[i]
            if not d.any():
                d = np.ones(D)
            a = a[i] + np.outer(a @ d / (d @ d), d)
        elif op == "nudge":
            a[i, 0] += 2.0 ** -(2 * k)
        elif op == "on_neighbour":
            a[i] = a[i - 1]
    offset = draw(st.integers(-3, 3)) * 10.0
    return (a + offset) * scale


def scales() -> st.SearchStrategy[float]:
    return st.integers(-8, 8).map(lambda e: 10.0 ** e)


SEGMENT_OPS = ("on_start", "on_end", "midpoint", "zero_length")


@st.composite
def spline_points(draw, degree: int, m: int, D: int, scale: float) -> np.ndarray:
    """Control points of a degree-``degree`` spline of ``m`` segments, with some segments
    made straight lines whose control points sit on an end point or at the chord's
    thirds, or of zero length (all their points on the joint)."""
    pts = draw(coordinates(degree * m + 1, D, 1.0))
    ops = draw(st.lists(st.tuples(st.sampled_from(SEGMENT_OPS), st.integers(0, m - 1)),
                        max_size=4))
    for op, k in ops:
        a, b = pts[degree * k], pts[degree * (k + 1)]
        inner = range(degree * k + 1, degree * (k + 1))
        for j, idx in enumerate(inner, start=1):
            if op == "on_start":
                pts[idx] = a
            elif op == "on_end":
                pts[idx] = b
            elif op == "midpoint":
                pts[idx] = a + (b - a) * (j / degree)
        if op == "zero_length":
            pts[degree * k: degree * (k + 1) + 1] = a
    return pts * scale


def _structure(family: str, max_segments: int):
    dims = st.sampled_from([2, 3])
    if family == "bezier":
        return st.fixed_dictionaries({"degree": st.integers(1, 7), "dim": dims})
    if family == "bezier_spline":
        return st.fixed_dictionaries({"degree": st.integers(1, 3),
                                      "segments": st.integers(1, max_segments), "dim": dims})
    if family == "catmull_rom":
        return st.fixed_dictionaries({"alpha": st.sampled_from([0.0, 0.5, 1.0]),
                                      "closed": st.booleans(),
                                      "count": st.integers(2, max_segments + 1), "dim": dims})
    if family == "hermite":
        return st.fixed_dictionaries({"count": st.integers(2, max_segments + 1), "dim": dims})
    if family == "polyline":
        return st.fixed_dictionaries({"closed": st.booleans(),
                                      "count": st.integers(2, max_segments + 1), "dim": dims})
    if family == "bspline":
        return bspline_structures(max_segments)
    if family == "function":
        return st.fixed_dictionaries({"template": st.sampled_from(sorted(FUNCTIONS))})
    return st.just({})


@st.composite
def bspline_structures(draw, max_segments: int) -> dict:
    p = draw(st.integers(1, 5))
    n = draw(st.integers(p + 1, p + max_segments))
    closed = draw(st.booleans())
    out = {"degree": p, "count": n, "closed": closed, "dim": draw(st.sampled_from([2, 3])),
           "rational": draw(st.booleans())}
    kind = "periodic" if closed else draw(st.sampled_from(["clamped", "custom", "unclamped"]))
    if kind == "custom":
        inner = sorted(draw(st.lists(st.integers(1, 7), min_size=n - p - 1,
                                     max_size=n - p - 1)))
        # Multiplicity at most p keeps the curve continuous.
        if not inner or max(inner.count(v) for v in inner) <= p:
            span = draw(st.sampled_from([1.0, 5.0, 1e-3]))
            knots = np.array([0.0] * (p + 1) + [v / 8 for v in inner] + [1.0] * (p + 1)) * span
            out["knots"] = knots
    elif kind == "unclamped":
        out["knots"] = np.arange(n + p + 1, dtype=np.float64)
    return out


def _without_point_spans(pts: np.ndarray, degree: int, closed: bool, scale: float) -> np.ndarray:
    """``pts`` with every run of ``degree + 1`` coincident control points (a span that is a
    point) broken by moving its last point by ``scale``."""
    pts = pts.copy()
    n = len(pts)
    for i in range(n if closed else n - degree):
        window = [(i + j) % n for j in range(degree + 1)]
        if (pts[window] == pts[window[0]]).all():
            pts[window[-1], 0] += scale
    return pts


@st.composite
def curve_data(draw, family: str, structure: dict) -> dict:
    scale = draw(scales())
    if family == "bezier":
        n, D = structure["degree"] + 1, structure["dim"]
        return {"points": draw(coordinates(n, D, scale))}
    if family == "bezier_spline":
        d, m, D = structure["degree"], structure["segments"], structure["dim"]
        return {"points": draw(spline_points(d, m, D, scale))}
    if family in ("catmull_rom", "polyline"):
        n = structure["count"] + (1 if structure["closed"] and structure["count"] < 3 else 0)
        return {"points": draw(coordinates(n, structure["dim"], scale))}
    if family == "hermite":
        n, D = structure["count"], structure["dim"]
        return {"points": draw(coordinates(n, D, scale)),
                "tangents": draw(coordinates(n, D, scale))}
    if family == "bspline":
        n, D = structure["count"], structure["dim"]
        # Spans whose control points coincide (speed = rounding noise) have their own tests.
        pts = _without_point_spans(draw(coordinates(n, D, scale, coincident=False)),
                                   structure["degree"], structure["closed"], scale)
        out = {"points": pts}
        if structure["rational"]:
            w = draw(hnp.arrays(np.int64, (n,), elements=st.integers(-3, 3)))
            out["weights"] = 2.0 ** w.astype(np.float64)
        return out
    if family in ("arc", "circle"):
        radius = draw(st.integers(0, 4)) * scale
        out = {"radius": np.array(radius), "center": np.array(
            [draw(st.integers(-3, 3)) * scale, draw(st.integers(-3, 3)) * scale]),
            "start": np.array(draw(st.integers(-4, 4)) * math.pi / 4)}
        if family == "arc":
            out["sweep"] = np.array(draw(st.sampled_from([-2.0, -1.0, -0.25, 0.5, 1.0, 2.0]))
                                    * math.pi)
        return out
    if family == "helix":
        return {"radius": np.array(draw(st.integers(0, 3)) * scale),
                "pitch": np.array(draw(st.integers(0, 3)) * scale),
                "turns": np.array(draw(st.sampled_from([0.5, 1.0, 2.5])))}
    if family == "function":
        t = structure["template"]
        if t == "lissajous":
            p = [draw(st.integers(1, 3)) * scale, draw(st.integers(1, 3)) * scale,
                 draw(st.integers(1, 3)), draw(st.integers(1, 3)),
                 draw(st.sampled_from([0.0, math.pi / 2, 1.0]))]
        elif t == "spiral":
            p = [draw(st.integers(0, 2)) * scale, draw(st.integers(1, 3)) * scale,
                 draw(st.sampled_from([1.0, 2 * math.pi, 10.0]))]
        else:
            p = [draw(st.integers(1, 3)) * scale, draw(st.sampled_from([0.0, 0.3, 0.5, 1.0]))]
        return {"params": np.array(p, dtype=np.float64)}
    raise AssertionError(family)


def batch_shapes(count: int) -> st.SearchStrategy[tuple]:
    shapes = [(count,), (1, count), (count, 1)]
    if count == 1:
        shapes.insert(0, ())
    if count % 2 == 0 and count > 2:
        shapes.append((2, count // 2))
    return st.sampled_from(shapes)


FAMILIES = ("bezier", "bezier_spline", "catmull_rom", "hermite", "bspline", "polyline",
            "arc", "circle", "helix", "function")
PIECEWISE = ("bezier_spline", "catmull_rom", "hermite", "bspline", "polyline")


@st.composite
def cases(draw, families=FAMILIES, max_batch: int = 3, max_segments: int = 6) -> Case:
    family = draw(st.sampled_from(families))
    structure = draw(_structure(family, max_segments))
    count = draw(st.integers(1, max_batch))
    data = [draw(curve_data(family, structure)) for _ in range(count)]
    return Case(family, structure, data, draw(batch_shapes(count)))


# ---------------------------------------------------------------------------- the curves
def _points_case(family, structure, points, **extra) -> Case:
    return Case(family, structure, [{"points": np.asarray(points, dtype=np.float64), **extra}],
                (1,))


#: Defect 1: the default table misses its tolerance (an 8x wider interval at the slow point).
SLOW_POINT_QUADRATIC = _points_case("bezier", {"degree": 2, "dim": 2},
                                    [[706., 980.], [431., 460.], [389., 925.]])
#: Defect 2: three straight lines with zero speed at their ends; two Newton steps fall short.
ZERO_SPEED_LINES = _points_case(
    "bezier_spline", {"degree": 2, "segments": 3, "dim": 2},
    [[837., 950.], [837., 950.], [418., 950.], [418., 950.], [627., 588.], [627., 588.],
     [837., 950.]])


def _joint_line(m: int = 47, k: int = 12) -> Case:
    pts = np.zeros((2 * m + 1, 2))
    pts[:, 0] = np.arange(2 * m + 1) / 2.0
    pts[2 * k + 1] = pts[2 * k]
    return _points_case("bezier_spline", {"degree": 2, "segments": m, "dim": 2}, pts)


#: Defect 3: a line of 47 unit quadratics, segment 12's control point on its start; k/m
#: rounds below 12 and the joint is evaluated on the wrong piece (the ODE never returns).
JOINT_LINE = _joint_line()
#: Defect 3: two straight quadratics, each with its control point on its start, so the speed
#: is 0 at the joint t = 1/2 (exact in binary).
ZERO_SPEED_JOINT = _points_case("bezier_spline", {"degree": 2, "segments": 2, "dim": 2},
                                [[0., 0.], [0., 0.], [1., 0.], [1., 0.], [2., 0.]])
#: The ODE gave up (StepBudgetError) on this 6-segment cubic spline — a straight line out
#: with zero speed at its start, a line back with zero speed at its end, four zero-length
#: segments — in a batch of shape (1,), where with batch shape () it answered: per-curve
#: parameters are evaluated in the power basis, whose rounding near the zero speed made the
#: piece search split off slivers whose speed is rounding noise (tests/test_ode.py).
ODE_BATCH_OF_ONE = _points_case("bezier_spline", {"degree": 3, "segments": 6, "dim": 2},
                                [[0., 0.]] * 3 + [[1., 0.]] + [[0., 0.]] * 15)
#: The ODE gave up (StepBudgetError) on this degree-1 NURBS with a span 1e-8 as long as its
#: neighbours (found by hypothesis).
NURBS_TINY_SPAN = Case(
    "bspline", {"degree": 1, "count": 7, "closed": False, "dim": 3, "rational": True},
    [{"points": np.array([[2.3, 1.6, 1.8], [2.1, 1.8, 1.8], [1.8, 1.8, 1.8],
                          [1.80000001, 1.8, 1.8], [1.8, 1.8, 1.8], [1.9, 1.8, 1.8],
                          [2.2, 1.8, 1.8]]) * 1e-6,
      "weights": np.array([1.0, 2.0, 2.0, 0.5, 2.0, 4.0, 8.0])}], (1,))
#: Defect 9: a zero-length first segment.
ZERO_FIRST_SEGMENT = _points_case("bezier_spline", {"degree": 3, "segments": 2, "dim": 2},
                                  [[0., 0.], [0., 0.], [0., 0.], [0., 0.], [1., 2.], [3., 2.],
                                   [4., 0.]])


# ---------------------------------------------------------------------------- helpers
def spacing_errors(case: Case, t: torch.Tensor, u: np.ndarray, dtype=F64) -> np.ndarray:
    """``max |s_ref(t) - u·L| / L`` per curve (NaN for zero-length curves)."""
    rows = case.flat(t)
    out = []
    for ref, row in zip(case.references(dtype), rows, strict=True):
        if ref.length == 0.0:
            out.append(np.nan)
            continue
        out.append(float(np.max(np.abs(ref.s(row) - u * ref.length)) / ref.length))
    return np.asarray(out)


class NoAnswer(AssertionError):
    """A call gave no answer: it ran past its time limit or gave up (an ODE step budget)."""


@contextlib.contextmanager
def answered(what: str, seconds: float | None = None):
    """Run the body under [`time_limit`][conftest.time_limit]; a hang, or a solver that gives
    up (``RuntimeError``, e.g. the ODE's step budget), fails as one [`NoAnswer`][NoAnswer]
    (one failure, whichever of the two a slow machine sees first)."""
    try:
        with time_limit(what, seconds):
            yield
    except (CallTimeout, RuntimeError) as err:
        raise NoAnswer(f"{what}: no answer ({type(err).__name__}: {err})") from err


def invert(case: Case, method: str, u: torch.Tensor, dtype=F64, curve=None) -> torch.Tensor:
    curve = case.curve(dtype) if curve is None else curve
    with answered(f"invert(method={method!r}) on {case.family}"):
        return torcharc.invert(curve, u.to(dtype), normalized=True, method=method)


def targets(dtype=F64) -> torch.Tensor:
    return torch.linspace(0.0, 1.0, TARGETS, dtype=dtype)


def _check_tolerance(errors: np.ndarray, tol: float, what: str) -> None:
    finite = errors[~np.isnan(errors)]
    worst = float(finite.max()) if finite.size else 0.0
    assert worst <= tol, f"{what}: spacing errors {errors.tolist()} exceed {tol:.1e}"


# ---------------------------------------------------------------------------- the reference
def test_reference_matches_closed_forms():
    """The references agree with closed forms: a cusp, a polyline, a NURBS quarter circle."""
    import problems

    t = np.linspace(0.0, 1.0, 1001)
    cusp = R.bezier(np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]]))
    assert np.abs(cusp.s(t) - problems.cusp_closed_form_s(t)).max() <= 1e-15 * cusp.length
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [-2.0, 4.5], [1e-3, 0.0]])
    for ref in (R.bezier_spline(pts, 1), R.bspline(pts, 1)):
        line = R.polyline(pts)
        assert abs(ref.length - line.length) <= 1e-15 * line.length
        assert np.abs(ref.s(t) - line.s(t)).max() <= 1e-14 * line.length
    # The rational quadratic quarter circle: weights 1, sqrt(1/2), 1; s = (π/2)·r·θ/(π/2).
    r = 2.5
    quarter = R.bspline(np.array([[r, 0.0], [r, r], [0.0, r]]), 2,
                        weights=np.array([1.0, math.sqrt(0.5), 1.0]))
    assert abs(quarter.length - math.pi * r / 2) <= 1e-15 * quarter.length
    # A point on the arc at parameter t has angle θ(t); s = r·θ.
    w = math.sqrt(0.5)
    x = ((1 - t) ** 2 * r + 2 * t * (1 - t) * w * r) / ((1 - t) ** 2 + 2 * t * (1 - t) * w + t**2)
    y = (2 * t * (1 - t) * w * r + t**2 * r) / ((1 - t) ** 2 + 2 * t * (1 - t) * w + t**2)
    assert np.abs(quarter.s(t) - r * np.arctan2(y, x)).max() <= 1e-14 * quarter.length


def test_reference_matches_mpmath():
    """Piece lengths of a degree-7 Bezier with a repeated point and of a closed centripetal
    Catmull-Rom spline against mpmath.quad at 30 digits, speed evaluated in mpmath."""
    import mpmath as mp

    rng = np.random.default_rng(7)
    ctrl = rng.normal(size=(8, 3))
    ctrl[3] = ctrl[2]
    mp.mp.dps = 30
    for ref in (R.bezier(ctrl), R.catmull_rom(rng.normal(size=(4, 2)), 0.5, True)):
        for p in range(ref.pieces.count):
            h = [[mp.mpf(float(v)) for v in row] for row in ref.pieces.hodograph[p]]
            n = len(h) - 1

            def speed(x, h=h, n=n):
                b = [mp.binomial(n, i) * x**i * (1 - x) ** (n - i) for i in range(n + 1)]
                return mp.sqrt(sum(sum(b[i] * h[i][d] for i in range(n + 1)) ** 2
                                   for d in range(len(h[0]))))

            a = ref.anchors[p]
            exact = sum(mp.quad(speed, [a[i], a[i + 1]]) for i in range(len(a) - 1))
            assert abs(float(exact) - ref.piece_length[p]) <= 1e-15 * ref.length


# ---------------------------------------------------------------------------- lengths
@pytest.mark.parametrize("method", LENGTHS)
@examples(4)
@given(case=cases())
@example(case=SLOW_POINT_QUADRATIC)
@example(case=ZERO_SPEED_LINES)
@example(case=ZERO_FIRST_SEGMENT)
def test_lengths_match_reference(case, method):
    """``L`` and ``s(t)`` at spread parameters and at every breakpoint, within each method's
    tolerance of the reference."""
    curve = case.curve()
    refs = case.references()
    with answered(f"arc_length(method={method!r}) on {case.family}"):
        L = case.flat(torcharc.arc_length(curve, method=method)).reshape(-1)
        t = torch.cat([torch.linspace(0, 1, 17, dtype=F64) ** 1.5, curve.breakpoints.reshape(-1)])
        t = torch.sort(t.unique()).values
        s = case.flat(torcharc.arc_length(curve, t, method=method))
    for i, ref in enumerate(refs):
        assert abs(L[i] - ref.length) <= LENGTH[method] * ref.length, (i, L[i], ref.length)
        err = np.abs(s[i] - ref.s(t.numpy())).max()
        assert err <= S_OF_T[method] * ref.length, (i, err / max(ref.length, 1e-300))


# ---------------------------------------------------------------------------- inversion
@pytest.mark.parametrize("method", INVERSIONS)
@examples(4)
@given(case=cases())
@example(case=ZERO_SPEED_LINES)
@example(case=ZERO_SPEED_JOINT)
@example(case=ODE_BATCH_OF_ONE)
def test_invert_is_monotone_with_exact_ends(case, method):
    """``t(u)`` is finite, non-decreasing, ``t(0) = 0`` and ``t(1) = 1`` exactly (``t = u``
    on a curve whose length evaluates to exactly 0)."""
    u = targets()
    curve = case.curve()
    t = case.flat(invert(case, method, u, curve=curve))
    with time_limit("arc_length"):
        L = case.flat(torcharc.arc_length(curve)).reshape(-1)
    assert np.isfinite(t).all()
    for row, length in zip(t, L, strict=True):
        if length == 0.0:
            np.testing.assert_array_equal(row, u.numpy())
            continue
        assert row[0] == 0.0 and row[-1] == 1.0, (row[0], row[-1])
        assert (np.diff(row) >= 0).all(), np.diff(row).min()


def _zero_first_piece(case: Case) -> Case:
    """The case with its first segment collapsed onto its start point."""
    data = []
    for d in case.data:
        p = d["points"].copy()
        k = case.structure.get("degree", 1)
        p[1:k + 1] = p[0]
        data.append({**d, "points": p})
    return Case(case.family, case.structure, data, case.batch_shape)


@pytest.mark.parametrize("method", INVERSIONS)
@examples(3)
@given(case=cases(families=("bezier_spline", "polyline")).map(_zero_first_piece))
@example(case=ZERO_FIRST_SEGMENT)
def test_start_is_exactly_zero_after_a_zero_length_first_piece(case, method):
    """``t(0) = 0`` exactly (the documented start), also when the first piece has zero
    length (every ``t`` in it is the same point, but gradients reach other control points)."""
    t = case.flat(invert(case, method, targets()))
    assert (t[:, 0] == 0.0).all(), t[:, 0]


@examples(6)
@given(case=cases())
@example(case=SLOW_POINT_QUADRATIC)
def test_default_table_meets_its_tol(case):
    """The default table's spacing error is at most its ``tol``
    (``default_table_tol(float64)``) on every curve."""
    t = invert(case, "table", targets())
    _check_tolerance(spacing_errors(case, t, targets().numpy()), SPACING["table"], "table")


@examples(6)
@given(case=cases())
@example(case=ZERO_SPEED_LINES)
def test_newton_converges(case):
    """Newton's spacing error is at most 1e-12 (float64)."""
    t = invert(case, "newton", targets())
    _check_tolerance(spacing_errors(case, t, targets().numpy()), SPACING["newton"], "newton")


@examples(4)
@given(case=cases())
@example(case=ZERO_SPEED_JOINT)
@example(case=ODE_BATCH_OF_ONE)
@example(case=NURBS_TINY_SPAN)
def test_ode_meets_its_tolerance(case):
    """The ODE's spacing error at its defaults is at most 1e-7 (float64)."""
    t = invert(case, "ode", targets())
    _check_tolerance(spacing_errors(case, t, targets().numpy()), SPACING["ode"], "ode")


@pytest.mark.parametrize("method", INVERSIONS)
def test_zero_speed_joint_is_answered(method):
    """Every method answers (within its tolerance) on a straight line of 47 quadratics whose
    segment 12 has its control point on its start, at the targets of the issue."""
    u = torch.tensor([12.5 / 47, 12.0 / 47, 0.5], dtype=F64)
    t = invert(JOINT_LINE, method, u)
    _check_tolerance(spacing_errors(JOINT_LINE, t, u.numpy()), SPACING[method], method)


@pytest.mark.parametrize("method", INVERSIONS)
@examples(3)
@given(case=cases(max_batch=4))
@example(case=ODE_BATCH_OF_ONE)
def test_batch_matches_alone(case, method):
    """Each curve's ``t(u)`` inside a random batch agrees with its answer alone to within
    twice the method's spacing tolerance, and both meet it."""
    u = targets()
    batched = invert(case, method, u)
    alone = torch.stack([invert(case.single(i), method, u).reshape(-1)
                         for i in range(case.size)])
    tol = SPACING[method]
    eb = spacing_errors(case, batched, u.numpy())
    ea = spacing_errors(case, alone, u.numpy())
    _check_tolerance(eb, tol, f"{method} in a batch")
    _check_tolerance(ea, tol, f"{method} alone")
    for ref, b, a in zip(case.references(), case.flat(batched), case.flat(alone), strict=True):
        if ref.length > 0:
            diff = np.abs(ref.s(b) - ref.s(a)).max() / ref.length
            assert diff <= 2 * tol, diff


# ---------------------------------------------------------------------------- evaluation at joints
@examples(10)
@given(case=cases(families=PIECEWISE, max_batch=2, max_segments=40))
@example(case=JOINT_LINE)
def test_joint_evaluates_on_the_right_piece(case):
    """``curve.speed`` at every breakpoint is the speed of the piece to its right."""
    curve = case.curve()
    with time_limit("speed at the breakpoints"):
        t = curve.breakpoints.reshape(-1)
        v = case.flat(curve.speed(t))
    for row, ref in zip(v, case.references(), strict=True):
        exact = ref.speed(t.numpy())
        scale = max(float(np.abs(exact).max()), 1e-300)
        err = np.abs(row - exact).max() / scale
        assert err <= 1e-9, (err, row.tolist(), exact.tolist())


# ---------------------------------------------------------------------------- gradients
@pytest.mark.parametrize("method", INVERSIONS)
@examples(3)
@given(case=cases(), seed=st.integers(0, 3))
@example(case=ODE_BATCH_OF_ONE, seed=0)
def test_gradients_are_finite(case, method, seed):
    """Gradients of a loss of constant-speed samples reach the curve's data, finite."""
    curve, leaves = case.curve(requires_grad=True)
    n = 17
    w = torch.randn(*case.batch_shape, n, curve.dim, dtype=F64,
                    generator=torch.Generator().manual_seed(seed))
    with answered(f"sample_constant_speed(method={method!r}) and its backward"):
        pts = torcharc.sample_constant_speed(curve, n, method=method).points
        grads = torch.autograd.grad((pts * w).sum(), leaves, allow_unused=True)
    for leaf, g in zip(leaves, grads, strict=True):
        if g is not None:
            assert torch.isfinite(g).all(), (leaf.shape, g)


# ---------------------------------------------------------------------------- float32
def _well_conditioned(case: Case, refs) -> list[bool]:
    """float32 accuracy is promised where the curve is not lost in its coordinates' rounding:
    ``L >= max |coordinate| / 100`` and speed ``<= 100·L`` everywhere."""
    out = []
    u = np.linspace(0.0, 1.0, 257)
    for d, ref in zip(case.data, refs, strict=True):
        size = max(float(np.abs(v).max()) for v in d.values())
        ok = ref.length > 0 and size <= 100 * ref.length
        ok = ok and float(np.max(ref.speed(u))) <= 100 * ref.length
        out.append(bool(ok))
    return out


@pytest.mark.parametrize("method", INVERSIONS)
@examples(3)
@given(case=cases())
def test_float32(case, method):
    """float32 curves: finite, monotone, exact ends; lengths and spacing within 1e-5 on
    well-conditioned curves (data rounded to float32, reference in float64)."""
    u = targets(F32)
    t = invert(case, method, u, dtype=F32)
    rows = case.flat(t)
    assert np.isfinite(rows).all()
    assert (rows[:, 0] == 0).all() and (rows[:, -1] == 1).all(), rows[:, [0, -1]]
    assert (np.diff(rows, axis=-1) >= 0).all()
    refs = case.references(F32)
    good = _well_conditioned(case, refs)
    errors = spacing_errors(case, t, u.to(F64).numpy(), dtype=F32)
    for ok, err in zip(good, errors, strict=True):
        if ok:
            assert err <= FLOAT32, err


@pytest.mark.parametrize("dtype, nodes, count", [(F32, None, 64), (F64, None, 64),
                                                 (F32, 12, TARGETS), (F32, 16, TARGETS),
                                                 (F64, 8, TARGETS), (F64, 16, TARGETS)])
@examples(3)
@given(case=cases())
@example(case=SLOW_POINT_QUADRATIC)
def test_table_with_the_other_node_count_keeps_its_promise(case, dtype, nodes, count):
    """A ``"gauss"`` table with a node count its dtype does not default to (a table answering
    at most 64 targets per curve, which takes 12 in float32 and 16 in float64; an explicit
    ``nodes=``)
    keeps the default table's promise: monotone with exact ends, spacing within the
    default tolerance in float64 and within 1e-5 on well-conditioned float32 curves."""
    u = torch.linspace(0.0, 1.0, count, dtype=dtype)
    method = methods.Table(nodes=nodes)
    with answered(f"invert(method={method}) on {case.family}"):
        t = torcharc.invert(case.curve(dtype), u, normalized=True, method=method)
    rows = case.flat(t)
    assert np.isfinite(rows).all()
    assert (rows[:, 0] == 0).all() and (rows[:, -1] == 1).all(), rows[:, [0, -1]]
    assert (np.diff(rows, axis=-1) >= 0).all()
    errors = spacing_errors(case, t, u.to(F64).numpy(), dtype=dtype)
    if dtype == F64:
        _check_tolerance(errors, SPACING["table"], f"table with {nodes} nodes")
        return
    for ok, err in zip(_well_conditioned(case, case.references(F32)), errors, strict=True):
        if ok:
            assert err <= FLOAT32, err


COLLAPSING = _points_case("bezier_spline", {"degree": 3, "segments": 1, "dim": 2},
                          [[.3, .3], [.3, .3], [.3, .3], [.3 + 2**-25, .3]])


@pytest.mark.parametrize("method", INVERSIONS)
@examples(3)
@given(case=cases(families=("bezier", "bezier_spline")), shrink=st.integers(12, 30))
@example(case=COLLAPSING, shrink=0)
def test_float32_collapsing_curves_stay_finite(case, method, shrink):
    """A float32 curve shrunk towards a point far from the origin (length ~2^-shrink of its
    coordinates) gives finite, monotone ``t`` with exact ends, and finite samples."""
    if shrink:
        data = []
        for d in case.data:
            p = d["points"]
            data.append({"points": (p[:1] + (p - p[:1]) * 2.0**-shrink + 0.3)})
        case = Case(case.family, case.structure, data, case.batch_shape)
    curve = case.curve(F32)
    with answered(f"sample_constant_speed(method={method!r}) on a collapsing curve"):
        samples = torcharc.sample_constant_speed(curve, 65, method=method)
    t = case.flat(samples.t)
    assert np.isfinite(t).all() and torch.isfinite(samples.points).all()
    assert (t[:, 0] == 0).all() and (t[:, -1] == 1).all() and (np.diff(t, axis=-1) >= 0).all()


# ---------------------------------------------------------------------------- a point
POINT_BSPLINE = np.full((3, 2), 10.0)


@pytest.mark.parametrize("method", LENGTHS)
@examples(2)
@given(points=coordinates(7, 2, 1.0).map(lambda p: np.broadcast_to(p[:1], p.shape).copy()),
       scale=scales(), degree=st.integers(1, 4))
@example(points=np.full((7, 2), 0.3), scale=1.0, degree=3)
@example(points=POINT_BSPLINE, scale=1.0, degree=2)
def test_bspline_of_coincident_points_is_a_cheap_point(points, scale, degree, method):
    """A B-spline whose control points coincide is a point (its evaluated speed is rounding
    noise): its length is rounding-level small, returned quickly and without warnings."""
    import warnings

    pts = torch.as_tensor(points * scale, dtype=F64)
    curve = torcharc.BSpline(pts, degree=min(degree, pts.shape[0] - 1))
    bound = 64 * torch.finfo(F64).eps * float(pts.abs().max())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with answered(f"arc_length(method={method!r}) of a point", 5.0):
            L = float(torcharc.arc_length(curve, method=method))
    assert 0.0 <= L <= bound, (method, L, bound)


@st.composite
def point_span_bsplines(draw) -> Case:
    """One B-spline (clamped, custom-knot, periodic or rational) with one span whose
    ``degree + 1`` control points coincide, the others from the usual strategy."""
    structure = draw(bspline_structures(6))
    p, n = structure["degree"], structure["count"]
    data = draw(curve_data("bspline", structure))
    first = draw(st.integers(0, n - p - 1))
    data["points"][first:first + p + 1] = data["points"][first]
    if (data["points"] == data["points"][:1]).all():
        data["points"][-1] += 1.0
    return Case("bspline", structure, [data], (1,))


POINT_SPAN = Case("bspline", {"degree": 2, "count": 4, "closed": False, "dim": 2,
                              "rational": False},
                  [{"points": np.array([[10., 10.], [10., 10.], [10., 10.], [11., 10.]])}], (1,))


@pytest.mark.parametrize("method", INVERSIONS)
@examples(3)
@given(case=point_span_bsplines())
@example(case=POINT_SPAN)
def test_bspline_with_a_point_span(case, method):
    """A B-spline with a span that is a point (repeated control points, a common way to
    make a corner) is inverted within the method's tolerance."""
    u = targets()
    t = invert(case, method, u)
    _check_tolerance(spacing_errors(case, t, u.numpy()), SPACING[method], method)
