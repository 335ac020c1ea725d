"""Previews: lazy imports, what the figures show, and GIFs that play."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

import torcharc
from torcharc import ArcLengthTable, Bezier, CatmullRom, Ease, Helix, animate, arc_length

pytest.importorskip("matplotlib")
PIL = pytest.importorskip("PIL.Image")

from torcharc import plot  # noqa: E402

F64 = torch.float64


def demo_curve() -> CatmullRom:
    return CatmullRom(torch.tensor([[0.0, 0.0], [0.5, 0.2], [10.0, 0.0]], dtype=F64), alpha=0.0)


def test_matplotlib_is_imported_lazily():
    code = ("import sys, torcharc, torcharc.plot; "
            "assert 'matplotlib' not in sys.modules and 'PIL' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_plot_sampling_shows_constant_t_and_constant_speed_dots(tmp_path):
    curve = demo_curve()
    table = ArcLengthTable(curve, size=256)
    fig = plot.plot_sampling(curve, 11, table=table)
    left, right = fig.axes
    dots_t = np.column_stack(left.lines[1].get_data())
    dots_s = np.column_stack(right.lines[1].get_data())
    expected_t = curve(torch.linspace(0, 1, 11, dtype=F64)).numpy()
    assert np.allclose(dots_t, expected_t)
    # equal arc length between the right panel's dots (measured by quadrature)
    t_of_dots = torcharc.invert(curve, torch.linspace(0, 1, 11, dtype=F64), normalized=True,
                                table=table)
    gaps = torch.diff(arc_length(curve, t_of_dots))
    assert torch.allclose(gaps, gaps.mean().expand_as(gaps), rtol=1e-4)
    assert np.allclose(dots_s, curve(t_of_dots).numpy())
    assert "speed max/min = 1.00" in right.get_title()
    fig.savefig(tmp_path / "sampling.png")
    assert (tmp_path / "sampling.png").stat().st_size > 1000


def test_plot_speeds_constant_line_is_length_over_duration():
    curve = demo_curve()
    fig = plot.plot_speeds(curve, 50, duration=2.0, size=256)
    ax = fig.axes[0]
    constant_t, constant_speed = ax.lines
    L = float(arc_length(curve))
    assert np.allclose(constant_speed.get_ydata(), L / 2.0, rtol=1e-4)
    assert constant_t.get_ydata().max() / constant_t.get_ydata().min() > 5
    assert ax.get_legend() is not None


def test_three_dimensional_curves_get_3d_axes():
    fig = plot.plot_sampling(Helix(1.0, 1.0, 2.0).double(), 9, size=64)
    assert all(ax.name == "3d" for ax in fig.axes)


def test_glide_gif_plays(tmp_path):
    path = plot.save_glide_gif(demo_curve(), tmp_path / "out/glide.gif", num_frames=6, dpi=40,
                               size=64)
    with PIL.open(path) as im:
        assert im.n_frames == 6
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(3)
        later = np.asarray(im.convert("RGB"))
    assert first.shape == later.shape and not np.array_equal(first, later)


def test_animation_gif(tmp_path):
    curve = torcharc.random_camera_paths(2, 4, generator=torch.Generator().manual_seed(1))
    anim = animate(curve, Ease(0.5), fps=8, size=64)
    path = plot.save_animation_gif(anim, tmp_path / "anim.gif", dpi=40)
    with PIL.open(path) as im:
        assert im.n_frames == anim.num_frames


def test_plot_errors(tmp_path):
    with pytest.raises(TypeError, match="curve must be a torcharc Curve"):
        plot.plot_sampling("curve")
    line = Bezier(torch.tensor([[0.0], [1.0]]))
    with pytest.raises(ValueError, match="D >= 2"):
        plot.plot_sampling(line)
    with pytest.raises(ValueError, match="D >= 2"):
        plot.save_glide_gif(line, tmp_path / "x.gif")
    with pytest.raises(TypeError, match="animation must be an Animation"):
        plot.save_animation_gif(None, tmp_path / "x.gif")
