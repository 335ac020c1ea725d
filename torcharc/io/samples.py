"""Samples of curves (points, ``t`` and ``s``) in and out: schema ``torcharc.samples`` in
``.npz``/JSON, and CSV with one row per sample."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import TextIO

import numpy as np
import torch

from .._validation import check_offsets
from ..entry import arc_length
from .schema import (
    DTYPES,
    SCHEMA_VERSION,
    dtype_name,
    file_format,
    read_document,
    to_numpy,
    write_document,
)

Tensor = torch.Tensor

__all__ = ["SAMPLES_SCHEMA", "load_samples", "sample_distances", "save_samples",
           "write_samples_csv"]

SAMPLES_SCHEMA = "torcharc.samples"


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
        TypeError: ``offsets`` is not an integer tensor.
        ValueError: shapes that do not match, offsets that do not rise from 0 to ``Σ n_b``.
    """
    if offsets is not None:
        # Packed rows must match their offsets (a mismatch failed inside torch's split).
        total = points.shape[0] if points.ndim == 2 else -1
        agree = "packed points (Σ n_b, D), t and s (Σ n_b,) must agree with offsets"
        if total < 0 or tuple(t.shape) != (total,) or (s is not None and tuple(s.shape) !=
                                                        (total,)):
            raise ValueError(f"{agree} (B + 1,), got {tuple(points.shape)}, {tuple(t.shape)}, "
                             f"{None if s is None else tuple(s.shape)}")
        try:
            offsets = check_offsets("offsets", offsets, total)
        except ValueError as err:
            raise ValueError(f"{agree}: {err}") from None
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
        columns = [to_numpy(tt)[:, None]] + ([to_numpy(ss)[:, None]] if ss is not None else [])
        values = np.concatenate(columns + [to_numpy(p)], axis=-1).astype(np.float64).tolist()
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
    fmt = file_format(path, format, ("npz", "json", "csv"))
    _check_samples(points, t, s)
    if fmt == "csv":
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="", encoding="utf-8") as fh:
            write_samples_csv(fh, points, t, s)
        return path
    arrays = {"points": to_numpy(points), "t": to_numpy(t)}
    if s is not None:
        arrays["s"] = to_numpy(s)
    header = {"schema": SAMPLES_SCHEMA, "version": SCHEMA_VERSION,
              "dtype": dtype_name(points.dtype), "batch_shape": list(points.shape[:-2]),
              "count": points.shape[-2], "dim": points.shape[-1], "fields": list(arrays),
              "metadata": dict(metadata or {})}
    write_document(path, fmt, header, arrays)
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
    fmt = file_format(path, format, ("npz", "json"))
    header, arrays = read_document(path, fmt, SAMPLES_SCHEMA)
    dtype = DTYPES.get(header.get("dtype"), torch.float64)
    if "points" not in arrays or "t" not in arrays:
        raise ValueError(f"{path}: missing 'points' or 't'")
    out = {k: torch.as_tensor(np.asarray(v), dtype=dtype) for k, v in arrays.items()}
    out["metadata"] = dict(header.get("metadata") or {})
    return out


def sample_distances(curve, t: Tensor, offsets: Tensor | None = None) -> Tensor:
    """Distances ``s(t)`` of samples along ``curve`` by quadrature, for samples packed with
    ``offsets`` too (a count per curve, as
    [`PackedSamples`][torcharc.PackedSamples] holds them).

    Args:
        curve: the sampled [`Curve`][torcharc.Curve], ``B`` curves when packed.
        t: parameters of the samples.
        offsets: ``(B + 1,)`` row offsets of packed samples, or ``None``.

    Returns:
        ``s``, shaped as ``t``.

    Shape:
        - ``t``: ``(*batch, n)``, or packed ``(Σ n_b,)`` with ``offsets``.
        - returns: as ``t``.
    """
    if offsets is None:
        return arc_length(curve, t)
    counts = offsets.diff()
    rows = torch.repeat_interleave(torch.arange(len(counts), device=t.device),
                                   counts.to(t.device))
    index = torch.arange(len(t), device=t.device) - offsets.to(t.device)[:-1][rows]
    padded = t.new_ones(len(counts), int(counts.max()))     # t = 1: a valid filler
    padded[rows, index] = t
    return arc_length(curve, padded)[rows, index]
