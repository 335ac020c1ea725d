"""glTF 2.0 export: read back with pygltflib; accessors, bounds, counts and timing."""

from __future__ import annotations

import json
import shutil
import subprocess
import textwrap
import warnings

import numpy as np
import pytest
import torch

import torcharc
from torcharc.io import save_gltf

pygltflib = pytest.importorskip("pygltflib")

F64 = torch.float64


def animation_3d(batch=(3,), frames_fps=10, **kw):
    g = torch.Generator().manual_seed(0)
    curve = torcharc.CatmullRom(torch.randn(*batch, 5, 3, generator=g, dtype=F64))
    return torcharc.animate(curve, torcharc.Ease(duration=2.0), fps=frames_fps, **kw)


def animation_2d():
    curve = torcharc.Circle(torch.tensor([1.0, 2.0], dtype=F64))
    return torcharc.animate(curve, torcharc.ConstantSpeed(2.0), fps=12, num_frames=25)


def accessor_array(gltf, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
    blob = gltf.binary_blob()
    start = view.byteOffset + acc.byteOffset
    data = np.frombuffer(blob, dtype="<f4", count=acc.count * width, offset=start)
    assert view.byteLength >= acc.count * width * 4
    return data.reshape(acc.count, width)


def check_structure(gltf) -> None:
    """The validator's rules on the layout, checked on what was read back."""
    assert gltf.asset.version == "2.0"
    blob = gltf.binary_blob()
    assert gltf.buffers[0].byteLength == len(blob) and len(blob) % 4 == 0
    end = 0
    for view in gltf.bufferViews:
        assert view.buffer == 0 and view.byteOffset % 4 == 0
        end = max(end, view.byteOffset + view.byteLength)
    assert end <= len(blob)
    vertex_views = {gltf.accessors[p.attributes.POSITION].bufferView
                    for m in gltf.meshes for p in m.primitives}
    animation_views = {gltf.accessors[i].bufferView for a in gltf.animations
                       for s in a.samplers for i in (s.input, s.output)}
    assert not vertex_views & animation_views
    for i in vertex_views:
        assert gltf.bufferViews[i].target == pygltflib.ARRAY_BUFFER
    for i in animation_views:
        assert gltf.bufferViews[i].target is None
    for k, acc in enumerate(gltf.accessors):
        values = accessor_array(gltf, k)
        assert acc.componentType == pygltflib.FLOAT
        # min/max equal the float32 data exactly (the validator compares them so).
        np.testing.assert_array_equal(np.array(acc.min, dtype=np.float32), values.min(0))
        np.testing.assert_array_equal(np.array(acc.max, dtype=np.float32), values.max(0))


@pytest.mark.parametrize("path_mesh", [True, False])
def test_round_trip_3d(tmp_path, path_mesh):
    anim = animation_3d()
    path = save_gltf(anim, tmp_path / "out" / "anim.glb", path_mesh=path_mesh)
    assert path.exists() and path.read_bytes()[:4] == b"glTF"
    gltf = pygltflib.GLTF2.load(str(path))
    check_structure(gltf)
    B, F = 3, anim.num_frames
    followers = [n for n in gltf.nodes if n.name.startswith("curve ")]
    paths = [n for n in gltf.nodes if n.name.startswith("path ")]
    assert len(followers) == B and len(paths) == (B if path_mesh else 0)
    assert len(gltf.meshes) == len(paths)
    assert sorted(gltf.scenes[gltf.scene].nodes) == list(range(len(gltf.nodes)))
    (animation,) = gltf.animations
    assert len(animation.channels) == 2 * B
    inputs = {animation.samplers[c.sampler].input for c in animation.channels}
    assert len(inputs) == 1                                   # one shared time accessor
    times = accessor_array(gltf, inputs.pop())[:, 0]
    np.testing.assert_array_equal(times, anim.tau.numpy().astype(np.float32))
    assert (np.diff(times) > 0).all() and times[0] >= 0
    for channel in animation.channels:
        sampler = animation.samplers[channel.sampler]
        assert sampler.interpolation == "LINEAR"
        node = gltf.nodes[channel.target.node]
        b = int(node.name.split()[1])
        values = accessor_array(gltf, sampler.output)
        assert values.shape[0] == F
        if channel.target.path == "translation":
            np.testing.assert_array_equal(values, anim.positions[b].numpy().astype(np.float32))
            assert node.translation == values[0].tolist()
        else:
            assert channel.target.path == "rotation"
            np.testing.assert_allclose(np.linalg.norm(values, axis=-1), 1.0, atol=1e-6)
            np.testing.assert_allclose(values, anim.orientations[b].numpy(), atol=1e-6)
        assert node.extras["length"] == pytest.approx(float(anim.length[b]))
    for mesh, node in zip(gltf.meshes, paths, strict=True):
        (prim,) = mesh.primitives
        assert prim.mode == pygltflib.LINE_STRIP
        assert gltf.accessors[prim.attributes.POSITION].count == F
        b = int(node.name.split()[1])
        np.testing.assert_array_equal(accessor_array(gltf, prim.attributes.POSITION),
                                      anim.positions[b].numpy().astype(np.float32))
    assert animation.extras["fps"] == 10.0 and animation.extras["batch_shape"] == [3]


def test_planar_animation_lies_in_z0(tmp_path):
    anim = animation_2d()
    gltf = pygltflib.GLTF2.load(str(save_gltf(anim, tmp_path / "circle.glb")))
    check_structure(gltf)
    channel = next(c for c in gltf.animations[0].channels if c.target.path == "translation")
    xyz = accessor_array(gltf, gltf.animations[0].samplers[channel.sampler].output)
    np.testing.assert_array_equal(xyz[:, 2], 0.0)
    np.testing.assert_allclose(xyz[:, :2], anim.positions[0].numpy(), atol=1e-6)
    # Headings turn about z: rotation quaternions (0, 0, sin, cos).
    channel = next(c for c in gltf.animations[0].channels if c.target.path == "rotation")
    q = accessor_array(gltf, gltf.animations[0].samplers[channel.sampler].output)
    np.testing.assert_array_equal(q[:, :2], 0.0)


def test_batch_dims_flattened_and_no_orientations(tmp_path):
    anim = animation_3d(batch=(2, 2), frame="none")
    assert anim.orientations is None
    gltf = pygltflib.GLTF2.load(str(save_gltf(anim, tmp_path / "grid.glb", path_mesh=False)))
    check_structure(gltf)
    assert [n.name for n in gltf.nodes] == [f"curve {i}" for i in range(4)]
    assert {c.target.path for c in gltf.animations[0].channels} == {"translation"}
    assert all(n.rotation is None for n in gltf.nodes)
    out = gltf.animations[0].samplers[3].output
    np.testing.assert_array_equal(accessor_array(gltf, out),
                                  anim.positions[1, 1].numpy().astype(np.float32))


def test_errors(tmp_path):
    anim = animation_3d()
    with pytest.raises(TypeError, match=r"animation must be a torcharc Animation, got dict"):
        save_gltf({}, tmp_path / "a.glb")
    with pytest.raises(TypeError, match=r"path_mesh must be a bool"):
        save_gltf(anim, tmp_path / "a.glb", path_mesh=1)
    with pytest.raises(ValueError, match=r"ending in \.glb \(binary\) or \.gltf \(JSON\), got "
                                         r"'.*a\.obj'"):
        save_gltf(anim, tmp_path / "a.obj")
    with pytest.raises(ValueError, match=r"embed applies to \.gltf files only"):
        save_gltf(anim, tmp_path / "a.glb", embed=True)
    with pytest.raises(TypeError, match=r"embed must be a bool"):
        save_gltf(anim, tmp_path / "a.gltf", embed=1)
    with pytest.raises(ValueError, match=r"yfov must be in \(0, π\) radians, got 4"):
        save_gltf(anim, tmp_path / "a.glb", yfov=4.0)
    with pytest.raises(TypeError, match=r"yfov must be a number"):
        save_gltf(anim, tmp_path / "a.glb", yfov="wide")
    assert not list(tmp_path.iterdir())
    from dataclasses import replace
    with pytest.raises(ValueError, match=r"strictly increasing in float32, but tau\[1\]"):
        save_gltf(replace(anim, tau=anim.tau.clone().index_fill_(0, torch.tensor([2]), 0.1)),
                  tmp_path / "a.glb")
    with pytest.raises(ValueError, match=r"strictly increasing in float32"):
        tau = torch.arange(anim.num_frames, dtype=F64) * 1e-9 + 1.0     # equal in float32
        save_gltf(replace(anim, tau=tau), tmp_path / "a.glb")
    with pytest.raises(ValueError, match=r"times must be >= 0, got tau\[0\] = -1"):
        save_gltf(replace(anim, tau=anim.tau - 1.0), tmp_path / "a.glb")
    with pytest.raises(ValueError, match=r"zero quaternion"):
        save_gltf(replace(anim, orientations=torch.zeros_like(anim.orientations)),
                  tmp_path / "a.glb")
    with pytest.raises(ValueError, match=r"positions must be finite"):
        bad = anim.positions.clone()
        bad[0, 0, 0] = float("nan")
        save_gltf(replace(anim, positions=bad), tmp_path / "a.glb")
    g = torch.Generator().manual_seed(1)
    anim4 = torcharc.animate(torcharc.Polyline(torch.randn(4, 4, generator=g, dtype=F64)),
                             torcharc.ConstantSpeed(1.0), num_frames=3)
    with pytest.raises(ValueError, match=r"2-D or 3-D animation.*D = 4"):
        save_gltf(anim4, tmp_path / "a.glb")


# ---------------------------------------------------------------------------- the validator
def validator() -> tuple[str, str] | None:
    """``(node, NODE_PATH)`` when node and the npm package gltf-validator are installed."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None:
        return None
    paths = []
    if npm is not None:
        try:
            paths.append(subprocess.run([npm, "root", "-g"], capture_output=True, text=True,
                                        timeout=30).stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
    env_path = ":".join(p for p in paths if p)
    probe = subprocess.run([node, "-e", "require.resolve('gltf-validator')"],
                           capture_output=True, env={"NODE_PATH": env_path, "PATH": ""},
                           timeout=30)
    return (node, env_path) if probe.returncode == 0 else None


SCRIPT = textwrap.dedent("""
    const fs = require('fs');
    const validator = require('gltf-validator');
    const data = new Uint8Array(fs.readFileSync(process.argv[1]));
    validator.validateBytes(data, {maxIssues: 100})
      .then((report) => console.log(JSON.stringify(report.issues)))
      .catch((e) => { console.error(e); process.exit(2); });
""")


def test_khronos_validator_reports_nothing(tmp_path):
    found = validator()
    if found is None:
        pytest.skip("node or the npm package gltf-validator is not installed")
    node, node_path = found
    files = [save_gltf(animation_3d(), tmp_path / "a.glb"),
             save_gltf(animation_2d(), tmp_path / "b.glb"),
             save_gltf(animation_3d(batch=(2, 2), frame="none"), tmp_path / "c.glb")]
    for file in files:
        run = subprocess.run([node, "-e", SCRIPT, str(file)], capture_output=True, text=True,
                             env={"NODE_PATH": node_path, "PATH": ""}, timeout=60)
        assert run.returncode == 0, run.stderr
        issues = json.loads(run.stdout)
        assert (issues["numErrors"], issues["numWarnings"], issues["numInfos"],
                issues["numHints"]) == (0, 0, 0, 0), issues["messages"]


# ------------------------------------------------------------------- .gltf and cameras
def load(path):
    """A glTF file read back by pygltflib, its buffer loaded (from the .bin or data URI)."""
    gltf = pygltflib.GLTF2().load(str(path))
    if gltf.binary_blob() is None:
        with warnings.catch_warnings():          # "the .bin file is left orphaned": kept
            warnings.simplefilter("ignore", UserWarning)
            gltf.convert_buffers(pygltflib.BufferFormat.BINARYBLOB)
    return gltf


def test_gltf_json_with_a_bin_file_or_embedded_holds_the_glb_data(tmp_path):
    anim = animation_3d()
    glb = load(save_gltf(anim, tmp_path / "a.glb"))
    split = save_gltf(anim, tmp_path / "b.gltf")
    embedded = save_gltf(anim, tmp_path / "c.gltf", embed=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.glb", "b.bin", "b.gltf", "c.gltf"]
    doc = json.loads(split.read_text())
    assert doc["buffers"][0]["uri"] == "b.bin"
    assert json.loads(embedded.read_text())["buffers"][0]["uri"].startswith(
        "data:application/octet-stream;base64,")
    for path in (split, embedded):
        gltf = load(path)
        check_structure(gltf)
        assert len(gltf.accessors) == len(glb.accessors)
        for k in range(len(glb.accessors)):
            np.testing.assert_array_equal(accessor_array(gltf, k), accessor_array(glb, k))
        # translation keyframes are the animation's positions (float32)
        sampler = gltf.animations[0].samplers[gltf.animations[0].channels[0].sampler]
        np.testing.assert_array_equal(accessor_array(gltf, sampler.output),
                                      anim.positions[0].numpy().astype(np.float32))


def test_camera_animations_get_a_camera_on_each_follower(tmp_path):
    """orientation="camera": each follower node carries a perspective camera, and its
    rotation keyframes turn the camera's -Z onto the path's tangent (checked with scipy's
    quaternion rotation, x, y, z, w order)."""
    from scipy.spatial.transform import Rotation

    anim = animation_3d(orientation="camera")
    gltf = load(save_gltf(anim, tmp_path / "cam.gltf", yfov=0.7))
    followers = [n for n in gltf.nodes if n.name.startswith("curve ")]
    assert len(gltf.cameras) == len(followers) == 3
    for b, node in enumerate(followers):
        camera = gltf.cameras[node.camera]
        assert camera.type == "perspective" and camera.name == f"camera {b}"
        assert camera.perspective.yfov == pytest.approx(0.7) and camera.perspective.znear > 0
    channels = {(c.target.node, c.target.path): c.sampler
                for c in gltf.animations[0].channels}
    node = gltf.nodes.index(followers[1])
    q = accessor_array(gltf, gltf.animations[0].samplers[channels[node, "rotation"]].output)
    forward = Rotation.from_quat(q.astype(np.float64)).apply([0.0, 0.0, -1.0])
    np.testing.assert_allclose(forward, anim.tangents[1].numpy(), atol=1e-6)
    # a frame animation has no camera
    plain = load(save_gltf(animation_3d(), tmp_path / "plain.glb"))
    assert not plain.cameras and all(n.camera is None for n in plain.nodes)
