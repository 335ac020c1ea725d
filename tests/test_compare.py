"""compare_inversions: timings, cost counters and the error along the curve, per method."""

from __future__ import annotations

import math

import torch

import torcharc
from torcharc.arclength.pieces import piece_edges
from torcharc.diagnostics import compare_inversions
from torcharc.diagnostics.inversions import ode_steps

F64 = torch.float64


def test_report_holds_time_cost_and_error_along_the_curve():
    curve = torcharc.Bezier(torch.randn(3, 4, 2, dtype=F64,
                                        generator=torch.Generator().manual_seed(1)))
    r = compare_inversions(curve, 65, methods=("ode", "newton"))
    assert set(r["time"]) == {"ode", "newton"} and all(v > 0 for v in r["time"].values())
    assert r["error"]["ode"].shape == (3, 65)
    assert torch.equal(r["error"]["ode"].abs().amax(-1), r["spacing_error"]["ode"])
    cost = r["cost"]["ode"]
    assert (cost["accepted"] > 10).all() and (cost["rejected"] >= 0).all()
    assert r["cost"]["newton"] == {}
    assert float(r["spacing_error"]["ode"].max()) <= 1e-8


def test_error_along_a_circle_is_its_closed_form():
    """On a circle s = 2πr·t exactly: the reported error of Newton's t is (2πr·t - u·L)/L
    computed here from the closed form."""
    curve = torcharc.Circle(torch.tensor(2.0, dtype=F64), torch.zeros(2, dtype=F64))
    r = compare_inversions(curve, 33, methods=("newton",))
    u, t = r["u"], r["t"]["newton"]
    L = 2 * math.pi * 2.0
    expected = (L * t - u * L) / L
    assert torch.allclose(r["error"]["newton"], expected, atol=1e-13)


def test_ode_steps_tile_each_piece():
    """The accepted steps of the ODE's solve tile every piece of the curve, end to end."""
    curve = torcharc.BezierSpline(torch.randn(7, 2, dtype=F64,
                                              generator=torch.Generator().manual_seed(2)),
                                  degree=3)
    steps = ode_steps(curve)
    width = (steps["hi"] - steps["lo"]).sum(-1)           # rejected steps are empty
    edges = piece_edges(curve)
    assert torch.allclose(width, edges.diff(dim=-1), atol=1e-12)
    assert int(steps["accepted"]) >= int(((steps["hi"] - steps["lo"]) > 0).sum())
