"""Progress bars are optional: without tqdm, or off a terminal, work runs without one."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from torcharc import _progress

# Run in a fresh interpreter where ``import tqdm`` fails (as without the progress extra)
# and standard error counts as a terminal, so the bars would be asked for.
HIDDEN_TQDM = textwrap.dedent("""
    import sys
    sys.modules["tqdm"] = None              # any import of tqdm now raises ImportError
    sys.modules["tqdm.auto"] = None
    import torcharc._progress
    torcharc._progress.on_terminal = lambda: True
    from torcharc.cli import main
    out = sys.argv[1]
    codes = [
        main(["demo", "--frames", "12", "--gif-frames", "3", "--out", out + "/demo"]),
        main(["animate", out + "/two.json", "-o", out + "/two.npz", "--frames", "4",
              "--chunk", "1", "--gif", out + "/two.gif"]),
    ]
    print(codes)
""")


def test_demo_and_gif_writers_run_without_tqdm(tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("PIL")
    (tmp_path / "two.json").write_text(json.dumps([[[0, 0], [1, 0], [2, 1]],
                                                   [[0, 1], [1, 2], [3, 2]]]))
    run = subprocess.run([sys.executable, "-c", HIDDEN_TQDM, str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip().splitlines()[-1] == "[0, 0]", run.stdout + run.stderr
    assert "Traceback" not in run.stderr and "tqdm" not in run.stderr
    for name in ("demo/sampling.png", "demo/speed.png", "demo/glide.gif", "two.npz",
                 "two.gif"):
        assert (tmp_path / name).stat().st_size > 0


def test_progress_is_the_iterable_itself_off_a_terminal(monkeypatch):
    steps = range(3)
    monkeypatch.setattr(_progress, "on_terminal", lambda: False)
    assert _progress.progress(steps, desc="x") is steps


def test_progress_is_a_bar_on_a_terminal(monkeypatch):
    tqdm = pytest.importorskip("tqdm")
    monkeypatch.setattr(_progress, "on_terminal", lambda: True)
    bar = _progress.progress(range(3), desc="x")
    assert isinstance(bar, tqdm.tqdm) and list(bar) == [0, 1, 2]


def test_progress_without_tqdm_is_the_iterable(monkeypatch):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    monkeypatch.setattr(_progress, "on_terminal", lambda: True)
    steps = range(3)
    assert _progress.progress(steps, desc="x") is steps


@pytest.mark.parametrize("stream", [None, object()])
def test_on_terminal_is_false_without_a_terminal_stream(monkeypatch, stream):
    monkeypatch.setattr(sys, "stderr", stream)
    assert _progress.on_terminal() is False
