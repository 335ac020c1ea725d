"""compare_inversions: timings, cost counters and the error along the curve, per method."""

from __future__ import annotations

import math

import numpy as np
import pytest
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


# ------------------------------------------------------------------ the comparison report
def _rows(markdown: str) -> list[list[str]]:
    """The body rows of report.md's table, as cells."""
    lines = [ln for ln in markdown.splitlines() if ln.startswith("| ")]
    return [[c.strip() for c in ln.strip("|").split(" | ")] for ln in lines[1:]]


def _check_report(out, curves: int, methods=("table", "newton", "ode"), plots=True):
    import struct

    text = (out / "report.md").read_text(encoding="utf-8")
    rows = _rows(text)
    assert [(r[0], r[1]) for r in rows] == [(str(k), m) for k in range(curves)
                                             for m in methods]
    for r in rows:
        spacing, divergence, ms = map(float, r[2:5])
        assert all(math.isfinite(x) and x >= 0 for x in (spacing, divergence, ms))
        assert spacing < 1e-7
    for name in ("error.png", "steps.png", "speed.png"):
        path = out / name
        if not plots:
            assert not path.exists()
            continue
        head = path.read_bytes()[:24]
        assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
        width, height = struct.unpack(">II", head[16:24])
        assert width > 100 and height > 100
    return rows


def test_compare_command_writes_a_report(tmp_path, capsys):
    from torcharc.cli import main

    pts = np.random.default_rng(0).normal(size=(3, 5, 2))
    np.save(tmp_path / "c.npy", pts)
    out = tmp_path / "report"
    assert main(["compare", str(tmp_path / "c.npy"), "-o", str(out), "-n", "65"]) == 0
    assert "wrote" in capsys.readouterr().out
    rows = _check_report(out, 3)
    # The cost column carries the counters: table intervals, the ODE's steps.
    assert "table intervals" in rows[0][5] and "steps accepted" in rows[2][5]


def test_compare_command_on_a_ragged_file(tmp_path):
    import json

    from torcharc.cli import main

    rng = np.random.default_rng(1)
    doc = {"curve": "bezier-spline", "degree": 3,
           "points": [rng.normal(size=(4, 2)).tolist(), rng.normal(size=(7, 2)).tolist()]}
    (tmp_path / "rag.json").write_text(json.dumps(doc))
    out = tmp_path / "r"
    assert main(["compare", str(tmp_path / "rag.json"), "-o", str(out), "-n", "33",
                 "--methods", "ode", "table"]) == 0
    _check_report(out, 2, methods=("ode", "table"))


def test_report_spacing_errors_are_compare_inversions_figures(tmp_path):
    """The library function: its rows are compare_inversions' numbers, on a ragged batch
    measured curve by curve, and each curve alone gives the same spacing errors."""
    from torcharc.diagnostics import write_comparison_report

    g = torch.Generator().manual_seed(4)
    parts = [torch.randn(4, 2, dtype=F64, generator=g), torch.randn(7, 2, dtype=F64, generator=g)]
    rag = torcharc.BezierSpline.ragged(parts, degree=3)
    r = write_comparison_report(rag, tmp_path / "r", n=33, methods=("newton",), plots=False)
    assert [p.name for p in r["files"]] == ["report.md"]
    _check_report(tmp_path / "r", 2, methods=("newton",), plots=False)
    for k, p in enumerate(parts):
        alone = compare_inversions(torcharc.BezierSpline(p, degree=3), 33, methods=("newton",))
        assert r["rows"][k]["spacing_error"] == pytest.approx(
            float(alone["spacing_error"]["newton"]), abs=1e-15)


def test_an_error_mid_run_leaves_no_partial_output(tmp_path, monkeypatch):
    import torcharc.diagnostics.report as report
    from torcharc.cli import main

    pts = np.random.default_rng(2).normal(size=(3, 5, 2))
    np.save(tmp_path / "c.npy", pts)
    calls = []
    real = report.compare_inversions

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:                  # set-up call, curve 0, then curve 1
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(report, "compare_inversions", failing)
    out = tmp_path / "deep" / "report"
    assert main(["compare", str(tmp_path / "c.npy"), "-o", str(out), "-n", "17"]) == 130
    assert not (tmp_path / "deep").exists()
    # Into an existing folder: nothing is added to it.
    out.mkdir(parents=True)
    (out / "keep.txt").write_text("x")
    calls.clear()
    with pytest.raises(RuntimeError, match="boom"):
        monkeypatch.setattr(report, "compare_inversions",
                            lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom")))
        report.write_comparison_report(torcharc.Bezier(torch.randn(4, 2, dtype=F64)), out,
                                       n=9)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_compare_command_errors_are_one_line(tmp_path, capsys, monkeypatch):
    from torcharc.cli import main

    np.save(tmp_path / "c.npy", np.random.default_rng(3).normal(size=(2, 4, 2)))
    src = str(tmp_path / "c.npy")
    assert main(["compare", str(tmp_path / "missing.npy"), "-o", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("torcharc compare: ")
    assert main(["compare", src, "-o", str(tmp_path / "o"), "--method", "ode"]) == 2
    assert "--method applies only" in capsys.readouterr().err
    assert main(["compare", src, "-o", str(tmp_path / "o"), "--methods", "ode",
                 "--tol", "1e-6"]) == 2
    assert "--tol applies only when --methods includes table" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert main(["compare", src, "-o", str(tmp_path / "file" / "o"), "-n", "9"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write" in err
    # Without matplotlib: one line, exit 2, nothing written; --no-plots writes report.md.
    import builtins

    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    out = tmp_path / "np"
    assert main(["compare", src, "-o", str(out), "-n", "9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'torch-arclength[plot]'" in err
    assert not out.exists()
    assert main(["compare", src, "-o", str(out), "-n", "9", "--no-plots"]) == 0
    _check_report(out, 2, plots=False)


def test_the_report_in_the_docs_is_the_commands(tmp_path):
    """docs/comparison.md inlines the report of docs/images/compare/curves.json: the same
    rows, spacing errors and costs as the command writes today (times differ), and the
    plots it shows are committed."""
    from pathlib import Path

    from torcharc.cli import main

    docs = Path(__file__).resolve().parents[1] / "docs"
    page = (docs / "comparison.md").read_text(encoding="utf-8")
    shown = _rows(page.split("## A report")[1])
    assert main(["compare", str(docs / "images" / "compare" / "curves.json"), "-o",
                 str(tmp_path / "r"), "--no-plots"]) == 0
    now = _rows((tmp_path / "r" / "report.md").read_text(encoding="utf-8"))
    assert [(r[0], r[1], r[5]) for r in shown] == [(r[0], r[1], r[5]) for r in now]
    for a, b in zip(shown, now, strict=True):
        for x, y in ((float(a[2]), float(b[2])), (float(a[3]), float(b[3]))):
            assert max(x, y) < 1e-13 or 0.5 < x / y < 2, (a, b)
    for name in ("error.png", "steps.png", "speed.png"):
        assert f"images/compare/{name}" in page
        assert (docs / "images" / "compare" / name).read_bytes()[:4] == b"\x89PNG"
