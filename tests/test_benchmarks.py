"""Every script in benchmarks/ runs at tiny size (``--smoke``), so none can rot unnoticed.

Each script is also imported without running (a module-level import of a name that no
longer exists fails here first). The scripts whose smoke run is dominated by
``torch.compile`` tracing run with ``TORCHARC_SLOW=1``; the others in the default run. The
benchmarks' own reference (``benchmarks/_reference.py``) is checked against closed forms,
and every curve of the peers benchmark against torcharc's own curve.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"
SCRIPTS = sorted(p.name for p in BENCH.glob("*.py") if not p.name.startswith("_"))
RUN_SLOW = os.environ.get("TORCHARC_SLOW") == "1"
SLOW = pytest.mark.skipif(not RUN_SLOW, reason="slow run; set TORCHARC_SLOW=1 to include it")
#: smoke commands: script -> (extra arguments, needs the slow run, text the output must hold)
SMOKE = {
    "bench_allocator.py": ([], False, "mmap"),
    "bench_arclength.py": ([], False, "one curve, 1001 constant-speed points"),
    "bench_compile.py": ([], True, "path"),
    "bench_fonts.py": ([], False, "ragged table"),
    "bench_ode.py": ([], False, "per-curve"),
    "peers.py": ([], False, "Reference self-test"),
    "train_step.py": (["--no-compile"], False, "uniform-t step"),
}


def _run(script: str, *args: str, timeout: float = 600) -> str:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, str(BENCH / script), "--smoke", *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=timeout, env=env, check=False)
    assert res.returncode == 0, (f"{script} --smoke failed:\n{res.stdout[-2000:]}\n"
                                 f"{res.stderr[-3000:]}")
    return res.stdout


def test_every_script_has_a_smoke_command():
    assert SCRIPTS, "no benchmark scripts found"
    assert sorted(SMOKE) == SCRIPTS, "add each new benchmark script to SMOKE (and give it --smoke)"


def _load(script: str, monkeypatch):
    """Import ``benchmarks/<script>`` as a module, without running its ``main``."""
    monkeypatch.syspath_prepend(str(BENCH))
    name = f"_benchmark_{script[:-3]}"
    spec = importlib.util.spec_from_file_location(name, BENCH / script)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("script", SCRIPTS)
def test_script_imports(script, monkeypatch):
    """Importing a script (not running it) resolves every module-level import."""
    assert callable(_load(script, monkeypatch).main)


@pytest.mark.parametrize("script", [
    pytest.param(s, marks=[pytest.mark.slow, SLOW] if SMOKE[s][1] else []) for s in SMOKE])
def test_smoke(script):
    args, _, expected = SMOKE[script]
    out = _run(script, *args)
    assert expected in out


@pytest.mark.slow
@SLOW
def test_train_step_compile_report():
    out = _run("train_step.py")
    assert "torch.compile of the Table(size=64) step" in out


def test_reference_against_closed_forms(monkeypatch):
    _reference = _load("_reference.py", monkeypatch)
    errors = _reference.self_test()
    assert max(errors.values()) <= 1e-14, errors
    # a circle arc: the closed form's own consistency (s at t, positions on the circle)
    arc = _reference.ArcReference(2.0, sweep=np.pi)
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(arc.s(t), 2.0 * np.pi * t, rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(arc.positions(t), axis=-1), 2.0, rtol=1e-15)


def test_peers_curves_are_torcharcs_curves(monkeypatch):
    """Each reference curve of the peers benchmark is the curve torcharc builds, and the
    mpmath length agrees with torcharc's quadrature (a check of both, to rounding)."""
    import torch

    import torcharc

    peers = _load("peers.py", monkeypatch)
    cases = peers.cases()
    assert len(cases) == 12
    for case in cases:
        assert peers.check_case(case) <= 1e-12, case.name
        L = float(torcharc.arc_length(case.make()))
        assert abs(L - case.ref.length) <= 1e-12 * case.ref.length, case.name
        t = torch.linspace(0, 1, 33, dtype=torch.float64)
        s = torcharc.arc_length(case.make(), t).numpy()
        assert np.abs(s - case.ref.s(t.numpy())).max() <= 1e-12 * case.ref.length, case.name


def test_peers_refuses_to_write_docs_without_a_peer(monkeypatch):
    """``peers.py --write-docs`` with three.js (or a Python peer) missing stops before it
    measures, naming what is missing: the docs' section would otherwise lose the targets'
    comparison with the peers."""
    peers = _load("peers.py", monkeypatch)
    monkeypatch.setattr(peers, "threejs_missing", lambda: "three.js skipped: node not found")
    written = []
    monkeypatch.setattr(peers._docs, "write_section", lambda *a, **k: written.append(a))
    with pytest.raises(SystemExit, match="needs every peer.*node not found"):
        peers.main(["--smoke", "--write-docs"])
    assert written == []
