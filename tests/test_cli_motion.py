"""The ``demo`` pictures and the ``sample`` and ``animate`` commands, end to end on files."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import stat
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from torcharc import CatmullRom, arc_length, sample_constant_speed
from torcharc.cli import main
from torcharc.io import load_animation, load_samples

PIL = pytest.importorskip("PIL.Image")

SURGE = re.compile(r"surge ratio .*: at constant t (?P<t>[\d.e+]+), at constant speed "
                   r"(?P<s>[\d.]+) \(method '(?P<method>\w+)'\)")


def assert_one_line(err: str, command: str, start: str = "") -> None:
    """The error is exactly one line ``torcharc COMMAND: ...``, no traceback."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"torcharc {command}: {start}"), err


def files_under(folder) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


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
    code, out, _ = run("demo", "--no-images", "--method", "newton", "--frames", "20")
    assert code == 0
    m = SURGE.search(out)
    assert m["method"] == "newton" and abs(float(m["s"]) - 1) < 1e-6


def test_demo_rejects_bad_gif_frames():
    code, _, err = run("demo", "--gif-frames", "1")
    assert code == 2 and "argument --gif-frames: must be >= 2, got 1" in err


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
    assert code == 2 and "torcharc animate: --profile constant needs --speed" in err
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", out, "--profile", "trapezoid",
                       "--a-max", "1")
    assert code == 2 and "--profile trapezoid: " in err
    assert "exactly two of a_max, v_max, duration" in err
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", tmp_path / "x.txt")
    assert code == 2
    assert "x.txt: unknown output extension '.txt'; use .npz, .json, .glb or .gltf" in err
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", out, "--up", "north")
    assert code == 2 and "argument --up: expected three numbers like 0,0,1, got 'north'" in err


# ---------------------------------------------------------------------------- bad input
def _bad_files(tmp_path):
    (tmp_path / "text.csv").write_text("x,y\n0,0\n1,abc\n")
    (tmp_path / "ragged.csv").write_text("curve,x,y\n0,0,0\n0,1,1\n1,0,0\n")  # a 1-point curve
    (tmp_path / "columns.csv").write_text("0,0\n1,1,1\n")
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "blank.csv").write_text("\n , \n")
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
        "ragged.csv": "expected each curve's control points of shape (n, D) with n >= 2",
        "columns.csv": "line 2 has 3 columns, expected 2",
        "empty.csv": "the file is empty",
        "blank.csv": "the file holds no points",
        "flat.npy": "expected control points of shape (n, D) or (B, n, D) with n >= 2 points, "
                    "got shape (5,)",
        "nan.npy": "values are NaN or infinite",
        "one.npy": "with n >= 2 points, got shape (1, 2)",
        "nopoints.json": "no points; the valid keys are ['alpha', 'closed', 'curve', 'degree', "
                         "'points']",
        "broken.json": "cannot read it",
        "family.json": "\"curve\" must be one of ['catmull-rom', 'polyline', 'bezier', "
                       "'bezier-spline', 'bspline'], got 'nurbz'",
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
        assert_one_line(err, command, f"{tmp_path / name}: ")
        assert problem in err, (name, err)
    assert not (tmp_path / "out.npz").exists()


