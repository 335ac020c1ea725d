"""The command line reads what the library reads (SVG, fonts with a text, ``.npz``, ragged
batches), and its failures, Ctrl-C included, are one line with nothing left behind."""

from __future__ import annotations

import contextlib
import csv
import io
import math

import numpy as np
import pytest
import torch

from torcharc import cli
from torcharc.cli import main
from torcharc.io import load_animation, load_samples

SVG = """<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 40 40">
  <path d="M 0 0 H 10 V 10"/>
  <circle cx="20" cy="25" r="5"/>
</svg>"""


def run(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def one_line(err: str, command: str, start: str = "") -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"torcharc {command}: {start}"), err
    return lines[0]


@pytest.fixture()
def drawing(tmp_path):
    pytest.importorskip("svgelements")
    path = tmp_path / "drawing.svg"
    path.write_text(SVG)
    return path


@pytest.fixture()
def font():
    """A TrueType font that ships with matplotlib (as tests/test_io_fonts.py finds one)."""
    pytest.importorskip("fontTools")
    matplotlib = pytest.importorskip("matplotlib")
    return f"{matplotlib.get_data_path()}/fonts/ttf/DejaVuSans.ttf"


def test_sample_reads_an_svg_drawing_with_its_exact_lengths(drawing, tmp_path):
    """Two subpaths, an L of length 20 and a circle of length 10π: the last sample's s is the
    closed-form length, and the points are spaced L/(n-1) along the polyline."""
    code, out, err = run("sample", drawing, "-n", 5, "-o", tmp_path / "s.npz")
    assert code == 0, err
    got = load_samples(tmp_path / "s.npz")
    assert got["points"].shape == (2, 5, 2)
    torch.testing.assert_close(got["s"][:, -1], torch.tensor([20.0, 10 * math.pi],
                                                             dtype=torch.float64))
    torch.testing.assert_close(got["points"][0], torch.tensor(
        [[0.0, 0], [5, 0], [10, 0], [10, 5], [10, 10]], dtype=torch.float64))
    assert "5 points per curve for 2 curve(s)" in out


def test_flip_y_maps_y_to_minus_y(drawing, tmp_path):
    assert run("sample", drawing, "-n", 5, "-o", tmp_path / "a.npz")[0] == 0
    assert run("sample", drawing, "--flip-y", "-n", 5, "-o", tmp_path / "b.npz")[0] == 0
    a, b = load_samples(tmp_path / "a.npz"), load_samples(tmp_path / "b.npz")
    torch.testing.assert_close(b["points"], a["points"] * torch.tensor([1.0, -1.0],
                                                                      dtype=torch.float64))
    torch.testing.assert_close(b["s"], a["s"])


def test_sample_reads_the_glyphs_of_a_text_in_a_font(font, tmp_path):
    """"ab" in DejaVu Sans: four closed contours (each letter has a counter); equal-count
    samples of a closed contour start and end on the same point."""
    code, out, err = run("sample", font, "--text", "ab", "-n", 9, "-o", tmp_path / "t.npz")
    assert code == 0, err
    got = load_samples(tmp_path / "t.npz")
    assert got["points"].shape == (4, 9, 2)
    torch.testing.assert_close(got["points"][:, 0], got["points"][:, -1])
    # font units, y up from the baseline: 'b' stands above the baseline
    assert float(got["points"][..., 1].max()) > 1000.0


@pytest.mark.parametrize("argv, start", [
    (["FONT"], "FONT: a font file needs --text"),
    (["PTS", "--text", "ab"], "--text applies only to font files"),
    (["PTS", "--flip-y"], "--flip-y applies only to .svg drawings"),
    (["SVG", "--curve", "polyline"], "--curve applies only to files of control points"),
    (["SVG", "--degree", "2"], "--degree applies only to files of control points"),
])
def test_options_that_do_not_apply_to_the_input(font, drawing, tmp_path, argv, start):
    np.save(tmp_path / "pts.npy", np.array([[0.0, 0.0], [1.0, 1.0]]))
    names = {"FONT": font, "PTS": str(tmp_path / "pts.npy"), "SVG": str(drawing)}
    argv = [names.get(a, a) for a in argv]
    code, _, err = run("sample", *argv, "-o", tmp_path / "x.csv")
    assert code == 2
    one_line(err, "sample", start.replace("FONT", font))
    assert not (tmp_path / "x.csv").exists()


def test_unknown_extension_lists_every_input_the_library_reads(tmp_path):
    (tmp_path / "x.txt").write_text("0 0\n1 1\n")
    code, _, err = run("sample", tmp_path / "x.txt")
    assert code == 1
    line = one_line(err, "sample", f"{tmp_path / 'x.txt'}: unknown extension '.txt'")
    assert all(e in line for e in (".npy", ".npz", ".csv", ".json", ".svg", ".ttf", ".otf"))


