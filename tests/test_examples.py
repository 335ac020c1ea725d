"""Every example runs end to end in its ``--quick`` mode through ``main()`` and learns."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import torch

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def load(name: str):
    """Import ``examples/<name>.py`` as a module (the folder is not a package)."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_SIGNATURE


FIT = ["--quick", "--no-progress"]
GENERATOR = ["--quick", "--no-progress"]


def test_fit_trajectories(tmp_path, capsys):
    out = tmp_path / "fit.png"
    result = load("fit_trajectories").main([*FIT, "--device", "cpu", "--output", str(out)])
    assert result["spline_mse_final"] < 0.5 * result["spline_mse_start"]
    assert result["mlp_mse_final"] < result["mlp_mse_start"]
    assert result["spline_rms_error"] > 0 and _is_png(out)
    printed = capsys.readouterr().out
    assert "RMS error to the true motion" in printed and str(out) in printed


@pytest.mark.parametrize("name", ["fit_trajectories", "curve_generator", "ddp_train"])
def test_quick_mode_is_small_and_explicit_options_override_it(name):
    module = load(name)
    full, quick = module.parse_args([]), module.parse_args(["--quick"])
    assert module.QUICK and all(getattr(quick, k) == v for k, v in module.QUICK.items())
    assert all(getattr(quick, k) < getattr(full, k) for k in module.QUICK)
    assert module.parse_args(["--quick", "--steps", "3"]).steps == 3
    assert module.parse_args(["--steps", "3", "--quick"]).steps == 3


