"""Defaults and figures that the documentation quotes are those of the code.

Each check finds the sentence that quotes a default by a regular expression around it,
reads the figure the page gives, and compares it with the value read from the code, so a
default changed in the code fails here until the page says the same.
"""

from __future__ import annotations

import inspect
import math
import re
from pathlib import Path

import pytest
import torch

import torcharc
from torcharc.arclength import quadrature
from torcharc.arclength.table import default_max_size, default_table_tol
from torcharc.inverse.newton import default_newton_tol
from torcharc.inverse.ode import SHARED_GRID_MIN_TARGETS

DOCS = Path(__file__).resolve().parent.parent / "docs"
WORDS = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "eight": 8}


def number(text: str) -> float:
    """A figure as the pages write it: ``10^{-10}``, ``2 \\cdot 10^{-7}``, ``1e-6``, ``16 384``,
    ``two``."""
    text = text.strip().strip("$`").strip()
    if text.lower() in WORDS:
        return WORDS[text.lower()]
    latex = re.fullmatch(r"(?:([\d.]+)\s*\\cdot\s*)?10\^\{?(-?\d+)\}?", text)
    if latex:
        return float(latex[1] or 1) * 10.0 ** int(latex[2])
    return float(text.replace(" ", ""))


def quoted(page: str, pattern: str) -> list[float]:
    """Every figure that ``pattern``'s group ``x`` captures on ``docs/<page>``."""
    text = " ".join((DOCS / page).read_text().split())        # line breaks are spaces
    found = [number(m["x"]) for m in re.finditer(pattern, text)]
    assert found, f"docs/{page} no longer has the sentence {pattern!r}: update this test"
    return found


def default(function, name: str):
    return inspect.signature(function).parameters[name].default


def _ode(backend=None):
    """The solver options of the default ODE config (or of one with ``backend``)."""
    config = torcharc.methods.ODE() if backend is None else torcharc.methods.ODE(backend=backend)
    return config.ode_options()


def _starting_intervals_per_piece() -> float:
    """Intervals per piece of a table whose tolerance is met from the start (no refinement)."""
    spline = torcharc.BezierSpline(torch.tensor([[0.0, 0.0], [1.0, 1.0], [2.0, 1.0], [3.0, 0.0],
                                                 [4.0, -1.0], [5.0, -1.0], [6.0, 0.0]],
                                                dtype=torch.float64))
    pieces = spline.breakpoints.numel() - 1
    return torcharc.ArcLengthTable(spline, tol=0.5, interpolation="hermite").size / pieces


FIG = r"(?P<x>\$[^$]+\$|[\d.e+-]+|\w+)"      # a figure: $...$, 1e-6, 16, two

