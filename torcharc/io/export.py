"""Export of animations and samples to ``.npz`` and JSON, with a versioned schema.

Both formats hold the same thing: a **header** (what the arrays mean) and named **arrays**.

- ``.npz``: one NumPy array per field, plus ``header``, a 0-d string array holding the
  header as JSON (readable with ``np.load(path)`` and ``json.loads(str(f["header"]))``,
  no pickling).
- ``.json``: ``{"schema": ..., "version": ..., <header fields>, "data": {name: nested
  lists}}``.

The schema ``torcharc.animation`` version 1 (see the docs page "Motion and animation" for
the full table) has the header fields ``schema``, ``version``, ``dtype``, ``batch_shape``,
``num_frames``, ``dim``, ``fps``, ``mode``, ``closed``, ``frame``, ``orientation``,
``quaternion_order`` (``"xyzw"``), ``fields`` (names of the arrays present), ``markers``
and ``metadata``, and the arrays ``tau (F)``, ``t``, ``s``, ``s_unwrapped``, ``speed``
``(*batch, F)``, ``positions``, ``tangents`` ``(*batch, F, D)``, optional ``normals``,
``binormals`` ``(*batch, F, D)`` and ``orientations`` ``(*batch, F, 4)``, and ``length``
``(*batch)``. A reader accepts every version up to its own and rejects newer files.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

import numpy as np
import torch

from .._validation import check_choice
from ..motion.animation import Animation
from ..motion.keyed import Markers

Tensor = torch.Tensor

__all__ = [
    "ANIMATION_SCHEMA",
    "POINTS_OPTIONS",
    "SAMPLES_SCHEMA",
    "SCHEMA_VERSION",
    "load_animation",
    "load_control_points",
    "load_samples",
    "save_animation",
    "save_samples",
    "staged_outputs",
    "write_samples_csv",
]

ANIMATION_SCHEMA = "torcharc.animation"
SAMPLES_SCHEMA = "torcharc.samples"
SCHEMA_VERSION = 1

_REQUIRED = ("tau", "t", "s", "s_unwrapped", "speed", "positions", "tangents", "length")
_OPTIONAL = ("normals", "binormals", "orientations")
_DTYPES = {"float32": torch.float32, "float64": torch.float64, "float16": torch.float16,
           "bfloat16": torch.bfloat16}


def _format(path: Path, format: str | None, allowed: tuple[str, ...]) -> str:
    if format is None:
        format = path.suffix.lower().lstrip(".")
        if format not in allowed:
            raise ValueError(f"cannot tell the format of {str(path)!r} from its extension; "
                             f"use one of {['.' + a for a in allowed]} or pass format=")
    return check_choice("format", format, allowed)


def _numpy(x: Tensor) -> np.ndarray:
    x = x.detach().cpu()
    if x.dtype in (torch.bfloat16, torch.float16):
        x = x.float()
    return x.numpy()


def _dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).removeprefix("torch.")


def _markers_header(markers: Markers | None) -> dict | None:
    if markers is None:
        return None
    return {"distances": _numpy(markers.distances).tolist(), "names": markers.names,
            "period": None if markers.period is None else _numpy(markers.period).tolist()}


def _write(path: Path, fmt: str, header: dict, arrays: dict[str, np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "npz":
        with open(path, "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(header)), **arrays)
    else:
        doc = {**header, "data": {k: v.tolist() for k, v in arrays.items()}}
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(doc, fh)


def save_animation(animation: Animation, path: str | os.PathLike, *,
                   format: str | None = None) -> Path:
    """Write an [`Animation`][torcharc.Animation] to ``.npz`` or ``.json`` (schema
    ``torcharc.animation``).

    Args:
        animation: the frames, e.g. from [`torcharc.animate`][torcharc.animate].
        path: output file; parent folders are created.
        format: ``"npz"`` or ``"json"`` (default: from the extension).

    Returns:
        the path written.

    Raises:
        TypeError: ``animation`` is not an [`Animation`][torcharc.Animation].
        ValueError: an unknown format or extension, metadata that is not JSON-serialisable.
    """
    if not isinstance(animation, Animation):
        raise TypeError(f"animation must be an Animation, got {type(animation).__name__}")
    path = Path(path)
    fmt = _format(path, format, ("npz", "json"))
    arrays = {name: _numpy(getattr(animation, name)) for name in _REQUIRED}
    arrays.update({name: _numpy(getattr(animation, name)) for name in _OPTIONAL
                   if getattr(animation, name) is not None})
    header = {
        "schema": ANIMATION_SCHEMA, "version": SCHEMA_VERSION,
        "dtype": _dtype_name(animation.positions.dtype),
        "batch_shape": list(animation.batch_shape), "num_frames": animation.num_frames,
        "dim": animation.dim, "fps": animation.fps, "mode": animation.mode,
        "closed": bool(animation.closed), "frame": animation.frame,
        "orientation": animation.orientation, "quaternion_order": "xyzw",
        "fields": list(arrays), "markers": _markers_header(animation.markers),
        "metadata": animation.metadata,
    }
    try:
        json.dumps(header)
    except TypeError as err:
        raise ValueError(f"animation metadata must be JSON-serialisable: {err}") from err
    _write(path, fmt, header, arrays)
    return path


def _read(path: Path, fmt: str, schema: str) -> tuple[dict, dict[str, np.ndarray]]:
    """Read header and arrays; every problem is a ``ValueError`` naming the file."""
    name = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"{name}: no such file")
    try:
        if fmt == "npz":
            with np.load(path, allow_pickle=False) as data:
                if "header" not in data.files:
                    raise ValueError("no 'header' entry (not written by torcharc?)")
                header = json.loads(str(data["header"]))
                arrays = {k: data[k] for k in data.files if k != "header"}
        else:
            with open(path, encoding="utf-8") as fh:
                doc = json.load(fh)
            if not isinstance(doc, dict) or not isinstance(doc.get("data"), dict):
                raise ValueError("expected a JSON object with a 'data' object")
            header = {k: v for k, v in doc.items() if k != "data"}
            arrays = {k: np.asarray(v, dtype=np.float64) for k, v in doc["data"].items()}
    except (OSError, ValueError, TypeError, KeyError) as err:
        raise ValueError(f"{name}: cannot read it as torcharc {fmt}: {err}") from err
    got = header.get("schema")
    if got != schema:
        raise ValueError(f"{name}: schema is {got!r}, expected {schema!r}")
    version = header.get("version")
    if not isinstance(version, int) or version < 1:
        raise ValueError(f"{name}: invalid schema version {version!r}")
    if version > SCHEMA_VERSION:
        raise ValueError(f"{name}: schema version {version} is newer than this torcharc "
                         f"reads ({SCHEMA_VERSION}); upgrade torcharc")
    return header, arrays


def load_animation(path: str | os.PathLike, *, format: str | None = None) -> Animation:
    """Read an animation written by [`save_animation`][torcharc.io.save_animation] (any
    schema version up to 1).

    Arrays come back as tensors of the dtype recorded in the header.

    Args:
        path: a ``.npz`` or ``.json`` file.
        format: ``"npz"`` or ``"json"`` (default: from the extension).

    Returns:
        the [`Animation`][torcharc.Animation] (with its markers and metadata).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a torcharc animation, a newer schema version, missing arrays or
            arrays whose shapes disagree with the header; the message names the file.
    """
    path = Path(path)
    fmt = _format(path, format, ("npz", "json"))
    header, arrays = _read(path, fmt, ANIMATION_SCHEMA)
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    dtype = _DTYPES.get(header.get("dtype"), torch.float64)
    try:
        batch = tuple(header["batch_shape"])
        frames, dim = int(header["num_frames"]), int(header["dim"])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: header lacks batch_shape/num_frames/dim: {err}") from err
    expected = {"tau": (frames,), "t": (*batch, frames), "s": (*batch, frames),
                "s_unwrapped": (*batch, frames), "speed": (*batch, frames),
                "positions": (*batch, frames, dim), "tangents": (*batch, frames, dim),
                "normals": (*batch, frames, dim), "binormals": (*batch, frames, dim),
                "orientations": (*batch, frames, 4), "length": batch}
    tensors = {}
    for key, shape in expected.items():
        if key not in arrays:
            tensors[key] = None
            continue
        if tuple(arrays[key].shape) != shape:
            raise ValueError(f"{path}: array {key!r} has shape {tuple(arrays[key].shape)}, "
                             f"expected {shape} from the header")
        tensors[key] = torch.as_tensor(np.asarray(arrays[key]), dtype=dtype)
    mk = header.get("markers")
    markers = None
    if mk:
        markers = Markers(torch.as_tensor(mk["distances"], dtype=dtype), mk.get("names"),
                          period=None if mk.get("period") is None
                          else torch.as_tensor(mk["period"], dtype=dtype))
    return Animation(
        **tensors, fps=float(header.get("fps", 30.0)), mode=header.get("mode", "once"),
        closed=bool(header.get("closed", False)), frame=header.get("frame", "rmf"),
        orientation=header.get("orientation", "frame"), markers=markers,
        metadata=dict(header.get("metadata") or {}),
    )


# ---------------------------------------------------------------------------- samples
def _axis_names(dim: int) -> list[str]:
    return list("xyz"[:dim]) if dim <= 3 else [f"x{i}" for i in range(dim)]


def _check_samples(points: Tensor, t: Tensor, s: Tensor | None) -> None:
    if points.ndim < 2 or tuple(t.shape) != tuple(points.shape[:-1]) or (
            s is not None and tuple(s.shape) != tuple(t.shape)):
        raise ValueError(f"points (*batch, n, D), t and s (*batch, n) must agree, got "
                         f"{tuple(points.shape)}, {tuple(t.shape)}, "
                         f"{None if s is None else tuple(s.shape)}")


def write_samples_csv(file: TextIO, points: Tensor, t: Tensor, s: Tensor | None = None, *,
                      offsets: Tensor | None = None) -> None:
    """Write samples as CSV to an open text stream: what [`save_samples`][torcharc.io.save_samples]
    writes to a ``.csv`` file.

    One header row, then one row per sample with the columns ``curve`` (flat batch index),
    ``index``, ``t``, ``s`` (if given) and ``x, y, z`` (``x0, x1, ...`` beyond three
    dimensions); numbers are written as Python's ``repr``, which reads back exactly.

    Args:
        file: a text stream, e.g. ``sys.stdout`` or a file opened with ``newline=""``.
        points: ``(*batch, n, D)``, or packed ``(Σ n_b, D)`` with ``offsets``.
        t: ``(*batch, n)`` (packed: ``(Σ n_b,)``).
        s: optional distances, shaped as ``t``.
        offsets: ``(B + 1,)`` for packed samples of curves with different counts (as
            [`PackedSamples`][torcharc.PackedSamples] holds them).

    Raises:
        ValueError: shapes that do not match.
    """
    if offsets is not None:
        # Packed rows must match their offsets (a mismatch failed inside torch's split).
        total = points.shape[0] if points.ndim == 2 else -1
        if (total < 0 or tuple(t.shape) != (total,) or (s is not None and tuple(s.shape) !=
                                                          (total,)) or offsets.ndim != 1
                or len(offsets) < 2 or int(offsets[0]) != 0 or int(offsets[-1]) != total
                or bool((offsets.diff() < 0).any())):
            raise ValueError(f"packed points (Σ n_b, D), t and s (Σ n_b,) must agree with "
                             f"offsets rising from 0 to Σ n_b, got {tuple(points.shape)}, "
                             f"{tuple(t.shape)}, {None if s is None else tuple(s.shape)} and "
                             f"offsets {offsets.tolist()[:8]}")
        counts = offsets.diff().tolist()
        rows = [(p, tt, None if s is None else ss) for p, tt, ss in zip(
            points.split(counts), t.split(counts),
            s.split(counts) if s is not None else [None] * len(counts), strict=True)]
    else:
        _check_samples(points, t, s)
        b, n, dim = math.prod(points.shape[:-2]), points.shape[-2], points.shape[-1]
        rows = list(zip(points.reshape(b, n, dim), t.reshape(b, n),
                        s.reshape(b, n) if s is not None else [None] * b, strict=True))
    names = ["curve", "index", "t"] + (["s"] if s is not None else [])
    writer = csv.writer(file)
    writer.writerow(names + _axis_names(points.shape[-1]))
    for c, (p, tt, ss) in enumerate(rows):
        columns = [_numpy(tt)[:, None]] + ([_numpy(ss)[:, None]] if ss is not None else [])
        values = np.concatenate(columns + [_numpy(p)], axis=-1).astype(np.float64).tolist()
        writer.writerows([c, i, *map(repr, row)] for i, row in enumerate(values))


def save_samples(path: str | os.PathLike, points: Tensor, t: Tensor, s: Tensor | None = None,
                 *, format: str | None = None, metadata: dict | None = None) -> Path:
    """Write samples of curves (e.g. constant-speed points) to ``.npz``, ``.json`` or ``.csv``.

    ``.npz``/``.json`` follow the schema ``torcharc.samples`` version 1 (header fields
    ``schema``, ``version``, ``dtype``, ``batch_shape``, ``count``, ``dim``, ``metadata``;
    arrays ``points (*batch, n, D)``, ``t (*batch, n)`` and optionally ``s``). ``.csv`` has
    one row per sample with the columns ``curve`` (flat batch index), ``index``, ``t``,
    ``s`` (if given) and ``x, y, z`` (``x0, x1, ...`` beyond three dimensions).

    Args:
        path: output file; parent folders are created.
        points: ``(*batch, n, D)``.
        t: ``(*batch, n)``.
        s: optional ``(*batch, n)`` distances.
        format: ``"npz"``, ``"json"`` or ``"csv"`` (default: from the extension).
        metadata: JSON-serialisable dict (npz/json only).

    Returns:
        the path written.

    Raises:
        ValueError: an unknown format or extension, shapes that do not match.
    """
    path = Path(path)
    fmt = _format(path, format, ("npz", "json", "csv"))
    _check_samples(points, t, s)
    if fmt == "csv":
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="", encoding="utf-8") as fh:
            write_samples_csv(fh, points, t, s)
        return path
    arrays = {"points": _numpy(points), "t": _numpy(t)}
    if s is not None:
        arrays["s"] = _numpy(s)
    header = {"schema": SAMPLES_SCHEMA, "version": SCHEMA_VERSION,
              "dtype": _dtype_name(points.dtype), "batch_shape": list(points.shape[:-2]),
              "count": points.shape[-2], "dim": points.shape[-1], "fields": list(arrays),
              "metadata": dict(metadata or {})}
    _write(path, fmt, header, arrays)
    return path


def load_samples(path: str | os.PathLike, *, format: str | None = None) -> dict[str, Tensor]:
    """Read samples written by [`save_samples`][torcharc.io.save_samples] (npz or json).

    Returns:
        dict with ``points``, ``t`` and (if saved) ``s`` tensors, plus ``metadata``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a torcharc samples file, or a newer schema version.
    """
    path = Path(path)
    fmt = _format(path, format, ("npz", "json"))
    header, arrays = _read(path, fmt, SAMPLES_SCHEMA)
    dtype = _DTYPES.get(header.get("dtype"), torch.float64)
    if "points" not in arrays or "t" not in arrays:
        raise ValueError(f"{path}: missing 'points' or 't'")
    out = {k: torch.as_tensor(np.asarray(v), dtype=dtype) for k, v in arrays.items()}
    out["metadata"] = dict(header.get("metadata") or {})
    return out


# ---------------------------------------------------------------------------- control points
# The options a JSON file of control points may carry next to its "points", with the JSON
# type each must have.
POINTS_OPTIONS = {"curve": ("a string", lambda v: isinstance(v, str)),
                  "alpha": ("a number", lambda v: type(v) in (int, float) and math.isfinite(v)),
                  "closed": ("true or false", lambda v: type(v) is bool),
                  "degree": ("an integer", lambda v: type(v) is int)}


def _csv_points(path: Path) -> np.ndarray:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [(i, r) for i, r in enumerate(csv.reader(fh), start=1) if any(map(str.strip, r))]
    if not rows:
        raise ValueError(f"{path}: the file holds no points")
    header = None
    try:
        [float(c) for c in rows[0][1]]
    except ValueError:
        header, rows = [c.strip().lower() for c in rows[0][1]], rows[1:]
    if not rows:
        raise ValueError(f"{path}: a header but no points")
    width = len(header or rows[0][1])
    for line, row in rows:
        if len(row) != width:
            raise ValueError(f"{path}: line {line} has {len(row)} columns, expected {width}"
                             + (" (one per name of the header)" if header else ""))
        try:
            [float(c) for c in row]
        except ValueError:
            raise ValueError(f"{path}: line {line} holds a value that is not a number: "
                             f"{row}") from None
    data = np.array([[float(c) for c in row] for _, row in rows])
    if not header or "curve" not in header:
        return data
    column = header.index("curve")
    ids = data[:, column]
    bad = ~(np.isfinite(ids) & (ids == np.round(ids)))
    if bad.any():
        raise ValueError(f"{path}: curve ids must be integers, got {ids[bad][0]:g} on line "
                         f"{rows[int(np.argmax(bad))][0]}")
    data = np.delete(data, column, axis=1)
    groups = [data[ids == k] for k in dict.fromkeys(ids.tolist())]
    # Curves of different sizes stay a list: a ragged batch.
    return np.stack(groups) if len({len(g) for g in groups}) == 1 else groups


def _json_points(path: Path) -> tuple[np.ndarray, dict]:
    with open(path, encoding="utf-8") as fh:
        doc = json.load(fh)
    options = {}
    if isinstance(doc, dict):
        valid = sorted({"points", *POINTS_OPTIONS})
        unknown = sorted(set(doc) - set(valid))
        if unknown or "points" not in doc:
            raise ValueError(f"{path}: {f'unknown keys {unknown}' if unknown else 'no points'}"
                             f"; the valid keys are {valid}")
        for key, (expected, ok) in POINTS_OPTIONS.items():
            if key in doc and not ok(doc[key]):
                raise ValueError(f'{path}: "{key}" must be {expected}, got {json.dumps(doc[key])}')
        options = {k: v for k, v in doc.items() if k != "points"}
        doc = doc["points"]
    if _is_ragged_list(doc):                   # curves of different sizes: a ragged batch
        return [_json_array(path, c) for c in doc], options
    return _json_array(path, doc), options


def _is_ragged_list(doc) -> bool:
    """A list of curves (lists of points) whose point counts differ."""
    return (isinstance(doc, list) and len(doc) > 1 and all(
        isinstance(c, list) and c and all(isinstance(p, list) for p in c) for c in doc)
        and len({len(c) for c in doc}) > 1)


def _json_array(path: Path, doc) -> np.ndarray:
    data = np.asarray(doc, dtype=object)
    if not all(type(x) in (int, float) for x in data.flat):
        raise ValueError(f"{path}: the points must be nested lists of numbers of equal lengths")
    return data.astype(np.float64)


def load_control_points(path: str | os.PathLike) -> tuple[np.ndarray, dict]:
    """Control points of one curve or a batch from a ``.npy``, ``.csv`` or ``.json`` file.

    - ``.npy``: a real array ``(n, D)`` or ``(B, n, D)``.
    - ``.csv``: one point per row, comma-separated numbers, an optional header row naming
      every column; a column named ``curve`` (integer ids) splits the rows into curves, in
      the order their ids first appear.
    - ``.json``: nested lists ``(n, D)`` or ``(B, n, D)`` of numbers (curves of different
      sizes: a list of ``(n_b, D)`` lists), or an object with
      ``"points"`` and the optional keys of ``POINTS_OPTIONS``
      (``"curve"``, ``"alpha"``, ``"closed"``, ``"degree"``), each of its JSON type.

    Args:
        path: the file.

    Returns:
        points: the points as float64 (a list of ``(n_b, D)`` arrays when the curves of a
            ``.csv`` or ``.json`` file differ in size: a ragged batch).
        options: the JSON object's options (empty for other files).

    Raises:
        FileNotFoundError: no such file.
        IsADirectoryError: ``path`` is a folder.
        ValueError: an empty or unreadable file, an unknown extension, values that are not
            finite real numbers, a wrong shape, unknown JSON keys or options of the wrong
            type; every message starts with the file's name.

    Shape:
        - returns: ``(n, D)`` or ``(B, n, D)`` with ``n >= 2`` and ``D >= 1``.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    ext, options = path.suffix.lower(), {}
    if ext not in (".npy", ".csv", ".json"):
        raise ValueError(f"{path}: unknown extension {ext!r}; use .npy, .csv or .json")
    try:
        if path.stat().st_size == 0:
            raise ValueError(f"{path}: the file is empty")
        if ext == ".npy":
            data = np.load(path, allow_pickle=False)
        elif ext == ".csv":
            data = _csv_points(path)
        else:
            data, options = _json_points(path)
    except (OSError, EOFError, ValueError, TypeError, OverflowError) as err:
        if str(err).startswith(f"{path}: "):
            raise
        raise ValueError(f"{path}: cannot read it: "
                         f"{getattr(err, 'strerror', None) or err}") from None
    if isinstance(data, list):
        return [_checked_points(path, c, ragged=True) for c in data], options
    return _checked_points(path, data), options