def test_fit_trajectories_without_figure(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = load("fit_trajectories").main([*FIT, "--steps", "2", "--output", ""])
    assert "figure" not in result and not list(tmp_path.iterdir())


def test_curve_generator(tmp_path, capsys):
    out = tmp_path / "generator.png"
    result = load("curve_generator").main([*GENERATOR, "--device", "cpu", "--output", str(out)])
    assert result["loss_final"] < result["loss_start"]
    assert result["clear_before"] == 0.0            # every problem's straight line is blocked
    assert _is_png(out)
    assert "clear of the obstacle" in capsys.readouterr().out


def test_shortest_path_around_a_disc():
    """The reference of Example 2's score: tangent, arc, tangent, in closed form."""
    gen = load("curve_generator")
    # start (-2, 0), goal (2, 0), unit disc at the origin: 2·√3 + (π - 2·π/3) = 2√3 + π/3
    problems = torch.tensor([[-2.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0],
                             [-2.0, 0.0, 2.0, 0.0, 0.0, 3.0, 1.0]], dtype=torch.float64)
    got = gen.shortest_length(problems)
    torch.testing.assert_close(got, torch.tensor([2 * 3**0.5 + torch.pi / 3, 4.0],
                                                 dtype=torch.float64))


def test_generated_problems_block_the_straight_line():
    gen = load("curve_generator")
    p = gen.make_problems(256, torch.Generator().manual_seed(3), dtype=torch.float64)
    a, b, c, r = p[:, 0:2], p[:, 2:4], p[:, 4:6], p[:, 6]
    # distance from the centre to the segment a-b is below r; both ends are outside the disc
    d = b - a
    w = ((c - a) * d).sum(-1) / (d * d).sum(-1)
    foot = a + w.clamp(0, 1)[:, None] * d
    assert bool(((c - foot).norm(dim=-1) < r).all())
    assert bool(((a - c).norm(dim=-1) > r + 0.2).all() and ((b - c).norm(dim=-1) > r + 0.2).all())


def test_ddp_example_runs_as_one_process(tmp_path, monkeypatch):
    for var in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        monkeypatch.delenv(var, raising=False)
    args = ["--quick", "--no-progress", "--device", "cpu", "--output", str(tmp_path)]
    result = load("ddp_train").main(args)
    assert result["world_size"] == 1 and result["loss_final"] < result["loss_start"]
    assert (tmp_path / "pathnet.pt").is_file() and (tmp_path / "parameters_rank0.pt").is_file()


def test_text_outlines(tmp_path, capsys):
    """Equal-distance dots, letters moved rigidly along the path, a constant-speed trace in
    glTF: each checked against quadrature (another code path than the table's inversion)."""
    for module in ("fontTools", "svgelements", "pygltflib", "matplotlib"):
        pytest.importorskip(module)
    import pygltflib

    import torcharc

    ex = load("text_outlines")
    result = ex.main(["--quick", "--output", str(tmp_path)])
    assert result["contours"] == 4 and result["dots"] > 100          # "arc": a has a hole
    assert 0 < result["dots_spacing_error"] < 1e-9
    assert result["along_length_change"] < 1e-12                     # a rigid motion
    assert all(_is_png(p) and p.parent == tmp_path for p in result["figures"])
    # The trace moves every path at one speed: s = min(v·τ, L), and s(t) by quadrature
    # agrees with it.
    anim = result["animation"]
    v = float(anim.length.max()) / 4.0
    expected = torch.minimum(v * anim.tau, anim.length.unsqueeze(-1))
    torch.testing.assert_close(anim.s, expected, rtol=0, atol=1e-9 * float(anim.length.max()))
    drawing = ex.read_drawing(ex.logo_path())
    s = torcharc.arc_length(drawing, anim.t)
    assert float((s - expected).abs().max()) < 1e-8 * float(anim.length.max())
    gltf = pygltflib.GLTF2().load(str(result["gltf"]))
    assert len(gltf.nodes) == 2 * result["paths"] and len(gltf.animations) == 1
    times = gltf.accessors[gltf.animations[0].samplers[0].input]
    assert times.count == anim.tau.shape[0] and times.max[0] == pytest.approx(float(anim.tau[-1]))
    assert "paths traced" in capsys.readouterr().out


def test_text_outlines_letters_sit_at_their_advances():
    """Each letter's midpoint lies on the path at start + pen + advance/2 (arc length by
    quadrature from the closest point), and its outline keeps its shape."""
    for module in ("fontTools", "matplotlib"):
        pytest.importorskip(module)
    import torcharc
    from torcharc.geometry import closest_point

    ex = load("text_outlines")
    word, path = ex.read_word(ex.font_path(), "Ao b"), ex.text_path()
    assert word.pen.tolist() == pytest.approx(
        torch.cumsum(word.advance, 0).sub(word.advance).tolist())
    placed, anchors = ex.place_along(word, path, start=0.7)
    near = closest_point(path, anchors)
    assert float(near.distance.max()) < 1e-10
    s = torcharc.arc_length(path, near.t)
    torch.testing.assert_close(s, 0.7 + word.pen + word.advance / 2, rtol=0, atol=1e-9)
    alone = torcharc.BezierSpline.from_packed(word.points, word.offsets, degree=2, closed=True)
    torch.testing.assert_close(torcharc.arc_length(placed), torcharc.arc_length(alone))
    # A letter's points keep their distances to its anchor (rotation about the midpoint).
    mid = torch.stack([word.advance / 2, torch.zeros_like(word.advance)], -1)[word.owner]
    torch.testing.assert_close((placed.control_points - anchors[word.owner]).norm(dim=-1),
                               (word.points - mid).norm(dim=-1))


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_examples_on_cuda(tmp_path):
    fit = load("fit_trajectories").main([*FIT, "--device", "cuda", "--output", ""])
    gen = load("curve_generator").main([*GENERATOR, "--device", "cuda", "--output", ""])
    assert fit["device"].startswith("cuda") and gen["device"].startswith("cuda")
    assert fit["spline_mse_final"] < fit["spline_mse_start"]
    assert gen["loss_final"] < gen["loss_start"]


@pytest.mark.parametrize("on_terminal", [False, True])
def test_progress_bars_only_on_a_terminal(tmp_path, capsys, monkeypatch, on_terminal):
    """Without --no-progress the bars go to standard error only when it is a terminal: a
    piped log (pytest's capture is one) holds none."""
    pytest.importorskip("tqdm")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: on_terminal, raising=False)
    load("fit_trajectories").main(["--quick", "--steps", "2", "--device", "cpu",
                                   "--output", ""])
    load("curve_generator").main(["--quick", "--steps", "2", "--device", "cpu",
                                  "--output", ""])
    err = capsys.readouterr().err
    assert ("B-splines" in err and "PathNet" in err) == on_terminal
    if not on_terminal:
        assert "it/s" not in err and "\r" not in err
