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
)
from torcharc.io import (
    ANIMATION_SCHEMA,
    SCHEMA_VERSION,
    load_animation,
    load_samples,
    save_animation,
    save_samples,
)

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


def test_csv_writer_is_what_save_samples_writes(tmp_path):
    import io

    from torcharc.io import write_samples_csv

    points = torch.randn(2, 3, 4, 5, dtype=torch.float32)            # batch (2, 3), D = 5
    t = torch.rand(2, 3, 4, dtype=torch.float32)
    stream = io.StringIO(newline="")
    write_samples_csv(stream, points, t)
    path = save_samples(tmp_path / "p.csv", points, t)
    assert path.read_bytes().decode() == stream.getvalue()
    rows = list(csv.reader(io.StringIO(stream.getvalue())))
    assert rows[0] == ["curve", "index", "t", "x0", "x1", "x2", "x3", "x4"]
    assert len(rows) == 1 + 6 * 4
    assert rows[-1][:2] == ["5", "3"]
    assert float(rows[-1][-1]) == float(points[1, 2, 3, 4])          # exact round trip
    with pytest.raises(ValueError, match="must agree"):
        write_samples_csv(stream, points, t[..., :2])


# ---------------------------------------------------------------------------- control points
def test_load_control_points_formats(tmp_path):
    from torcharc.io import load_control_points

    pts = np.arange(12.0).reshape(2, 3, 2)
    np.save(tmp_path / "p.npy", pts.astype(np.int32))
    (tmp_path / "p.csv").write_text("Curve,x,y\n7,0,1\n7,2,3\n7,4,5\n3,6,7\n3,8,9\n3,10,11\n")
    (tmp_path / "p.json").write_text(json.dumps({"points": pts.tolist(), "curve": "polyline",
                                                 "closed": False, "alpha": 1, "degree": 2}))
    for ext in ("npy", "csv", "json"):
        data, options = load_control_points(tmp_path / f"p.{ext}")
        assert data.dtype == np.float64
        np.testing.assert_array_equal(data, pts)
    assert options == {"curve": "polyline", "closed": False, "alpha": 1, "degree": 2}


@pytest.mark.parametrize("name, content, error, match", [
    ("missing.npy", None, FileNotFoundError, "missing.npy: no such file"),
    ("e.json", "", ValueError, "e.json: the file is empty"),
    ("h.csv", "x,y\n1,2,3\n", ValueError, r"line 2 has 3 columns, expected 2 \(one per name"),
    ("i.csv", "curve,x\nnan,1\nnan,2\n", ValueError, "curve ids must be integers, got nan"),
    ("c.json", '{"points": [[0, 0], [1, 1]], "closed": 0}', ValueError,
     '"closed" must be true or false, got 0'),
    ("k.json", '{"pts": [[0, 0], [1, 1]]}', ValueError,
     r"unknown keys \['pts'\]; the valid keys are \['alpha', 'closed', 'curve', 'degree', "
     r"'points'\]"),
    ("n.json", '[[0, 0], [1, null]]', ValueError, "nested lists of numbers"),
    ("big.json", '[[0, 0], [1, 1e999]]', ValueError, "1 values are NaN or infinite"),
    ("x.txt", "0,0\n", ValueError, r"unknown extension '\.txt'"),
])
def test_load_control_points_errors_name_the_file(tmp_path, name, content, error, match):
    from torcharc.io import load_control_points

    if content is not None:
        (tmp_path / name).write_text(content)
    with pytest.raises(error, match=match) as info:
        load_control_points(tmp_path / name)
    assert str(info.value).startswith(f"{tmp_path / name}: ")


def test_load_control_points_rejects_a_folder(tmp_path):
    from torcharc.io import load_control_points

    (tmp_path / "d.npy").mkdir()
    with pytest.raises(IsADirectoryError, match="d.npy: is a directory"):
        load_control_points(tmp_path / "d.npy")


# ---------------------------------------------------------------------------- staged outputs
def _tree(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_staged_outputs_rename_all_at_the_end(tmp_path, animation):
    from torcharc.io import staged_outputs

    (tmp_path / "b.npz").write_text("old")
    with staged_outputs(tmp_path / "new" / "a.json", tmp_path / "b.npz") as (a, b):
        assert a.parent == tmp_path / "new" and a.suffix == ".json" and a.exists()
        save_animation(animation, a)
        save_animation(animation, b)
        assert not (tmp_path / "new" / "a.json").exists()
        assert (tmp_path / "b.npz").read_text() == "old"        # untouched until the end
    assert _tree(tmp_path) == ["b.npz", "new", "new/a.json"]
    assert torch.equal(load_animation(tmp_path / "b.npz").positions, animation.positions)


def test_staged_outputs_leave_nothing_when_the_block_fails(tmp_path):
    from torcharc.io import staged_outputs

    (tmp_path / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError, match="boom"), \
            staged_outputs(tmp_path / "x" / "y" / "a.npz", tmp_path / "keep.txt") as paths:
        for p in paths:
            p.write_text("partial")
        raise RuntimeError("boom")
    assert _tree(tmp_path) == ["keep.txt"] and (tmp_path / "keep.txt").read_text() == "old"


def test_staged_outputs_fail_before_the_work(tmp_path):
    from torcharc.io import staged_outputs

    (tmp_path / "file").write_text("")
    (tmp_path / "folder").mkdir()
    ran = []
    with pytest.raises(NotADirectoryError, match="file is not a folder"):
        with staged_outputs(tmp_path / "ok.npz", tmp_path / "file" / "a.gif"):
            ran.append(1)
    with pytest.raises(IsADirectoryError, match="folder: is a directory"):
        with staged_outputs(tmp_path / "ok.npz", tmp_path / "folder"):
            ran.append(1)
    assert not ran and _tree(tmp_path) == ["file", "folder"]
