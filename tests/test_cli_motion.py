"""The ``demo`` pictures and the ``sample`` and ``animate`` commands, end to end on files."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
import subprocess
import sys

import numpy as np
import pytest
import torch

from torcharc import load_animation, load_samples
from torcharc.cli import main

PIL = pytest.importorskip("PIL.Image")

SURGE = re.compile(r"surge ratio .*: at constant t (?P<t>[\d.e+]+), at constant speed "
                   r"(?P<s>[\d.]+) \(method '(?P<method>\w+)'\)")


def run(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture()
def zigzag(tmp_path):
    """Three curves of four 2-D points, one file per input format."""
    pts = np.array([[[0, 0], [1, 2], [3, 1], [4, 4]],
                    [[0, 0], [2, 0], [2, 2], [5, 2]],
                    [[1, 1], [0, 3], [2, 5], [6, 4]]], dtype=np.float64)
    np.save(tmp_path / "pts.npy", pts)
    with open(tmp_path / "pts.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["curve", "x", "y"])
        for c, curve in enumerate(pts):
            for p in curve:
                w.writerow([c, *p])
    (tmp_path / "pts.json").write_text(json.dumps(pts.tolist()))
    return pts


# ---------------------------------------------------------------------------- demo
def test_demo_writes_pictures_and_the_surge_ratio(tmp_path):
    code, out, _ = run("demo", "--out", tmp_path / "pics", "--gif-frames", "4")
    assert code == 0
    assert "share of length" in out                        # the table is still printed
    m = SURGE.search(out)
    assert m and float(m["t"]) > 10 and abs(float(m["s"]) - 1) < 1e-4 and m["method"] == "table"
    for name in ("sampling.png", "speed.png", "glide.gif"):
        path = tmp_path / "pics" / name
        assert path.stat().st_size > 1000, name
    with PIL.open(tmp_path / "pics" / "glide.gif") as im:
        assert im.n_frames == 4
    with PIL.open(tmp_path / "pics" / "sampling.png") as im:
        assert im.format == "PNG"


def test_demo_no_images_and_method(tmp_path):
    code, out, _ = run("demo", "--out", tmp_path / "none", "--no-images", "--method", "newton",
                       "--frames", "20")
    assert code == 0 and not (tmp_path / "none").exists()
    m = SURGE.search(out)
    assert m["method"] == "newton" and abs(float(m["s"]) - 1) < 1e-6


def test_demo_rejects_bad_gif_frames():
    code, _, err = run("demo", "--gif-frames", "1")
    assert code == 2 and "--gif-frames must be >= 2" in err


# ---------------------------------------------------------------------------- sample
def test_sample_csv_to_stdout_is_equally_spaced(tmp_path, zigzag):
    code, out, _ = run("sample", tmp_path / "pts.csv", "-n", "9", "--curve", "polyline")
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 27 and list(rows[0]) == ["curve", "index", "t", "s", "x", "y"]
    for c, curve in enumerate(zigzag):
        # independent reference: points equally spaced along the polygon's edges
        edges = np.linalg.norm(np.diff(curve, axis=0), axis=1)
        cum = np.concatenate([[0], np.cumsum(edges)])
        s = np.linspace(0, cum[-1], 9)
        expected = np.column_stack([np.interp(s, cum, curve[:, i]) for i in range(2)])
        got = np.array([[float(r["x"]), float(r["y"])] for r in rows if r["curve"] == str(c)])
        np.testing.assert_allclose(got, expected, atol=1e-9)
        np.testing.assert_allclose([float(r["s"]) for r in rows if r["curve"] == str(c)], s,
                                   atol=1e-9)


@pytest.mark.parametrize("fmt", ["npy", "json"])
def test_sample_writes_npz_and_json(tmp_path, zigzag, fmt):
    out = tmp_path / f"out_{fmt}.npz"
    code, msg, _ = run("sample", tmp_path / f"pts.{fmt}", "-n", "7", "-o", out)
    assert code == 0 and "wrote 7 points per curve for 3 curve(s)" in msg
    data = load_samples(out)
    assert data["points"].shape == (3, 7, 2) and data["t"].shape == (3, 7)
    torch.testing.assert_close(data["points"][:, 0], torch.tensor(zigzag[:, 0]))
    torch.testing.assert_close(data["points"][:, -1], torch.tensor(zigzag[:, -1]))
    gaps = torch.diff(data["s"], dim=-1)
    torch.testing.assert_close(gaps, gaps[:, :1].expand_as(gaps), rtol=1e-6, atol=1e-9)
    assert data["metadata"]["curve"] == "CatmullRom"


def test_sample_spacing(tmp_path, zigzag):
    code, _, _ = run("sample", tmp_path / "pts.npy", "--spacing", "0.5", "--tol", "1e-7",
                     "-o", tmp_path / "sp.json")
    assert code == 0
    spaced = load_samples(tmp_path / "sp.json")
    assert spaced["s"].shape[-1] == int(np.floor(float(spaced["s"].max()) / 0.5 + 1e-6)) + 1
    first = spaced["s"][0]
    inside = first[first < float(first.max()) - 1e-9]
    torch.testing.assert_close(torch.diff(inside), torch.full_like(torch.diff(inside), 0.5),
                               rtol=1e-6, atol=1e-6)


def test_sample_json_object_options(tmp_path):
    doc = {"points": [[0, 0], [3, 0], [3, 4]], "curve": "polyline", "closed": True}
    (tmp_path / "loop.json").write_text(json.dumps(doc))
    code, out, _ = run("sample", tmp_path / "loop.json", "-n", "4")
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    # perimeter 12: points at s = 0, 4, 8, 12 on the closed triangle
    xy = [(float(r["x"]), float(r["y"])) for r in rows]
    np.testing.assert_allclose(xy, [(0, 0), (3, 1), (2.4, 3.2), (0, 0)], atol=1e-9)


# ---------------------------------------------------------------------------- animate
def test_animate_npz_with_gif(tmp_path, zigzag):
    out, gif = tmp_path / "anim.npz", tmp_path / "anim.gif"
    code, msg, _ = run("animate", tmp_path / "pts.npy", "-o", out, "--profile", "ease",
                       "--duration", "1", "--fps", "8", "--kind", "sine", "--gif", gif)
    assert code == 0 and "wrote 9 frames of 3 curve(s)" in msg
    anim = load_animation(out)
    assert anim.positions.shape == (3, 9, 2) and anim.orientations.shape == (3, 9, 4)
    torch.testing.assert_close(anim.s[:, -1], anim.length)
    torch.testing.assert_close(anim.positions[:, -1], torch.tensor(zigzag[:, -1]))
    assert anim.metadata["profile"] == "ease"
    with PIL.open(gif) as im:
        assert im.n_frames == 9


def test_animate_constant_speed_ping_pong_json_and_chunks(tmp_path):
    pts = np.array([[0, 0, 0], [1, 1, 0], [2, 0, 1], [3, 1, 1]], dtype=np.float64)
    np.save(tmp_path / "one.npy", pts)
    out = tmp_path / "one.json"
    code, _, _ = run("animate", tmp_path / "one.npy", "-o", out, "--profile", "constant",
                     "--speed", "2", "--fps", "4", "--mode", "ping-pong",
                     "--orientation", "camera", "--up", "0,0,1")
    assert code == 0
    anim = load_animation(out)
    assert anim.positions.ndim == 2 and anim.mode == "ping-pong"     # one curve: no batch dim
    assert bool((anim.speed.abs() == 2.0).all() | (anim.speed == 0).all())
    stacked = np.stack([pts, pts + 1.0, pts * 2.0])
    np.save(tmp_path / "three.npy", stacked)
    code, _, _ = run("animate", tmp_path / "three.npy", "-o", tmp_path / "three.npz",
                     "--chunk", "2", "--frames", "5")
    assert code == 0
    anim = load_animation(tmp_path / "three.npz")
    assert anim.positions.shape == (3, 5, 3)
    torch.testing.assert_close(anim.positions[1], anim.positions[0] + 1.0)


def test_animate_trapezoid_and_profile_errors(tmp_path, zigzag):
    out = tmp_path / "t.npz"
    code, _, _ = run("animate", tmp_path / "pts.npy", "-o", out, "--profile", "trapezoid",
                     "--a-max", "4", "--v-max", "3", "--frames", "6")
    assert code == 0 and load_animation(out).num_frames == 6
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", out, "--profile", "constant")
    assert code == 1 and "--profile constant needs --speed" in err
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", out, "--profile", "trapezoid",
                       "--a-max", "1")
    assert code == 1 and "exactly two of a_max, v_max, duration" in err
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", tmp_path / "x.txt")
    assert code == 1 and "x.txt: unknown output extension" in err
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", out, "--up", "north")
    assert code == 1 and "--up must be three numbers" in err


# ---------------------------------------------------------------------------- bad input
def _bad_files(tmp_path):
    (tmp_path / "text.csv").write_text("x,y\n0,0\n1,abc\n")
    (tmp_path / "ragged.csv").write_text("curve,x,y\n0,0,0\n0,1,1\n1,0,0\n")
    (tmp_path / "columns.csv").write_text("0,0\n1,1,1\n")
    (tmp_path / "empty.csv").write_text("")
    np.save(tmp_path / "flat.npy", np.zeros(5))
    np.save(tmp_path / "nan.npy", np.array([[0.0, 0.0], [np.nan, 1.0]]))
    np.save(tmp_path / "one.npy", np.zeros((1, 2)))
    (tmp_path / "nopoints.json").write_text('{"curve": "polyline"}')
    (tmp_path / "broken.json").write_text("[[0, 1], [1,")
    (tmp_path / "family.json").write_text('{"points": [[0, 0], [1, 1]], "curve": "nurbz"}')
    (tmp_path / "few.json").write_text('{"points": [[0, 0], [1, 1]], "curve": "bezier-spline"}')
    (tmp_path / "points.txt").write_text("0 0\n1 1\n")
    return {
        "text.csv": "line 3 holds a value that is not a number",
        "ragged.csv": "every curve needs the same number of points",
        "columns.csv": "line 2 has 3 columns, expected 2",
        "empty.csv": "the file is empty",
        "flat.npy": "expected control points of shape (n, D) or (B, n, D)",
        "nan.npy": "values are NaN or infinite",
        "one.npy": "need at least 2 points",
        "nopoints.json": "a JSON object needs a 'points' entry",
        "broken.json": "cannot read it",
        "family.json": "unknown curve family 'nurbz'",
        "few.json": "needs at least 4 points",
        "points.txt": "unknown extension '.txt'",
        "missing.npy": "no such file",
    }


@pytest.mark.parametrize("command", ["sample", "animate"])
def test_bad_files_name_the_file_and_the_problem(tmp_path, command):
    for name, problem in _bad_files(tmp_path).items():
        extra = ["-o", tmp_path / "out.npz"] if command == "animate" else []
        code, _, err = run(command, tmp_path / name, *extra)
        assert code == 1, name
        assert f"{tmp_path / name}" in err and problem in err, (name, err)
        assert "Traceback" not in err


def test_bad_file_in_a_real_process_has_no_traceback(tmp_path):
    (tmp_path / "bad.csv").write_text("x,y\n0,zero\n")
    proc = subprocess.run([sys.executable, "-m", "torcharc", "sample", str(tmp_path / "bad.csv")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "bad.csv" in proc.stderr and "not a number" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_sample_option_errors(tmp_path, zigzag):
    code, _, err = run("sample", tmp_path / "pts.npy", "-n", "1")
    assert code == 1 and "--count must be >= 2" in err
    code, _, err = run("sample", tmp_path / "pts.npy", "--spacing", "0")
    assert code == 1 and "--spacing must be > 0" in err
    code, _, err = run("sample", tmp_path / "pts.npy", "-n", "3", "--spacing", "1")
    assert code == 2 and "not allowed with argument" in err


@pytest.mark.parametrize("command,words", [
    ("sample", ["--count", "--spacing", ".npy", "curve families"]),
    ("animate", ["--profile", "--fps", "--gif", "trapezoid", ".json"]),
    ("demo", ["--out", "--no-images", "--method"]),
])
def test_help_of_each_command(command, words):
    code, out, _ = run(command, "--help")
    assert code == 0
    for word in words:
        assert word in out, word