def _checked_points(path: Path, data: np.ndarray, ragged: bool = False) -> np.ndarray:
    if data.dtype.kind not in "iuf":
        raise ValueError(f"{path}: expected real numbers, got an array of {data.dtype}")
    data = data.astype(np.float64)
    dims = (2,) if ragged else (2, 3)
    if data.ndim not in dims or data.shape[-1] < 1 or data.shape[-2] < 2:
        what = "each curve's control points of shape (n, D)" if ragged else \
            "control points of shape (n, D) or (B, n, D)"
        raise ValueError(f"{path}: expected {what} with n >= 2 points, got shape {data.shape}")
    if not np.isfinite(data).all():
        raise ValueError(f"{path}: {int((~np.isfinite(data)).sum())} values are NaN or "
                         f"infinite")
    return data


# ---------------------------------------------------------------------------- outputs
@contextlib.contextmanager
def staged_outputs(*paths: str | os.PathLike) -> Iterator[list[Path]]:
    """Write several files all or nothing: temporary names beside ``paths``, renamed at the end.

    On entry each output's folder is created and an empty temporary file is made beside it
    (same folder and extension), so an unwritable path fails before any work. Write each
    output to its temporary path inside the block; leaving it normally renames every
    temporary file onto its output, while an error removes them and the folders made.

    Args:
        *paths: the outputs.

    Yields:
        the temporary paths, in the order of ``paths``.

    Raises:
        IsADirectoryError: an output is an existing folder.
        OSError: an output that cannot be written or renamed; the message starts with it.

    Example:
        >>> with staged_outputs("frames.npz", "preview.gif") as (frames, preview):
        ...     save_animation(anim, frames)
        ...     torcharc.plot.save_animation_gif(anim, preview)
    """
    pending: list[tuple[Path, Path]] = []
    made: list[Path] = []
    done = False
    try:
        for path in map(Path, paths):
            if path.is_dir():
                raise IsADirectoryError(f"{path}: is a directory")
            temp = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
            missing = [p for p in (path.parent, *path.parent.parents) if not p.exists()]
            base = next(p for p in (path.parent, *path.parent.parents) if p.exists())
            if not base.is_dir():
                raise NotADirectoryError(f"{path}: cannot write: {base} is not a folder")
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                made += missing
                open(temp, "x").close()
            except OSError as err:
                raise type(err)(f"{path}: cannot write: {err.strerror or err}") from None
            pending.append((temp, path))
        yield [temp for temp, _ in pending]
        while pending:
            temp, path = pending[0]
            try:
                os.replace(temp, path)
            except OSError as err:
                raise type(err)(f"{path}: cannot write: {err.strerror or err}") from None
            pending.pop(0)
        done = True
    finally:
        if not done:
            for temp, _ in pending:
                temp.unlink(missing_ok=True)
            for folder in made:
                with contextlib.suppress(OSError):
                    folder.rmdir()