def test_bad_file_in_a_real_process_has_no_traceback(tmp_path):
    (tmp_path / "bad.csv").write_text("x,y\n0,zero\n")
    proc = subprocess.run([sys.executable, "-m", "torcharc", "sample", str(tmp_path / "bad.csv")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "bad.csv" in proc.stderr and "not a number" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_sample_option_errors(tmp_path, zigzag):
    code, _, err = run("sample", tmp_path / "pts.npy", "-n", "1")
    assert code == 2 and "argument -n/--count: must be >= 2, got 1" in err
    code, _, err = run("sample", tmp_path / "pts.npy", "--spacing", "0")
    assert code == 2 and "argument --spacing: must be > 0, got 0" in err
    code, _, err = run("sample", tmp_path / "pts.npy", "--spacing", "nan")
    assert code == 2 and "argument --spacing: must be > 0, got nan" in err
    code, _, err = run("sample", tmp_path / "pts.npy", "-n", "3", "--spacing", "1")
    assert code == 2 and "not allowed with argument" in err
    code, _, err = run("sample", tmp_path / "pts.npy", "-n", "2.5")
    assert code == 2 and "argument -n/--count: expected an integer, got '2.5'" in err


@pytest.mark.parametrize("command,words", [
    ("sample", ["--count", "--spacing", ".npy", "curve families"]),
    ("animate", ["--profile", "--fps", "--gif", "trapezoid", ".json"]),
    ("demo", ["--out", "--no-images", "--method"]),
])
def test_help_of_each_command(command, words):
    code, out, _ = run(command, "--help")
    assert code == 0
    for word in words + ["exit status:", "0  success", "1  a file cannot be used",
                         "2  the command line is wrong", "torcharc COMMAND: FILE or OPTION"]:
        assert word in out, word


# ---------------------------------------------------------------------------- strict inputs
def _strict_files(tmp_path):
    open(tmp_path / "empty.npy", "w").close()
    (tmp_path / "folder.npy").mkdir()
    np.save(tmp_path / "complex.npy", np.array([[0, 1j], [1, 2]]))
    np.save(tmp_path / "objects.npy", np.array([[0, None], [1, 2]], dtype=object))
    (tmp_path / "header.csv").write_text("x,y,z\n0,0\n1,1\n")
    (tmp_path / "ids.csv").write_text("curve,x,y\n0,0,0\n0,1,1\n1.5,0,0\n1.5,1,1\n")
    docs = {"closed.json": {"points": [[0, 0], [1, 0], [1, 1]], "closed": "false"},
            "degree.json": {"points": [[0, 0], [1, 0], [1, 1], [2, 2]], "curve": "bspline",
                            "degree": 2.5},
            "alpha.json": {"points": [[0, 0], [1, 0]], "alpha": "0.5"},
            "keys.json": {"points": [[0, 0], [1, 0]], "colour": "red", "size": 2},
            "bools.json": [[True, 0], [1, 1]],
            "strings.json": [["0", "0"], ["1", "1"]],
            "ragged.json": [[0, 0], [1, 1, 1]],
            "bezier_closed.json": {"points": [[0, 0], [1, 0], [1, 1]], "curve": "bezier",
                                   "closed": True}}
    for name, doc in docs.items():
        (tmp_path / name).write_text(json.dumps(doc))


VALID_KEYS = "['alpha', 'closed', 'curve', 'degree', 'points']"
STRICT_FILES = {
    "empty.npy": "the file is empty",
    "folder.npy": "is a directory",
    "complex.npy": "expected real numbers, got an array of complex128",
    "objects.npy": "cannot read it: Object arrays cannot be loaded when allow_pickle=False",
    "header.csv": "line 2 has 2 columns, expected 3 (one per name of the header)",
    "ids.csv": "curve ids must be integers, got 1.5 on line 4",
    "closed.json": '"closed" must be true or false, got "false"',
    "degree.json": '"degree" must be an integer, got 2.5',
    "alpha.json": '"alpha" must be a number, got "0.5"',
    "keys.json": f"unknown keys ['colour', 'size']; the valid keys are {VALID_KEYS}",
    "bools.json": "the points must be nested lists of numbers",
    "strings.json": "the points must be nested lists of numbers",
    "ragged.json": "the points must be nested lists of numbers of equal lengths",
    "bezier_closed.json": '"closed" applies only to catmull-rom, polyline or bspline curves, '
                          "not bezier",
}


@pytest.mark.parametrize("name", sorted(STRICT_FILES))
@pytest.mark.parametrize("command", ["sample", "animate"])
def test_each_bad_file_is_one_line_with_exit_1_and_no_output(tmp_path, name, command):
    _strict_files(tmp_path)
    out = tmp_path / "out" / "result.npz"
    code, stdout, err = run(command, tmp_path / name, "-o", out)
    assert code == 1
    assert_one_line(err, command, f"{tmp_path / name}: {STRICT_FILES[name]}")
    assert stdout == "" and not (tmp_path / "out").exists()


def test_an_empty_npy_in_a_real_process(tmp_path):
    open(tmp_path / "empty.npy", "w").close()
    proc = subprocess.run([sys.executable, "-m", "torcharc", "sample", str(tmp_path / "empty.npy")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stdout == ""
    assert_one_line(proc.stderr, "sample", f"{tmp_path / 'empty.npy'}: the file is empty")


@pytest.mark.parametrize("argv, start", [
    (["sample", "--curve", "bezier", "--closed"],
     "--closed applies only to catmull-rom, polyline or bspline curves, not bezier"),
    (["sample", "--curve", "bezier-spline", "--closed"],
     "--closed applies only to catmull-rom, polyline or bspline curves, not bezier-spline"),
    (["sample", "--curve", "bezier-spline", "--no-closed"], "--closed applies only"),
    (["sample", "--curve", "bezier", "--alpha", "0.2"],
     "--alpha applies only to catmull-rom curves, not bezier"),
    (["sample", "--curve", "polyline", "--degree", "2"],
     "--degree applies only to bezier-spline or bspline curves, not polyline"),
    (["sample", "--alpha", "3"], "--alpha: alpha must lie in [0, 1]"),
    (["sample", "--method", "ode", "--tol", "1e-6"], "--tol applies only with --method table"),
    (["sample", "--method", "newton", "--tol", "1e-6"], "--tol applies only with --method table"),
    (["animate", "-o", "{tmp}/a.npz", "--speed", "3"],
     "--speed applies only with --profile constant"),
    (["animate", "-o", "{tmp}/a.npz", "--profile", "constant", "--speed", "1", "--duration",
      "2"], "--duration applies only with --profile duration, ease or trapezoid"),
    (["animate", "-o", "{tmp}/a.npz", "--kind", "sine"], "--kind applies only with --profile ease"),
    (["animate", "-o", "{tmp}/a.npz", "--profile", "ease", "--a-max", "1"],
     "--a-max applies only with --profile trapezoid"),
    (["animate", "-o", "{tmp}/a.npz", "--up", "0,0,1"],
     "--up applies only to 3-D curves with --frame rmf, frenet or up"),
    (["animate", "-o", "{tmp}/a.npz", "--orientation", "camera"],
     "--orientation applies only to 3-D curves"),
    (["animate", "-o", "{tmp}/a.gif"], "{tmp}/a.gif: unknown output extension '.gif'; use .npz"
                                       ", .json, .glb or .gltf"),
    (["animate", "-o", "{tmp}/a.npz", "--gif", "{tmp}/a.png"],
     "{tmp}/a.png: unknown output extension '.png'; use .gif"),
    (["sample", "-o", "{tmp}/a.txt"], "{tmp}/a.txt: unknown output extension '.txt'; use .npz, "
                                      ".json or .csv"),
])
def test_options_that_do_not_apply_are_rejected(tmp_path, zigzag, argv, start):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    before = files_under(tmp_path)
    code, stdout, err = run(argv[0], tmp_path / "pts.npy", *argv[1:])
    assert code == 2 and stdout == ""
    assert_one_line(err, argv[0], start.replace("{tmp}", str(tmp_path)))
    assert files_under(tmp_path) == before


def test_demo_rejects_picture_options_without_pictures(tmp_path):
    for extra in (["--out", str(tmp_path / "pics")], ["--gif-frames", "5"]):
        code, stdout, err = run("demo", "--no-images", *extra)
        assert code == 2 and stdout == ""
        assert_one_line(err, "demo", f"{extra[0]} applies only when pictures are written")
    assert files_under(tmp_path) == []


def test_a_file_option_that_the_command_line_makes_inapplicable(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps({"points": [[0, 0], [1, 1], [2, 0]],
                                                 "alpha": 0.0}))
    code, _, err = run("sample", tmp_path / "c.json", "--curve", "polyline")
    assert code == 1
    assert_one_line(err, "sample", f'{tmp_path / "c.json"}: "alpha" applies only to '
                                   "catmull-rom curves, not polyline")
    code, out, _ = run("sample", tmp_path / "c.json", "-n", "3")     # its own family: fine
    assert code == 0 and len(out.splitlines()) == 4


def test_command_line_flags_override_the_file(tmp_path):
    (tmp_path / "loop.json").write_text(json.dumps(
        {"points": [[0, 0], [3, 0], [3, 4]], "curve": "polyline", "closed": True}))
    code, out, _ = run("sample", tmp_path / "loop.json", "-n", "3", "--no-closed")
    assert code == 0
    xy = [(float(r["x"]), float(r["y"])) for r in csv.DictReader(io.StringIO(out))]
    np.testing.assert_allclose(xy, [(0, 0), (3, 0.5), (3, 4)], atol=1e-9)     # open: L = 7


@pytest.mark.parametrize("argv, start", [
    # 3 curves x 1e8 points x (x, y, t, s) x 8 bytes
    (["sample", "{pts}", "-n", "100000000"], "--count: this request needs about 8.94 GiB"),
    (["sample", "{pts}", "--spacing", "1e-9"], "--spacing: this request needs about"),
    (["animate", "{pts}", "-o", "{tmp}/a.npz", "--frames", "100000000"],
     "--frames: this request needs about 35.8 GiB"),      # 3 x 1e8 x (8 + 4 * 2) x 8 bytes
    (["animate", "{pts}", "-o", "{tmp}/a.npz", "--duration", "1e7"],
     "--fps and --duration: this request needs about"),
    (["animate", "{pts}", "-o", "{tmp}/a.npz", "--frames", "3000", "--gif", "{tmp}/a.gif"],
     "--frames: this request needs about 1.3"),
    (["demo", "--frames", "100000000"], "--frames: this request needs about 11.9 GiB"),
    (["demo", "--gif-frames", "100000"], "--gif-frames: this request needs about"),
])
def test_huge_requests_fail_fast_with_the_size_they_need(tmp_path, zigzag, argv, start):
    argv = [a.replace("{pts}", str(tmp_path / "pts.npy")).replace("{tmp}", str(tmp_path))
            for a in argv]
    before = files_under(tmp_path)
    begin = time.perf_counter()
    code, stdout, err = run(*argv)
    assert time.perf_counter() - begin < 1.0
    assert code == 2 and stdout == ""
    assert_one_line(err, argv[0], start)
    assert "GiB for its results, more than --max-gib 1" in err
    assert files_under(tmp_path) == before


def test_max_gib_raises_the_limit(tmp_path, zigzag):
    code, _, err = run("sample", tmp_path / "pts.npy", "-n", "2000", "--max-gib", "1e-4")
    assert code == 2 and "needs about 0.000179 GiB" in err
    code, out, _ = run("sample", tmp_path / "pts.npy", "-n", "2000", "--max-gib", "1e-3")
    assert code == 0 and len(out.splitlines()) == 1 + 3 * 2000


def test_usage_errors_are_one_line(tmp_path, zigzag):
    code, _, err = run("sample", tmp_path / "pts.npy", "--count", "many")
    assert code == 2
    assert_one_line(err, "sample", "argument -n/--count: expected an integer, got 'many' "
                                   "(see torcharc sample --help)")
    code, _, err = run("animate", tmp_path / "pts.npy")
    assert code == 2
    assert_one_line(err, "animate", "the following arguments are required: -o/--output")


# ---------------------------------------------------------------------------- all or nothing
def test_an_unwritable_gif_leaves_no_output(tmp_path, zigzag):
    (tmp_path / "file").write_text("not a folder")
    before = files_under(tmp_path)
    code, stdout, err = run("animate", tmp_path / "pts.npy", "-o", tmp_path / "new" / "a.npz",
                            "--gif", tmp_path / "file" / "a.gif")
    assert code == 1 and stdout == ""
    assert_one_line(err, "animate", f"{tmp_path / 'file' / 'a.gif'}: cannot write: "
                                    f"{tmp_path / 'file'} is not a folder")
    assert files_under(tmp_path) == before                 # neither a.npz nor its folder


def test_a_gif_path_that_is_a_folder_leaves_no_output(tmp_path, zigzag):
    (tmp_path / "a.gif").mkdir()
    code, _, err = run("animate", tmp_path / "pts.npy", "-o", tmp_path / "a.npz",
                       "--gif", tmp_path / "a.gif")
    assert code == 1
    assert_one_line(err, "animate", f"{tmp_path / 'a.gif'}: is a directory")
    assert files_under(tmp_path) == sorted(["a.gif", "pts.csv", "pts.json", "pts.npy"])


def test_a_late_failure_removes_every_output(tmp_path, zigzag, monkeypatch):
    import torcharc.plot

    def fail(animation, path, **kw):
        open(path, "wb").write(b"GIF8")                    # half written, then the disk fills
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torcharc.plot, "save_animation_gif", fail)
    before = files_under(tmp_path)
    out, gif = tmp_path / "o" / "a.npz", tmp_path / "o" / "a.gif"
    code, stdout, err = run("animate", tmp_path / "pts.npy", "-o", out, "--gif", gif)
    assert code == 1 and stdout == ""
    assert_one_line(err, "animate", f"{out}, {gif}: cannot write: No space left on device")
    assert files_under(tmp_path) == before


def test_demo_pictures_are_all_or_nothing(tmp_path):
    (tmp_path / "file").write_text("")
    code, _, err = run("demo", "--out", tmp_path / "file" / "pics", "--gif-frames", "2")
    assert code == 1
    assert_one_line(err, "demo", f"{tmp_path / 'file' / 'pics' / 'sampling.png'}: cannot write")
    assert files_under(tmp_path) == ["file"]


def test_outputs_are_complete_files_with_normal_permissions(tmp_path, zigzag):
    out = tmp_path / "deep" / "er" / "s.npz"
    code, _, _ = run("sample", tmp_path / "pts.npy", "-n", "5", "-o", out)
    assert code == 0 and files_under(tmp_path / "deep") == ["er", "er/s.npz"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(os.stat(out).st_mode) == 0o666 & ~umask


# ---------------------------------------------------------------------------- thin client
def test_sample_is_the_library_with_its_defaults(tmp_path, zigzag):
    code, _, _ = run("sample", tmp_path / "pts.npy", "-n", "11", "-o", tmp_path / "s.npz")
    assert code == 0
    curve = CatmullRom(torch.tensor(zigzag))
    expected = sample_constant_speed(curve, 11)             # the library's default tolerance
    got = load_samples(tmp_path / "s.npz")
    assert torch.equal(got["points"], expected.points) and torch.equal(got["t"], expected.t)
    assert torch.equal(got["s"], arc_length(curve, expected.t))


def test_sample_csv_on_stdout_is_the_export_writer(tmp_path, zigzag):
    code, out, _ = run("sample", tmp_path / "pts.npy", "-n", "4", "--curve", "polyline")
    assert code == 0
    code, _, _ = run("sample", tmp_path / "pts.npy", "-n", "4", "--curve", "polyline",
                     "-o", tmp_path / "s.csv")
    assert code == 0 and (tmp_path / "s.csv").read_bytes().decode() == out


def test_animate_chunks_share_the_default_frame_count(tmp_path):
    # Curves of very different lengths: one playback cycle of the longest for every chunk
    # (chunks used to get their own counts and fail to join).
    pts = np.stack([np.array([[0, 0], [1, 0], [2, 1]]) * k for k in (1.0, 5.0, 20.0)])
    np.save(tmp_path / "p.npy", pts)
    code, _, err = run("animate", tmp_path / "p.npy", "-o", tmp_path / "c.npz", "--chunk", "1",
                       "--profile", "constant", "--speed", "10", "--fps", "5")
    assert code == 0, err
    code, _, _ = run("animate", tmp_path / "p.npy", "-o", tmp_path / "w.npz",
                     "--profile", "constant", "--speed", "10", "--fps", "5")
    chunked, whole = load_animation(tmp_path / "c.npz"), load_animation(tmp_path / "w.npz")
    longest = float(whole.length.max())
    assert whole.num_frames == math.ceil(longest / 10 * 5 - 1e-9) + 1
    assert chunked.num_frames == whole.num_frames
    torch.testing.assert_close(chunked.positions, whole.positions, rtol=1e-7, atol=1e-7)


def test_a_reader_that_stops_early_gets_no_traceback(tmp_path, zigzag):
    # `torcharc sample pts.npy -n 100000 | head -1`
    proc = subprocess.Popen([sys.executable, "-m", "torcharc", "sample", str(tmp_path / "pts.npy"),
                             "-n", "100000"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline() == "curve,index,t,s,x,y\n"
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 1 and err == ""


# ---------------------------------------------------------------------------- ragged files
RAGGED_CSV = "curve,x,y\n0,0,0\n0,1,0\n0,2,1\n1,0,0\n1,3,0\n1,3,3\n1,0,3\n1,0,1\n"


def test_a_file_of_curves_of_different_sizes_is_one_ragged_batch(tmp_path):
    (tmp_path / "rag.csv").write_text(RAGGED_CSV)
    (tmp_path / "rag.json").write_text(json.dumps(
        {"curve": "polyline", "points": [[[0, 0], [1, 0], [2, 1]],
                                         [[0, 0], [3, 0], [3, 3], [0, 3], [0, 1]]]}))
    for source in ("rag.csv", "rag.json"):
        code, out, err = run("sample", tmp_path / source, "-n", "5", "--curve", "polyline")
        assert code == 0, err
        rows = list(csv.DictReader(io.StringIO(out)))
        assert len(rows) == 10
        # polyline lengths 1 + √2 and 3 + 3 + 3 + 2: evenly spaced, each its own length
        for c, length in ((0, 1 + math.sqrt(2)), (1, 11.0)):
            s = [float(r["s"]) for r in rows if r["curve"] == str(c)]
            np.testing.assert_allclose(s, np.linspace(0, length, 5), atol=1e-9)


def test_spacing_on_a_ragged_file_gives_each_curve_its_count(tmp_path):
    (tmp_path / "rag.csv").write_text(RAGGED_CSV)
    code, out, _ = run("sample", tmp_path / "rag.csv", "--spacing", "1.5", "--curve", "polyline")
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    counts = [sum(r["curve"] == str(c) for r in rows) for c in (0, 1)]
    assert counts == [2, 8]                  # floor(L / 1.5) + 1 for L = 2.414 and 11
    np.testing.assert_allclose([float(r["s"]) for r in rows if r["curve"] == "1"],
                               1.5 * np.arange(8), atol=1e-9)
    code, _, err = run("sample", tmp_path / "rag.csv", "--spacing", "1.5", "--curve",
                       "polyline", "-o", tmp_path / "out.npz")
    assert code == 2 and "write CSV" in err and not (tmp_path / "out.npz").exists()


def test_animate_a_ragged_file_in_chunks(tmp_path):
    (tmp_path / "rag.csv").write_text(RAGGED_CSV)
    for name, extra in (("one.npz", ()), ("chunks.npz", ("--chunk", "1"))):
        code, _, err = run("animate", tmp_path / "rag.csv", "--curve", "polyline", "-o",
                           tmp_path / name, *extra)
        assert code == 0, err
    one, chunks = load_animation(tmp_path / "one.npz"), load_animation(tmp_path / "chunks.npz")
    assert one.positions.shape[0] == 2
    torch.testing.assert_close(one.positions, chunks.positions)


def test_animate_writes_gltf(tmp_path):
    pygltflib = pytest.importorskip("pygltflib")
    (tmp_path / "rag.csv").write_text(RAGGED_CSV)
    code, out, err = run("animate", tmp_path / "rag.csv", "--curve", "polyline", "--fps", "10",
                         "-o", tmp_path / "paths.glb")
    assert code == 0, err
    assert "glTF 2.0" in out
    gltf = pygltflib.GLTF2().load(str(tmp_path / "paths.glb"))
    (animation,) = gltf.animations
    curves = [n for n in gltf.nodes if n.name and n.name.startswith("curve")]
    assert len(curves) == 2 and len(animation.channels) >= 2
    # the same frames as the .npz the command writes for the same options
    code, _, _ = run("animate", tmp_path / "rag.csv", "--curve", "polyline", "--fps", "10",
                     "-o", tmp_path / "paths.npz")
    reference = load_animation(tmp_path / "paths.npz")
    times = gltf.accessors[animation.samplers[0].input]
    assert code == 0 and times.count == reference.num_frames
    assert abs(times.max[0] - float(reference.tau[-1])) < 1e-6