# ------------------------------------------------------------------------------- .npz
def test_npz_points_rectangular_and_packed(tmp_path):
    """A (B, n, D) array "points", and packed points with "offsets" (a ragged batch); two
    straight polylines of lengths 1.5 and 2 get 16 and 21 points at spacing 0.1."""
    rect = np.array([[[0.0, 0.0], [3.0, 4.0]], [[1.0, 1.0], [1.0, 3.0]]])
    np.savez(tmp_path / "rect.npz", points=rect)
    code, _, err = run("sample", tmp_path / "rect.npz", "--curve", "polyline", "-n", 3,
                       "-o", tmp_path / "r.npz")
    assert code == 0, err
    torch.testing.assert_close(load_samples(tmp_path / "r.npz")["s"][:, -1],
                               torch.tensor([5.0, 2.0], dtype=torch.float64))

    packed = np.array([[0.0, 0.0], [0.75, 0.0], [1.5, 0.0], [0.0, 1.0], [2.0, 1.0]])
    np.savez(tmp_path / "ragged.npz", points=packed, offsets=np.array([0, 3, 5]))
    code, out, err = run("sample", tmp_path / "ragged.npz", "--curve", "polyline",
                         "--spacing", 0.1, "-o", tmp_path / "d.csv")
    assert code == 0, err
    rows = list(csv.DictReader(open(tmp_path / "d.csv", newline="")))
    counts = [sum(r["curve"] == str(b) for r in rows) for b in (0, 1)]
    assert counts == [16, 21]
    assert "wrote 16 and 21 points for 2 curve(s)" in out      # not one count per curve
    assert float(rows[15]["s"]) == pytest.approx(1.5) and float(rows[-1]["s"]) == pytest.approx(2)


def test_npz_without_points_or_with_bad_offsets(tmp_path):
    np.savez(tmp_path / "two.npz", a=np.zeros((2, 2)), b=np.zeros((2, 2)))
    code, _, err = run("sample", tmp_path / "two.npz")
    assert code == 1
    one_line(err, "sample", f"{tmp_path / 'two.npz'}: expected an array named 'points'")
    np.savez(tmp_path / "bad.npz", points=np.zeros((5, 2)), offsets=np.array([0, 2, 4]))
    code, _, err = run("sample", tmp_path / "bad.npz")
    assert code == 1
    one_line(err, "sample", f"{tmp_path / 'bad.npz'}: packed points")


def test_help_does_not_ask_for_equal_counts(capsys):
    for command in ("sample", "animate"):
        with pytest.raises(SystemExit):
            cli.build_parser().parse_args([command, "--help"])
        text = capsys.readouterr().out
        assert "equal counts" not in text and "may differ in size" in text
        assert ".svg" in text and "--text" in text and ".npz" in text


# ---------------------------------------------------------------------- animate errors
@pytest.fixture()
def helix(tmp_path):
    t = np.linspace(0, 4 * np.pi, 9)
    path = tmp_path / "helix.npy"
    np.save(path, np.stack([np.cos(t), np.sin(t), 0.2 * t], -1))
    return path


@pytest.mark.parametrize("options, start", [
    (["--profile", "trapezoid", "--a-max", "0.1", "--duration", "1"],
     "--profile trapezoid: duration is too short"),
    (["--profile", "trapezoid", "--v-max", "0.1", "--duration", "1"],
     "--profile trapezoid: duration is too short"),
    (["--up", "0,0,0"], "--up: up must be a non-zero vector"),
])
def test_animate_infeasible_options_are_one_line_and_exit_2(helix, tmp_path, options, start):
    code, out, err = run("animate", helix, "-o", tmp_path / "a.npz", "--frames", 5, *options)
    assert code == 2 and out == ""
    one_line(err, "animate", start)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["helix.npy"]


@pytest.mark.parametrize("where", ["save_animation", "animate"])
def test_ctrl_c_is_one_line_exit_130_and_leaves_no_file(helix, tmp_path, monkeypatch, where):
    """KeyboardInterrupt in the middle of the work or of writing: no output, no temporary
    file, no folder that the run made."""
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    if where == "save_animation":
        monkeypatch.setattr(cli, "save_animation", interrupt)
    else:
        monkeypatch.setattr("torcharc.motion.animation.animate", interrupt)
    code, out, err = run("animate", helix, "-o", tmp_path / "new" / "a.npz", "--frames", 5,
                         "--gif", tmp_path / "a.gif")
    assert code == cli.INTERRUPTED == 130
    one_line(err, "animate", "interrupted; no output written")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["helix.npy"]


def test_animate_reads_an_svg_in_chunks(drawing, tmp_path):
    """Chunks of one curve (an open path and a closed circle) give the frames of the whole
    batch in one call, the circle's s ending at its closed-form length 10π."""
    argv = ["--profile", "constant", "--speed", 10, "--fps", 10]
    code, _, err = run("animate", drawing, "-o", tmp_path / "a.npz", "--chunk", 1, *argv)
    assert code == 0, err
    assert run("animate", drawing, "-o", tmp_path / "b.npz", *argv)[0] == 0
    anim, whole = load_animation(tmp_path / "a.npz"), load_animation(tmp_path / "b.npz")
    for name in ("positions", "s", "t", "tangents"):
        torch.testing.assert_close(getattr(anim, name), getattr(whole, name))
    assert anim.batch_shape == (2,)
    torch.testing.assert_close(anim.length, torch.tensor([20.0, 10 * math.pi],
                                                         dtype=torch.float64))
    assert float(anim.s[1, -1]) == pytest.approx(10 * math.pi)


def test_animate_writes_gltf_json_with_cameras(helix, tmp_path):
    """``-o x.gltf``: one self-contained JSON file (buffer embedded, all or nothing), with a
    camera on the follower for --orientation camera."""
    pygltflib = pytest.importorskip("pygltflib")
    code, out, err = run("animate", helix, "-o", tmp_path / "a.gltf", "--frames", 6,
                         "--orientation", "camera", "--up", "0,0,1")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gltf", "helix.npy"]
    gltf = pygltflib.GLTF2().load(str(tmp_path / "a.gltf"))
    assert gltf.buffers[0].uri.startswith("data:") and len(gltf.cameras) == 1
    assert gltf.nodes[0].camera == 0 and "glTF 2.0" in out