CHECKS = [
    # The table's tolerance, float64 and float32 (Hermite interpolation).
    ("how-it-works.md", r"With `tol` \(default " + FIG + " in float64",
     lambda: default_table_tol(torch.float64)),
    ("how-it-works.md", r"With `tol` \(default \$[^$]+\$ in float64, " + FIG + " in float32",
     lambda: default_table_tol(torch.float32)),
    ("how-it-works.md", r"\| spacing " + FIG + r" \(float64\)",
     lambda: default_table_tol(torch.float64)),
    ("how-it-works.md", r"\| spacing \$[^$]+\$ \(float64\), " + FIG + r" \(float32\)",
     lambda: default_table_tol(torch.float32)),
    ("how-it-works.md", r"starts from " + FIG + " intervals per piece",
     lambda: _starting_intervals_per_piece()),
    # The quadrature's tolerance, nodes and limits.
    ("how-it-works.md", r"default `tol` " + FIG + " in float64",
     lambda: quadrature.default_tol(torch.float64)),
    ("how-it-works.md", r"default `tol` \$[^$]+\$ in float64, " + FIG + " in float32",
     lambda: quadrature.default_tol(torch.float32)),
    ("how-it-works.md", r"`tol` \$= (?P<x>[^$]+)\$ \(float64\)",
     lambda: quadrature.default_tol(torch.float64)),
    ("how-it-works.md", r"\(default \$n = (?P<x>\d+)\$\)", lambda: quadrature.DEFAULT_NODES),
    ("how-it-works.md", r"after at most (?P<x>\d+) rounds", lambda: quadrature.MAX_ROUNDS),
    ("how-it-works.md", r"reaching `max_intervals` \(by default (?P<x>[\d ]+) per curve",
     lambda: quadrature.default_max_intervals(0)),
    ("how-it-works.md", r"per curve plus (?P<x>\d+) per piece, so a long",
     lambda: quadrature.default_max_intervals(1) - quadrature.default_max_intervals(0)),
    ("how-it-works.md", r"`max_size`, (?P<x>[\d ]+) intervals",
     lambda: default_max_size(0)),
    ("how-it-works.md", r"`max_size`, [\d ]+ intervals plus (?P<x>\d+) per piece",
     lambda: default_max_size(1) - default_max_size(0)),
    # Newton: its table and its iterations.
    ("how-it-works.md", r"A table \(by default `tol=(?P<x>[^`]+)`\)",
     lambda: torcharc.methods.Newton().table.tol),
    ("how-it-works.md", r"at most `max_iterations`, default (?P<x>\d+)",
     lambda: torcharc.methods.Newton().max_iterations),
    ("how-it-works.md", r"within `tol`·L \(default " + FIG + " in float64",
     lambda: default_newton_tol(torch.float64)),
    ("how-it-works.md", r"in float64, " + FIG + r" in float32\), when the Newton step",
     lambda: default_newton_tol(torch.float32)),
    # The ODE method: both backends' tolerances, the speed floor, the layout threshold.
    ("how-it-works.md", r"Default `rtol` " + FIG + " in float64 and",
     lambda: _ode().tolerances(torch.float64)[0]),
    ("how-it-works.md", r"Default `rtol` \$[^$]+\$ in float64 and " + FIG + " in float32",
     lambda: _ode().tolerances(torch.float32)[0]),
    ("how-it-works.md", r"`atol` \$= \\mathrm\{rtol\}/(?P<x>\d+)\$",
     lambda: _ode().tolerances(torch.float64)[0] / _ode().tolerances(torch.float64)[1]),
    ("how-it-works.md", r"`\"dopri8\"` with `rtol` " + FIG + " in float64",
     lambda: _ode("torchdiffeq").tolerances(torch.float64)[0]),
    ("how-it-works.md", r"`\"dopri5\"` with " + FIG + " in float32",
     lambda: _ode("torchdiffeq").tolerances(torch.float32)[0]),
    ("how-it-works.md", r"`speed_floor` \(default " + FIG + r"\)",
     lambda: torcharc.methods.ODE().speed_floor),
    ("how-it-works.md", r"takes `\"shared\"` for more than (?P<x>\d+) targets",
     lambda: SHARED_GRID_MIN_TARGETS),
    ("how-it-works.md", r"\(`\"auto\"`: for more than (?P<x>\d+) targets\)",
     lambda: SHARED_GRID_MIN_TARGETS),
    # Closest point: the search's sampling and candidates.
    ("motion.md", r"sampling the curve \((?P<x>\d+) steps per piece\)",
     lambda: default(torcharc.geometry.closest_point, "samples")),
    ("motion.md", r"the (?P<x>\d+) nearest chords",
     lambda: default(torcharc.geometry.closest_point, "candidates")),
]


@pytest.mark.parametrize("page, pattern, value", CHECKS,
                         ids=[f"{c[0]}:{c[1][:40]}" for c in CHECKS])
def test_documented_default_matches_the_code(page, pattern, value):
    expected = value()
    for figure in quoted(page, pattern):
        assert math.isclose(figure, expected, rel_tol=1e-12), (
            f"docs/{page} quotes {figure:g} where the code's default is {expected:g} "
            f"({pattern!r})")


@pytest.mark.parametrize("backend, dtype", [(None, torch.float64), ("torchdiffeq", torch.float64),
                                            ("torchdiffeq", torch.float32)])
def test_documented_ode_solver_is_the_default(backend, dtype):
    solver = _ode(backend).solver_for(dtype)
    text = " ".join((DOCS / "how-it-works.md").read_text().split())
    if backend is None:          # the default backend and its one solver
        assert f'**`"{_ode().resolved_backend}"`** (the default)' in text
        assert f'Dormand–Prince 5(4) pair (`"{solver}"`)' in text
    else:
        precision = "float64" if dtype == torch.float64 else "float32"
        assert re.search(rf'`"{solver}"` with (`rtol` )?\$[^$]+\$ in {precision}', text)


def test_number_reads_the_pages_notation():
    assert number("$10^{-10}$") == 1e-10
    assert number(r"$2 \cdot 10^{-7}$") == pytest.approx(2e-7)
    assert number("1e-6") == 1e-6
    assert number("16 384") == 16384
    assert number("two") == 2
    with pytest.raises(ValueError, match="could not convert"):
        number("about")


def test_learning_quotes_the_measured_accuracy_of_a_size_64_table():
    """docs/learning.md quotes the spacing error of Table(size=64) on random splines."""
    from torcharc import methods

    text = " ".join((DOCS / "learning.md").read_text(encoding="utf-8").split())
    quoted = re.search(r"median of ([\d.e-]+) of the length and at worst by ([\d.e-]+)", text)
    assert quoted, "learning.md no longer quotes the size=64 table's accuracy"
    median, worst = (float(x) for x in quoted.groups())
    c = torch.randn(64, 25, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    curve = torcharc.BezierSpline(c, degree=3)
    u = torch.linspace(0, 1, 1001, dtype=torch.float64)
    t = torcharc.invert(curve, u, normalized=True, method=methods.Table(size=64))
    L = torcharc.arc_length(curve)
    err = ((torcharc.arc_length(curve, t) - u * L[:, None]).abs() / L[:, None]).amax(-1)
    assert abs(float(err.median()) / median - 1) < 0.1
    assert abs(float(err.max()) / worst - 1) < 0.1
