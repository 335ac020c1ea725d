"""Control points of curves from files: ``.npy``, ``.npz``, ``.csv`` and ``.json``, as the
command line reads them."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from ..curves import BezierSpline, BSpline, CatmullRom, Curve, Polyline
from ..curves.bezier import Bezier

__all__ = ["CURVE_FAMILIES", "POINTS_OPTIONS", "PointsOption", "curve_from_points",
           "load_control_points"]

# The curve families a file of control points may name (its "curve"; the command line's
# --curve), by name.
CURVE_FAMILIES: dict[str, type[Curve]] = {"catmull-rom": CatmullRom, "polyline": Polyline,
                                          "bezier": Bezier, "bezier-spline": BezierSpline,
                                          "bspline": BSpline}


class PointsOption(NamedTuple):
    """An option a JSON file of control points may carry next to its ``"points"``."""

    what: str                                   # the JSON type it must have, in words
    valid: Callable[[object], bool]             # whether a JSON value is of that type
    families: tuple[str, ...]                   # the curve families it applies to


# The options of a JSON file of control points (the command line's flags of the same
# names), each with its JSON type and the families it applies to.
POINTS_OPTIONS: dict[str, PointsOption] = {
    "curve": PointsOption("a string", lambda v: isinstance(v, str), tuple(CURVE_FAMILIES)),
    "alpha": PointsOption("a number", lambda v: type(v) in (int, float) and math.isfinite(v),
                          ("catmull-rom",)),
    "closed": PointsOption("true or false", lambda v: type(v) is bool,
                           ("catmull-rom", "polyline", "bspline")),
    "degree": PointsOption("an integer", lambda v: type(v) is int, ("bezier-spline", "bspline")),
}


def _either(names) -> str:
    names = list(names)
    return " or ".join([", ".join(names[:-1])] * (len(names) > 1) + [names[-1]])


def curve_from_points(points, family: str = "catmull-rom", *,
                      dtype: torch.dtype = torch.float64, **options) -> Curve:
    """The curve of the family named ``family`` (a key of ``CURVE_FAMILIES``) on
    ``points``, as [`load_control_points`][torcharc.io.load_control_points] returns them.

    Args:
        points: an array ``(n, D)`` or ``(B, n, D)``, or a list of ``(n_b, D)`` arrays (a
            ragged batch).
        family: ``"catmull-rom"``, ``"polyline"``, ``"bezier"``, ``"bezier-spline"`` or
            ``"bspline"``.
        dtype: of the curve.
        **options: ``alpha``, ``closed`` or ``degree``, each where ``POINTS_OPTIONS`` says
            it applies.

    Returns:
        the curve (a ragged batch for a list of points).

    Raises:
        TypeError: an option of the wrong type (from the family).
        ValueError: an unknown family or option, an option that does not apply to the
            family, or points the family cannot take; the message starts with the name
            of the option when one is to blame.

    Shape:
        - ``points``: ``(n, D)``, ``(B, n, D)`` or ``B`` arrays ``(n_b, D)``.
    """
    if family not in CURVE_FAMILIES:
        raise ValueError(f"curve must be one of {list(CURVE_FAMILIES)}, got {family!r}")
    for key in options:
        if key not in POINTS_OPTIONS or key == "curve":
            raise ValueError(f"{key} is not an option of control points; the options are "
                             f"{sorted(set(POINTS_OPTIONS) - {'curve'})}")
        if family not in POINTS_OPTIONS[key].families:
            raise ValueError(f"{key} applies only to {_either(POINTS_OPTIONS[key].families)} "
                             f"curves, not {family}")
    cls = CURVE_FAMILIES[family]
    if isinstance(points, list):                               # curves of different sizes
        return cls.ragged([torch.as_tensor(p, dtype=dtype) for p in points], **options)
    return cls(torch.as_tensor(points, dtype=dtype), **options)


# The extensions load_control_points reads.
POINTS_EXTENSIONS = (".npy", ".npz", ".csv", ".json")


def _npz_points(path: Path):
    with np.load(path, allow_pickle=False) as archive:
        names = archive.files
        if "points" in names:
            points = archive["points"]
        elif len(names) == 1:
            points = archive[names[0]]
        else:
            raise ValueError(f"{path}: expected an array named 'points' (or a single array), "
                             f"got {sorted(names)}")
        offsets = archive["offsets"] if "offsets" in names else None
    if offsets is None:
        return points
    if offsets.dtype.kind not in "iu" or offsets.ndim != 1 or len(offsets) < 2 or (
            points.ndim != 2) or offsets[0] != 0 or offsets[-1] != len(points) or (
            np.diff(offsets) < 0).any():
        raise ValueError(f"{path}: packed points (Σ n_b, D) need integer offsets (B + 1,) "
                         f"rising from 0 to Σ n_b, got points {points.shape} and offsets "
                         f"{offsets.tolist()[:8]}")
    return [points[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]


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
        for key, option in POINTS_OPTIONS.items():
            if key in doc and not option.valid(doc[key]):
                raise ValueError(f'{path}: "{key}" must be {option.what}, got '
                                 f'{json.dumps(doc[key])}')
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
    """Control points of one curve or a batch from a ``.npy``, ``.npz``, ``.csv`` or
    ``.json`` file.

    - ``.npy``: a real array ``(n, D)`` or ``(B, n, D)``.
    - ``.npz``: an array named ``points``, ``(n, D)`` or ``(B, n, D)``, or packed
      ``(Σ n_b, D)`` with an integer array ``offsets`` ``(B + 1,)`` for curves of different
      sizes (curve ``b`` owns rows ``offsets[b]:offsets[b + 1]``); other arrays are ignored,
      so a samples file of [`save_samples`][torcharc.io.save_samples] reads as its points.
      A file holding one array of another name reads as that array.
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
            ``.npz``, ``.csv`` or ``.json`` file differ in size: a ragged batch).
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
    if ext not in POINTS_EXTENSIONS:
        raise ValueError(f"{path}: unknown extension {ext!r}; use .npy, .npz, .csv or .json")
    try:
        if path.stat().st_size == 0:
            raise ValueError(f"{path}: the file is empty")
        if ext == ".npy":
            data = np.load(path, allow_pickle=False)
        elif ext == ".npz":
            data = _npz_points(path)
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
