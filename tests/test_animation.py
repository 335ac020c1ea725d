"""Batched animation: constant speed at every frame, profiles end where they should, frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import quad

import torcharc
from torcharc import (
    ArcLengthTable,
    CatmullRom,
    ConstantSpeed,
    DistanceKeyed,
    Ease,
    Helix,
    Markers,
    PiecewiseLinearSpeed,
    Trapezoid,
    animate,
    random_camera_paths,
)
from torcharc.diagnostics import apparent_speed, frame_speeds, surge_ratio
from torcharc.geometry import quaternion_to_matrix

F64 = torch.float64


def demo_curve() -> CatmullRom:
    pts = torch.tensor([[0.0, 0.0], [0.5, 0.2], [10.0, 0.0]], dtype=F64)
    return CatmullRom(pts, alpha=0.0)


def paths(n: int = 3, closed: bool = False) -> CatmullRom:
    return random_camera_paths(n, 5, closed=closed, generator=torch.Generator().manual_seed(4),
                               dtype=F64)


def reference_s(curve, t: float) -> float:
    """s(t) by SciPy's adaptive quadrature of the speed (independent of torcharc's code)."""
    knots = curve.breakpoints.tolist()
    speed = lambda x: float(curve.speed(torch.tensor([x], dtype=F64))[0])  # noqa: E731
    return quad(speed, 0.0, t, points=[k for k in knots if 0 < k < t], epsabs=1e-13,
                epsrel=1e-13, limit=200)[0]


# ---------------------------------------------------------------------------- speed
def test_constant_speed_at_every_frame():
    curve = demo_curve()
    anim = animate(curve, ConstantSpeed(2.5), fps=4, size=512)
    L = float(anim.length)
    assert anim.num_frames == math.ceil(L / 2.5 * 4 - 1e-9) + 1
    for k in range(0, anim.num_frames, 3):
        expected = min(2.5 * float(anim.tau[k]), L)
        assert abs(reference_s(curve, float(anim.t[k])) - expected) < 1e-7 * L, k
    assert torch.allclose(anim.speed[:-1], torch.full((anim.num_frames - 1,), 2.5, dtype=F64))


def test_constant_t_surges_and_constant_speed_does_not():
    curve = demo_curve()
    anim = animate(curve, ConstantSpeed(1.0), num_frames=200, fps=20, size=512)
    t_uniform = torch.linspace(0, 1, 200, dtype=F64)
    assert float(surge_ratio(apparent_speed(curve, t_uniform, anim.tau))) > 5.0
    # chords between frames cut the demo's tight loop short; the apparent speed does not
    chords = frame_speeds(anim.positions, 20)[:-1]
    steady = apparent_speed(curve, anim.t, anim.tau)[:-1]            # before it stops
    assert float(surge_ratio(chords)) > 1.2
    assert float(surge_ratio(steady)) < 1 + 1e-4                 # the size-512 table


@pytest.mark.parametrize("profile", [
    Ease(3.0, kind="sine"),
    Trapezoid(a_max=4.0, v_max=6.0),
    torcharc.Checkpoints([0.0, 1.0, 3.0], [0.0, 2.0, 10.35]),
], ids=["ease", "trapezoid", "checkpoints"])
def test_profiles_end_at_the_length_and_duration(profile):
    curve = demo_curve()
    table = ArcLengthTable(curve, size=512)
    anim = animate(curve, profile, fps=30, table=table)
    bound = profile.bind(table.length)
    T = float(bound.duration)
    assert anim.num_frames == math.ceil(T * 30 - 1e-9) + 1
    assert float(anim.tau[-2]) < T <= float(anim.tau[-1]) + 1e-12
    expected_end = min(float(bound.total_distance), float(table.length))
    assert math.isclose(float(anim.s[-1]), expected_end, rel_tol=1e-12)
    assert bool((torch.diff(anim.s) >= -1e-12).all())
    assert torch.allclose(anim.speed, bound.speed(anim.tau), atol=1e-12)


# ---------------------------------------------------------------------------- batch & frames
def test_batched_shapes_unit_quaternions_and_continuity():
    curve = paths(3)
    anim = animate(curve, Ease(2.0), fps=15, size=256)
    F = anim.num_frames
    assert anim.positions.shape == (3, F, 3) and anim.t.shape == (3, F)
    assert anim.orientations.shape == (3, F, 4) and anim.tau.shape == (F,)
    assert torch.allclose(anim.orientations.norm(dim=-1), torch.ones(3, F, dtype=F64))
    assert bool(((anim.orientations[:, 1:] * anim.orientations[:, :-1]).sum(-1) > 0).all())
    assert torch.allclose(anim.tangents.norm(dim=-1), torch.ones(3, F, dtype=F64))
    R = anim.rotation_matrices()
    assert torch.allclose(R[..., 0], anim.tangents, atol=1e-10)
    assert torch.allclose(R[..., 1], anim.normals, atol=1e-10)
    # batched equals one-by-one
    one = animate(CatmullRom(curve.points[1]), Ease(2.0), fps=15, size=256)
    assert torch.allclose(one.positions, anim.positions[1], atol=1e-10)


def test_per_curve_profile_parameters():
    curve = paths(3)
    speeds = torch.tensor([1.0, 2.0, 4.0], dtype=F64)
    anim = animate(curve, ConstantSpeed(speeds), fps=10, num_frames=5, size=256)
    expected = torch.minimum(speeds[:, None] * anim.tau, anim.length[:, None])
    assert torch.allclose(anim.s, expected, atol=1e-12)


def test_ping_pong_retraces_with_the_same_frames():
    curve = paths(2)
    anim = animate(curve, torcharc.FixedDuration(2.0), fps=10, mode="ping-pong", size=256)
    assert anim.num_frames == 40                              # frame 40 would repeat frame 0
    fwd = slice(1, 20)                                        # frame k pairs with 40 - k
    back = torch.arange(39, 20, -1)
    assert torch.allclose(anim.positions[:, fwd], anim.positions[:, back], atol=1e-9)
    dots = (anim.orientations[:, fwd] * anim.orientations[:, back]).sum(-1).abs()
    assert torch.allclose(dots, torch.ones_like(dots), atol=1e-9)
    assert bool((anim.speed[:, fwd] > 0).all()) and bool((anim.speed[:, back] < 0).all())


def test_closed_loop_wraps_and_counts_marker_passes():
    curve = paths(1, closed=True)
    table = ArcLengthTable(curve, size=256)
    L = float(table.length)
    profile = ConstantSpeed(L / 2.0)                          # one lap per 2 s
    markers = Markers(torch.tensor([[0.25 * L, 0.5 * L]], dtype=F64), ["a", "b"],
                      period=table.length)
    anim = animate(curve, profile, fps=10, num_frames=50, mode="loop", table=table,
                   markers=markers)
    assert bool((anim.s >= 0).all()) and bool((anim.s <= L + 1e-9).all())
    assert torch.allclose(anim.s_unwrapped, L / 2.0 * anim.tau.expand(1, -1), atol=1e-9)
    travelled = float(anim.s_unwrapped[0, -1])
    events = anim.events()
    for j, name in enumerate(["a", "b"]):
        m = float(markers.distances[0, j])
        expected = sum(1 for k in range(10) if 0 < m + k * L <= travelled)
        assert sum(e["count"] for e in events if e["name"] == name) == expected
    # a closed curve wraps distances beyond one lap even in "once" mode
    long = PiecewiseLinearSpeed([0.0, 5.0], [L, L])           # 5 laps
    once = animate(curve, long, fps=2, table=table)
    assert float(once.s_unwrapped[0, -1]) > 4 * L and float(once.s.max()) <= L + 1e-9
    torch.testing.assert_close(once.positions[0, -1], curve(torch.tensor(1.0, dtype=F64))[0])


def test_roll_keyed_by_distance():
    curve = Helix(1.0, 1.0, 1.0).double()
    L = float(curve.exact_length())
    roll = DistanceKeyed(torch.tensor([0.0, L], dtype=F64), torch.tensor([0.0, 1.0], dtype=F64))
    plain = animate(curve, Ease(1.0), fps=10, size=64)
    rolled = animate(curve, Ease(1.0), fps=10, size=64, roll=roll)
    ang = torch.atan2((torch.linalg.cross(plain.normals, rolled.normals) * plain.tangents).sum(-1),
                      (plain.normals * rolled.normals).sum(-1))
    assert torch.allclose(ang, plain.s / L, atol=1e-10)


def test_camera_up_and_frenet_orientations():
    curve = Helix(2.0, 1.0, 1.0).double()
    cam = animate(curve, Ease(1.0), fps=8, size=64, orientation="camera", frame="up")
    R = quaternion_to_matrix(cam.orientations)
    assert torch.allclose(-R[..., 2], cam.tangents, atol=1e-10)         # looks along -Z
    assert torch.allclose(R[..., 1], cam.normals, atol=1e-10)           # +Y is the normal
    assert torch.allclose(cam.binormals[..., 2], torch.zeros(cam.num_frames, dtype=F64),
                          atol=1e-12)                                   # level horizon
    fren = animate(curve, Ease(1.0), fps=8, size=64, frame="frenet")
    theta = 2 * math.pi * fren.t
    normal = torch.stack([-torch.cos(theta), -torch.sin(theta), torch.zeros_like(theta)], -1)
    assert torch.allclose(fren.normals, normal, atol=1e-10)


def test_planar_heading_quaternions():
    curve = demo_curve()
    anim = animate(curve, Ease(1.0), fps=10, size=256)
    q = anim.orientations
    heading = 2 * torch.atan2(q[..., 2], q[..., 3])
    expected = torch.atan2(anim.tangents[..., 1], anim.tangents[..., 0])
    diff = torch.remainder(heading - expected + math.pi, 2 * math.pi) - math.pi
    assert diff.abs().max() < 1e-12 and torch.all(q[..., :2] == 0)
    assert anim.binormals is None


def test_inversion_methods_agree():
    curve = demo_curve()
    table = ArcLengthTable(curve, size=512)
    base = animate(curve, Ease(2.0), fps=10, table=table)
    newton = animate(curve, Ease(2.0), fps=10, method="newton", table=table)
    ode = animate(curve, Ease(2.0), fps=10, method="ode")
    assert torch.allclose(newton.positions, base.positions, atol=1e-8)
    assert torch.allclose(ode.positions, base.positions, atol=1e-6)


def test_gradients_reach_control_points_and_profile():
    pts = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [2.0, 0.0, 1.0]], dtype=F64)
    curve = CatmullRom(pts, learnable=True)
    v = torch.tensor(0.5, dtype=F64, requires_grad=True)
    anim = animate(curve, ConstantSpeed(v), fps=2, num_frames=4, size=64)
    (anim.positions.sum() + anim.orientations.sum()).backward()
    assert curve.points.grad is not None and torch.isfinite(curve.points.grad).all()
    assert v.grad is not None and torch.isfinite(v.grad)


# ---------------------------------------------------------------------------- helpers
def test_random_camera_paths():
    a = random_camera_paths(4, 6, step=2.0, generator=torch.Generator().manual_seed(9))
    b = random_camera_paths(4, 6, step=2.0, generator=torch.Generator().manual_seed(9))
    assert torch.equal(a.points, b.points) and a.points.shape == (4, 6, 3)
    steps = torch.diff(a.points, dim=-2).norm(dim=-1)
    assert bool((steps >= 1.0 - 1e-6).all()) and bool((steps <= 3.0 + 1e-6).all())
    loop = random_camera_paths(2, 4, closed=True, dim=2)
    assert loop.closed and loop.dim == 2
    with pytest.raises(ValueError, match="num_waypoints must be >= 3"):
        random_camera_paths(2, 2, closed=True)
    with pytest.raises(ValueError, match="extent and step must be > 0"):
        random_camera_paths(2, 4, extent=0.0)


def test_frame_speeds_and_surge_ratio_closed_form():
    pos = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0], [1.0, 5.0]])
    v = frame_speeds(pos, fps=10)
    assert torch.allclose(v, torch.tensor([10.0, 30.0, 20.0]))
    assert math.isclose(float(surge_ratio(v)), 3.0)
    assert math.isinf(float(surge_ratio(torch.tensor([0.0, 1.0]))))


def test_animate_errors():
    curve = demo_curve()
    with pytest.raises(TypeError, match="profile must be a SpeedProfile"):
        animate(curve, 2.0)
    with pytest.raises(ValueError, match="unknown frame 'twisty'"):
        animate(curve, Ease(1.0), frame="twisty")
    with pytest.raises(ValueError, match="unknown orientation"):
        animate(curve, Ease(1.0), orientation="sideways")
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        animate(curve, Ease(1.0), method="magic")
    with pytest.raises(ValueError, match="must broadcast to the curve's"):
        animate(curve, ConstantSpeed(torch.tensor([1.0, 2.0], dtype=F64)), size=16)
    with pytest.raises(ValueError, match=r"tau must have shape \(F,\)"):
        animate(curve, Ease(1.0), tau=torch.zeros(2, 3, dtype=F64), size=16)
    with pytest.raises(ValueError, match="no markers"):
        animate(curve, Ease(1.0), num_frames=2, size=16).events()
    with pytest.raises(TypeError, match="curve must be a torcharc Curve"):
        animate(np.zeros(3), Ease(1.0))


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_animation_on_cuda_matches_cpu():
    curve = paths(2)
    profile = Trapezoid(a_max=3.0, v_max=4.0)
    cpu = animate(curve, profile, fps=10, size=128, frame_samples=16)
    gpu = animate(curve.to("cuda"), profile, fps=10, size=128, frame_samples=16)
    assert gpu.positions.device.type == "cuda" and gpu.orientations.device.type == "cuda"
    torch.testing.assert_close(gpu.positions.cpu(), cpu.positions, atol=1e-9, rtol=0)
    torch.testing.assert_close(gpu.orientations.cpu(), cpu.orientations, atol=1e-9, rtol=0)
    table = ArcLengthTable(curve, size=128)          # curve is on the GPU now (Module.to)
    hit = torcharc.geometry.closest_point(curve, gpu.positions[:, ::3], table=table)
    assert hit.distance.max() < 1e-7


def test_docs_motion_examples_run(tmp_path, monkeypatch):
    """The python blocks of docs/motion.md run, in order, in one namespace."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "motion.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```\s*$", text, re.S | re.M)
    assert len(blocks) >= 3
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "docs/motion.md"}
    for block in blocks:
        exec(compile(block, "docs/motion.md", "exec"), namespace)
    assert namespace["positions"].shape == namespace["anim"].positions.shape
    assert (tmp_path / "cameras.npz").is_file()


# ---------------------------------------------------------------------------- batch indexing
PER_CURVE = ("t", "s", "s_unwrapped", "speed", "positions", "tangents", "normals",
             "binormals", "orientations", "length")


@pytest.fixture(scope="module")
def grid_anim():
    """Six 3-D paths as a (2, 3) batch, with per-curve markers and periods."""
    curve = CatmullRom(paths(6, closed=True).points.reshape(2, 3, -1, 3), closed=True)
    markers = Markers(torch.rand(2, 3, 2, dtype=F64, generator=torch.Generator().manual_seed(1)),
                      ["a", "b"], period=torch.full((2, 3), 50.0, dtype=F64))
    return animate(curve, Ease(1.0), fps=6, mode="loop", markers=markers,
                   metadata={"scene": 1})


@pytest.mark.parametrize("index", [1, (0, 2), slice(1, 3), (slice(None), [2, 0]),
                                   (Ellipsis, 1), torch.tensor([True, False]), None])
def test_indexing_selects_curves_of_every_field(grid_anim, index):
    part = grid_anim[index]
    key = index if isinstance(index, tuple) else (index,)
    assert part.batch_shape == grid_anim.length[key].shape
    for name in PER_CURVE:
        full = getattr(grid_anim, name)
        trailing = full.ndim - grid_anim.length.ndim
        assert torch.equal(getattr(part, name), full[(*key, *(slice(None),) * trailing)]), name
    assert part.tau is grid_anim.tau and part.metadata == {"scene": 1}
    assert (part.fps, part.mode, part.closed) == (grid_anim.fps, "loop", True)
    d = grid_anim.markers.distances[(*key, slice(None))]
    assert torch.equal(part.markers.distances, d) and part.markers.names == ["a", "b"]
    assert part.markers.period.shape == part.batch_shape


def test_indexing_a_curve_matches_animating_it_alone(grid_anim):
    one = grid_anim[1, 2]
    assert one.positions.shape == (grid_anim.num_frames, 3) and one.length.shape == ()
    alone = animate(CatmullRom(paths(6, closed=True).points[5], closed=True), Ease(1.0), fps=6,
                    mode="loop")
    torch.testing.assert_close(one.positions, alone.positions, rtol=1e-9, atol=1e-9)


def test_indexing_errors(grid_anim):
    with pytest.raises(IndexError, match=r"does not fit an animation of batch shape \(2, 3\)"):
        grid_anim[0, 1, 2]                           # the third index would address frames
    with pytest.raises(IndexError, match="does not fit"):
        grid_anim[5]
    with pytest.raises(IndexError, match=r"batch shape \(\)"):
        grid_anim[0, 0][0]


def test_concat_inverts_slicing(grid_anim):
    for dim, parts in ((0, [grid_anim[:1], grid_anim[1:]]),
                       (1, [grid_anim[:, :1], grid_anim[:, 1:]]),
                       (-1, [grid_anim[:, i:i + 1] for i in range(3)])):
        joined = torcharc.Animation.concat(parts, dim=dim)
        for name in PER_CURVE + ("tau",):
            assert torch.equal(getattr(joined, name), getattr(grid_anim, name)), (dim, name)
        assert torch.equal(joined.markers.distances, grid_anim.markers.distances)
        assert torch.equal(joined.markers.period, grid_anim.markers.period)
    assert torcharc.Animation.concat([grid_anim]).positions is not None


def test_concat_of_separate_animations_matches_one_batch():
    curves = paths(4)
    whole = animate(curves, ConstantSpeed(3.0), fps=4, num_frames=9)
    parts = [animate(CatmullRom(curves.points[i:i + 2]), ConstantSpeed(3.0), fps=4, num_frames=9)
             for i in (0, 2)]
    joined = torcharc.Animation.concat(parts)
    assert joined.batch_shape == (4,) and joined.markers is None
    for name in PER_CURVE:
        torch.testing.assert_close(getattr(joined, name), getattr(whole, name), rtol=1e-8,
                                   atol=1e-8)


def test_shared_markers_stay_shared():
    curves = paths(2)
    markers = Markers(torch.tensor([1.0, 2.0], dtype=F64), ["x", "y"])
    anim = animate(curves, Ease(1.0), fps=4, markers=markers)
    joined = torcharc.Animation.concat([anim[:1], anim[1:]])
    assert torch.equal(joined.markers.distances, markers.distances)
    assert joined.events() == anim.events()


def test_concat_errors(grid_anim):
    a = grid_anim[:1]
    concat = torcharc.Animation.concat
    with pytest.raises(ValueError, match="at least one animation"):
        concat([])
    with pytest.raises(TypeError, match=r"animations\[1\] must be an Animation, got dict"):
        concat([a, {}])
    with pytest.raises(TypeError, match="dim must be an int, got float"):
        concat([a, a], dim=0.0)
    with pytest.raises(ValueError, match=r"dim must be a batch dimension in \[-2, 2\)"):
        concat([a, a], dim=2)                      # would join frames
    other_fps = animate(CatmullRom(paths(3, closed=True).points, closed=True), Ease(1.0),
                        fps=5, mode="loop")
    with pytest.raises(ValueError, match=r"animations\[1\] has fps 5.0, animations\[0\] has 6.0"):
        concat([grid_anim[0], other_fps])
    with pytest.raises(ValueError, match="metadata"):
        concat([a, type(a)(**{**a.__dict__, "metadata": {"scene": 2}})])
    with pytest.raises(ValueError, match="other frame times tau"):
        concat([a, type(a)(**{**a.__dict__, "tau": a.tau + 1.0})])
    with pytest.raises(ValueError, match=r"batch shape \(1, 2\), which differs from \(1, 3\)"):
        concat([a, grid_anim[:1, :2]])
    with pytest.raises(ValueError, match="no markers or markers with the same names"):
        concat([a, type(a)(**{**a.__dict__, "markers": None})])
    with pytest.raises(ValueError, match=r"differ in which of \['normals', 'binormals'\]"):
        concat([a, type(a)(**{**a.__dict__, "normals": None, "binormals": None})])
    with pytest.raises(ValueError, match="dtype torch.float32"):
        concat([a, type(a)(**{**a.__dict__, "positions": a.positions.float()})])
