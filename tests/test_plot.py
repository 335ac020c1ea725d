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


# ---------------------------------------------------------------------------- ragged batches
def _ragged():
    g = torch.Generator().manual_seed(3)
    data = [torch.randn(2 * m + 1, 2, dtype=F64, generator=g) for m in (1, 4, 2)]
    return torcharc.BezierSpline.ragged(data, degree=2), data


def _xy(line) -> np.ndarray:
    return np.column_stack(line.get_data())


def test_plot_sampling_draws_every_curve_of_a_ragged_batch():
    curve, data = _ragged()
    fig = plot.plot_sampling(curve, 9)
    u = torch.linspace(0, 1, 9, dtype=F64)
    t_speed = torcharc.invert(curve, u, normalized=True)
    dense = torch.linspace(0, 1, 600, dtype=F64)
    for ax, t in zip(fig.axes, (u.expand(3, 9), t_speed), strict=True):
        assert len(ax.lines) == 2 * len(data)                  # per curve: path, then dots
        for i, d in enumerate(data):
            alone = torcharc.BezierSpline(d, degree=2)
            np.testing.assert_allclose(_xy(ax.lines[i]), alone(dense).numpy(), atol=1e-12)
            np.testing.assert_allclose(_xy(ax.lines[len(data) + i]), alone(t[i]).numpy(),
                                       atol=1e-12)


def test_plot_speeds_draws_each_ragged_curve_at_its_own_constant_speed():
    curve, data = _ragged()
    fig = plot.plot_speeds(curve, 40, duration=2.0)
    lines = fig.axes[0].lines
    assert len(lines) == 2 * len(data)                         # constant t, then constant speed
    for i, d in enumerate(data):
        L = float(arc_length(torcharc.BezierSpline(d, degree=2)))
        np.testing.assert_allclose(lines[len(data) + i].get_ydata(), L / 2.0, rtol=1e-5)
    assert fig.axes[0].get_legend() is not None


def test_plot_samples_draws_packed_samples_and_their_gaps():
    curve, data = _ragged()
    dot = torch.tensor([[0.5, 0.5]] * 3, dtype=F64)            # a point: one sample
    curve = torcharc.BezierSpline.ragged(data + [dot], degree=2)
    samples = torcharc.sample_constant_speed(curve, spacing=0.25, method="newton")
    counts = samples.offsets.diff().tolist()
    assert counts[-1] == 1
    fig = plot.plot_samples(samples, curve)
    left, right = fig.axes
    B = len(counts)
    assert len(left.lines) == 2 * B and len(right.lines) == B  # path + dots; gaps
    dense = torch.linspace(0, 1, 600, dtype=F64)
    for b, (points, _) in enumerate(samples.split()):
        np.testing.assert_allclose(_xy(left.lines[2 * b]), curve[b](dense).numpy(), atol=1e-12)
        np.testing.assert_array_equal(_xy(left.lines[2 * b + 1]), points.numpy())
        gaps = np.linalg.norm(np.diff(points.numpy(), axis=0), axis=1)
        np.testing.assert_allclose(right.lines[b].get_ydata(), gaps, rtol=1e-15)
        np.testing.assert_array_equal(right.lines[b].get_xdata(), np.arange(len(gaps)))
        if len(gaps):                              # equal arc-length steps: chords <= 0.25
            assert gaps.max() <= 0.25 + 1e-9 and np.median(gaps) > 0.24
    assert f"{B} of {B} curve(s), {sum(counts)} samples" == left.get_title()
    # without the curve: dots only; max_curves keeps the first curves
    fig = plot.plot_samples(samples, max_curves=2)
    assert len(fig.axes[0].lines) == 2 and len(fig.axes[1].lines) == 2
    np.testing.assert_array_equal(_xy(fig.axes[0].lines[1]), samples.split()[1][0].numpy())
    assert fig.axes[0].get_title() == f"2 of {B} curve(s), {sum(counts[:2])} samples"


def test_plot_samples_takes_rectangular_samples_and_3d_points():
    curve = CatmullRom(torch.rand(2, 2, 5, 3, dtype=F64,
                                  generator=torch.Generator().manual_seed(2)))
    samples = torcharc.sample_constant_speed(curve, 6)
    fig = plot.plot_samples(samples, curve)
    left, right = fig.axes
    assert left.name == "3d" and len(left.lines) == 8 and len(right.lines) == 4
    flat = samples.points.reshape(4, 6, 3).numpy()
    for b in range(4):
        np.testing.assert_array_equal(np.column_stack(left.lines[2 * b + 1].get_data_3d()),
                                      flat[b])
        np.testing.assert_allclose(right.lines[b].get_ydata(),
                                   np.linalg.norm(np.diff(flat[b], axis=0), axis=1))


def test_plot_samples_errors():
    curve, _ = _ragged()
    samples = torcharc.sample_constant_speed(curve, spacing=0.5)
    with pytest.raises(TypeError, match="samples must be ConstantSpeedSamples or "
                                        "PackedSamples.*got tuple"):
        plot.plot_samples(tuple(samples))
    with pytest.raises(TypeError, match="curve must be a torcharc Curve, got str"):
        plot.plot_samples(samples, "curve")
    with pytest.raises(ValueError, match=r"curve has 1 curve\(s\) \(batch shape \(\)\) but "
                                         r"samples has 3"):
        plot.plot_samples(samples, curve[0])
    with pytest.raises(ValueError, match="max_curves"):
        plot.plot_samples(samples, max_curves=0)
    line = torcharc.sample_constant_speed(Bezier(torch.tensor([[0.0], [1.0]])), 4)
    with pytest.raises(ValueError, match="D >= 2, got D = 1"):
        plot.plot_samples(line)
    bad = torcharc.PackedSamples(samples.points[:-1], samples.t[:-1], samples.offsets)
    with pytest.raises(ValueError, match=r"samples.points must be \(Σ n_b, D\) with Σ n_b = "
                                         r"offsets\[-1\]"):
        plot.plot_samples(bad)


def test_glide_gif_of_a_ragged_batch(tmp_path):
    curve, _ = _ragged()
    path = plot.save_glide_gif(curve, tmp_path / "ragged.gif", num_frames=4, dpi=30)
    with PIL.open(path) as im:
        assert im.n_frames == 4


def test_demo_pictures_show_the_printed_surge_only():
    """speed.png's title gives the demo's one surge figure (the report's, over the same
    frames); sampling.png's titles, with surge=False, give none."""
    from torcharc.demo import demo_report

    report = demo_report(100)
    speeds = plot.plot_speeds(report.curve, 100)
    assert f"constant t {report.surge:.2f}," in speeds.axes[0].get_title()
    dots = plot.plot_sampling(report.curve, 21, surge=False)
    assert all("max/min" not in ax.get_title() for ax in dots.axes)
    assert "max/min" in plot.plot_sampling(report.curve, 21).axes[0].get_title()
    with pytest.raises(TypeError, match="surge must be a bool"):
        plot.plot_sampling(report.curve, 21, surge="no")
