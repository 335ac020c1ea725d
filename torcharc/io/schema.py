"""torcharc's versioned ``.npz``/JSON documents, and the animation schema written in them.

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

import json
import os
from pathlib import Path

import numpy as np
import torch

from .._validation import check_choice
from ..motion.animation import Animation
from ..motion.keyed import Markers

Tensor = torch.Tensor

__all__ = ["ANIMATION_SCHEMA", "SCHEMA_VERSION", "load_animation", "save_animation"]

ANIMATION_SCHEMA = "torcharc.animation"
SCHEMA_VERSION = 1

_REQUIRED = ("tau", "t", "s", "s_unwrapped", "speed", "positions", "tangents", "length")
_OPTIONAL = ("normals", "binormals", "orientations")
# The dtypes a header may name; the document helpers below are shared with samples.py.
DTYPES = {"float32": torch.float32, "float64": torch.float64, "float16": torch.float16,
          "bfloat16": torch.bfloat16}


def file_format(path: Path, format: str | None, allowed: tuple[str, ...]) -> str:
    """``format``, or the one ``path``'s extension names; either must be in ``allowed``."""
    if format is None:
        format = path.suffix.lower().lstrip(".")
        if format not in allowed:
            raise ValueError(f"cannot tell the format of {str(path)!r} from its extension; "
                             f"use one of {['.' + a for a in allowed]} or pass format=")
    return check_choice("format", format, allowed)


def to_numpy(x: Tensor) -> np.ndarray:
    """``x`` detached on the CPU as a NumPy array (half precision widened to float32)."""
    x = x.detach().cpu()
    if x.dtype in (torch.bfloat16, torch.float16):
        x = x.float()
    return x.numpy()


def dtype_name(dtype: torch.dtype) -> str:
    """``torch.float64`` -> ``"float64"``, as headers name dtypes."""
    return str(dtype).removeprefix("torch.")


def _markers_header(markers: Markers | None) -> dict | None:
    if markers is None:
        return None
    return {"distances": to_numpy(markers.distances).tolist(), "names": markers.names,
            "period": None if markers.period is None else to_numpy(markers.period).tolist()}


def write_document(path: Path, fmt: str, header: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``header`` and ``arrays`` as a torcharc ``.npz`` or JSON document."""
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
    fmt = file_format(path, format, ("npz", "json"))
    arrays = {name: to_numpy(getattr(animation, name)) for name in _REQUIRED}
    arrays.update({name: to_numpy(getattr(animation, name)) for name in _OPTIONAL
                   if getattr(animation, name) is not None})
    header = {
        "schema": ANIMATION_SCHEMA, "version": SCHEMA_VERSION,
        "dtype": dtype_name(animation.positions.dtype),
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
    write_document(path, fmt, header, arrays)
    return path


def read_document(path: Path, fmt: str, schema: str) -> tuple[dict, dict[str, np.ndarray]]:
    """Header and arrays of a torcharc document of ``schema``; every problem is a
    ``ValueError`` naming the file (``FileNotFoundError`` when there is none)."""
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
    fmt = file_format(path, format, ("npz", "json"))
    header, arrays = read_document(path, fmt, ANIMATION_SCHEMA)
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    dtype = DTYPES.get(header.get("dtype"), torch.float64)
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
