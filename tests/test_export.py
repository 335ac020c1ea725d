"""Export of animations and samples: exact round trips and a schema plain readers can use."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from torcharc import (
    ArcLengthTable,
    CatmullRom,
    Ease,
    Markers,
    animate,
    load_animation,
    load_samples,
    save_animation,
    save_samples,
)
from torcharc.motion import ANIMATION_SCHEMA, SCHEMA_VERSION

FIELDS = ("tau", "t", "s", "s_unwrapped", "speed", "positions", "tangents", "normals",
          "binormals", "orientations", "length")


@pytest.fixture(scope="module", params=[torch.float64, torch.float32], ids=["f64", "f32"])
def animation(request):
    gen = torch.Generator().manual_seed(0)
    curve = CatmullRom(torch.randn(2, 4, 3, generator=gen, dtype=request.param))
    markers = Markers(torch.tensor([1.0, 2.5], dtype=request.param), ["gate", "goal"])
    return animate(curve, Ease(1.0), fps=12, table=ArcLengthTable(curve, size=64),
                   markers=markers, metadata={"scene": "test", "seed": 0})


@pytest.mark.parametrize("ext", ["npz", "json"])
def test_round_trip_is_exact(animation, tmp_path, ext):
    path = save_animation(animation, tmp_path / f"sub/anim.{ext}")
    back = load_animation(path)
    for name in FIELDS:
        a, b = getattr(animation, name), getattr(back, name)
        assert b.dtype == a.dtype, name
        assert torch.equal(a, b), name
    assert (back.fps, back.mode, back.closed, back.frame, back.orientation) == (
        animation.fps, animation.mode, animation.closed, animation.frame, animation.orientation)
    assert back.metadata == {"scene": "test", "seed": 0}
    assert back.markers.names == ["gate", "goal"]
    assert torch.equal(back.markers.distances, animation.markers.distances)


def test_npz_readable_without_torcharc(animation, tmp_path):
    path = save_animation(animation, tmp_path / "anim.npz")
    with np.load(path, allow_pickle=False) as data:
        header = json.loads(str(data["header"]))
        assert header["schema"] == ANIMATION_SCHEMA and header["version"] == SCHEMA_VERSION
        assert header["quaternion_order"] == "xyzw"
        assert header["batch_shape"] == [2] and header["dim"] == 3
        assert data["positions"].shape == (2, header["num_frames"], 3)
        assert set(header["fields"]) == set(FIELDS)
        np.testing.assert_array_equal(data["orientations"],
                                      animation.orientations.numpy())


def test_json_layout(animation, tmp_path):
    path = save_animation(animation, tmp_path / "anim.json")
    doc = json.loads(path.read_text())
    assert doc["schema"] == ANIMATION_SCHEMA and doc["version"] == 1
    assert np.array_equal(np.array(doc["data"]["tau"]), animation.tau.numpy())
    assert doc["markers"]["names"] == ["gate", "goal"]


def test_rejects_newer_versions_and_other_files(animation, tmp_path):
    path = save_animation(animation, tmp_path / "anim.json")
    doc = json.loads(path.read_text())
    doc["version"] = SCHEMA_VERSION + 1
    newer = tmp_path / "newer.json"
    newer.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="newer than this torcharc reads"):
        load_animation(newer)
    doc["version"], doc["schema"] = 1, "someone.else"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="schema is 'someone.else'"):
        load_animation(other)
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ValueError, match="broken.json: cannot read it"):
        load_animation(broken)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_animation(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="cannot tell the format"):
        save_animation(animation, tmp_path / "anim.txt")
    del doc["data"]["positions"]
    doc["schema"] = ANIMATION_SCHEMA
    gap = tmp_path / "gap.json"
    gap.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"missing arrays \['positions'\]"):
        load_animation(gap)


def test_shape_mismatch_is_reported(animation, tmp_path):
    path = save_animation(animation, tmp_path / "anim.json")
    doc = json.loads(path.read_text())
    doc["num_frames"] = doc["num_frames"] + 1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="bad.json: array 'tau' has shape"):
        load_animation(bad)


def test_metadata_must_be_json(animation, tmp_path):
    animation = type(animation)(**{**animation.__dict__, "metadata": {"x": object()}})
    with pytest.raises(ValueError, match="JSON-serialisable"):
        save_animation(animation, tmp_path / "anim.json")
    with pytest.raises(TypeError, match="animation must be an Animation"):
        save_animation({"positions": 1}, tmp_path / "anim.json")


# ---------------------------------------------------------------------------- samples
def test_samples_round_trip_and_csv(tmp_path):
    points = torch.randn(2, 5, 3, dtype=torch.float64)
    t = torch.rand(2, 5, dtype=torch.float64)
    s = torch.rand(2, 5, dtype=torch.float64)
    for ext in ("npz", "json"):
        back = load_samples(save_samples(tmp_path / f"pts.{ext}", points, t, s,
                                         metadata={"n": 5}))
        assert torch.equal(back["points"], points) and torch.equal(back["t"], t)
        assert torch.equal(back["s"], s) and back["metadata"] == {"n": 5}
    path = save_samples(tmp_path / "pts.csv", points, t, s)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["curve", "index", "t", "s", "x", "y", "z"]
    assert len(rows) == 10
    row = rows[7]                                            # curve 1, sample 2
    assert (row["curve"], row["index"]) == ("1", "2")
    assert float(row["t"]) == float(t[1, 2]) and float(row["z"]) == float(points[1, 2, 2])
    with pytest.raises(ValueError, match="must agree"):
        save_samples(tmp_path / "x.npz", points, t[:, :3])
