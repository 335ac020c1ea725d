"""Curves far from the world's origin (a camera path in a game level, a survey in UTM
metres) keep the default accuracy of their own size.

Families that make their segments' Bezier points by arithmetic on the data (Hermite's
``p + m/3``, Catmull-Rom's tangents, a B-spline's extraction, a NURBS's quotient rule) make
them about the curve's first data point, so that velocities keep the curve's own rounding
rather than the coordinates'. The reference is the same data about the origin, exactly:
every coordinate differs from the offset by less than a factor of two (Sterbenz), so
``world - offset`` is exact."""

from __future__ import annotations

import numpy as np
import pytest
import reference as R
import torch

import torcharc
from torcharc.arclength.table import default_table_tol

F32, F64 = torch.float32, torch.float64

#: The brief's float32 accuracy: within a few roundings of ``t``, at most 1e-6 of ``L``.
FLOAT32 = 1e-6


#: ``(alpha, closed)`` of the Catmull-Rom variants.
CATMULL_ROM = {"catmull_rom": (0.5, False), "catmull_rom_chordal_closed": (1.0, True),
               "catmull_rom_uniform": (0.0, False)}


def _family(name: str, world: np.ndarray, tangents: np.ndarray, weights: np.ndarray,
            dtype: torch.dtype):
    """The torcharc curve of ``name`` on ``world`` (its tangents and weights as given)."""
    pts = torch.tensor(world, dtype=dtype)
    if name == "hermite":
        return torcharc.Hermite(pts, torch.tensor(tangents, dtype=dtype))
    if name in CATMULL_ROM:
        alpha, closed = CATMULL_ROM[name]
        return torcharc.CatmullRom(pts, alpha=alpha, closed=closed)
    if name == "bspline":
        return torcharc.BSpline(pts, degree=3)
    if name == "nurbs":
        return torcharc.BSpline(pts, degree=3, weights=torch.tensor(weights, dtype=dtype))
    if name == "bezier_spline":
        return torcharc.BezierSpline(pts, degree=3)
    raise AssertionError(name)


def _reference(name: str, local: np.ndarray, tangents: np.ndarray, weights: np.ndarray):
    """The independent reference of the same curve on the data about the origin."""
    if name == "hermite":
        return R.hermite(local, tangents)
    if name in CATMULL_ROM:
        return R.catmull_rom(local, *CATMULL_ROM[name])
    if name == "bspline":
        return R.bspline(local, 3)
    if name == "nurbs":
        return R.bspline(local, 3, weights=weights)
    return R.bezier_spline(local, 3)


FAMILIES = ["hermite", "catmull_rom", "catmull_rom_chordal_closed", "catmull_rom_uniform",
            "bspline", "nurbs", "bezier_spline"]


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("dtype, offset, tol", [
    (F64, 3e7, default_table_tol(F64)),      # 3e6 times the curve's size
    (F32, 1e4, FLOAT32),                      # 1e3 to 1e4 times
])
def test_the_default_keeps_its_accuracy_far_from_the_origin(family, dtype, offset, tol):
    rng = np.random.default_rng(11)
    shift = np.array([offset, -0.7 * offset])
    np_dtype = np.float64 if dtype == F64 else np.float32
    world = (rng.normal(size=(7, 2)) + shift).astype(np_dtype)
    tangents = rng.normal(size=(7, 2)).astype(np_dtype).astype(np.float64)
    weights = rng.uniform(0.5, 2.0, size=7).astype(np_dtype).astype(np.float64)
    local = world.astype(np.float64) - shift                     # exact
    curve = _family(family, world, tangents, weights, dtype)
    ref = _reference(family, local, tangents, weights)
    n = 65
    _, t = torcharc.sample_constant_speed(curve, n)
    assert t.dtype == dtype
    u = np.linspace(0.0, 1.0, n)
    err = np.abs(ref.s(t.double().numpy()) - u * ref.length).max() / ref.length
    assert err <= tol, err
    L = float(torcharc.arc_length(curve))
    assert abs(L - ref.length) <= tol * ref.length


def test_positions_far_from_the_origin_are_the_curve_s():
    """About its first point a Hermite curve's positions are still its own: they match the
    Hermite basis on the world data to the coordinates' rounding, and a ragged batch of
    two such curves (stacked segments, each with its own origin) gives each curve's
    points and parameters bit for bit."""
    rng = np.random.default_rng(3)
    shift = np.array([2e6, 5e6])
    a_pts, b_pts = rng.normal(size=(5, 2)) + shift, rng.normal(size=(8, 2)) - shift
    a_tan, b_tan = rng.normal(size=(5, 2)), rng.normal(size=(8, 2))
    a = torcharc.Hermite(torch.tensor(a_pts), torch.tensor(a_tan))
    t = torch.linspace(0, 1, 41, dtype=F64)
    # The Hermite basis on segment k at local u, from the world data.
    m = a_pts.shape[0] - 1
    k = np.minimum(np.floor(t.numpy() * m).astype(int), m - 1)
    u = t.numpy() * m - k
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    want = (h00[:, None] * a_pts[k] + h10[:, None] * a_tan[k] + h01[:, None] * a_pts[k + 1]
            + h11[:, None] * a_tan[k + 1])
    np.testing.assert_allclose(a(t).numpy(), want, rtol=0, atol=8 * np.spacing(5e6))
    ragged = torcharc.Hermite.ragged([torch.tensor(a_pts), torch.tensor(b_pts)],
                                     [torch.tensor(a_tan), torch.tensor(b_tan)])
    b = torcharc.Hermite(torch.tensor(b_pts), torch.tensor(b_tan))
    together = torcharc.sample_constant_speed(ragged, 33)
    for i, alone in enumerate((a, b)):
        p, ti = torcharc.sample_constant_speed(alone, 33)
        assert torch.equal(together.t[i], ti)
        assert torch.equal(together.points[i], p)
