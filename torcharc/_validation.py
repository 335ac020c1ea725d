"""Input checks shared by every public entry point.

Checks that look at *values* (NaN, ordering) run once, at construction; per-call checks
only look at shapes, dtypes and devices, which costs no device synchronisation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

Tensor = torch.Tensor


def as_float_tensor(
    name: str,
    value,
    *,
    dtype: torch.dtype | None = None,
    device: torch.device | str | None = None,
) -> Tensor:
    """Return ``value`` as a real floating tensor, or raise ``TypeError`` naming ``name``.

    Tensors and NumPy arrays must already hold floating data (an integer array is almost
    always a mistake, e.g. pixel coordinates that will lose their fraction under division);
    Python numbers and nested sequences become the default floating dtype.
    """
    if isinstance(value, Tensor):
        reject_vmap(name, value)
        if not value.dtype.is_floating_point:
            raise TypeError(
                f"{name} must be a floating-point tensor, got dtype {value.dtype}; "
                f"convert it with {name}.to(torch.float32) or .double()"
            )
        if value.dtype.itemsize < 2:
            raise TypeError(
                f"{name} has dtype {value.dtype}, which torcharc does not compute with; use "
                f"float16, bfloat16 (computed in float32), float32 or float64"
            )
        out = value
    elif isinstance(value, np.ndarray):
        if not np.issubdtype(value.dtype, np.floating):
            raise TypeError(
                f"{name} must hold floating-point numbers, got a NumPy array of dtype "
                f"{value.dtype}; use {name}.astype(np.float64)"
            )
        out = torch.from_numpy(np.ascontiguousarray(value))
    elif isinstance(value, (int, float, Sequence)) and not isinstance(value, (str, bytes)):
        try:
            out = torch.as_tensor(value, dtype=dtype or torch.get_default_dtype())
        except (TypeError, ValueError, RuntimeError) as err:
            raise TypeError(f"{name} could not be converted to a tensor: {err}") from err
    else:
        raise TypeError(
            f"{name} must be a torch.Tensor, NumPy array or nested sequence of numbers, "
            f"got {type(value).__name__}"
        )
    if dtype is not None or device is not None:
        out = out.to(dtype=dtype or out.dtype, device=device or out.device)
    return out


def reject_vmap(name: str, value) -> None:
    """Raise a clear ``TypeError`` for a tensor inside ``torch.func.vmap``.

    Curves and arc-length methods choose pieces, table sizes and solver steps from the data
    of every curve, which vmap cannot trace; batch dimensions do the same job natively.
    """
    if isinstance(value, Tensor) and torch._C._functorch.is_batchedtensor(value):
        raise TypeError(
            f"{name} is being transformed by torch.func.vmap, which torcharc does not support "
            f"(its arc-length methods make data-dependent choices per curve). Use batch "
            f"dimensions instead: control data of shape (*batch, n, D) is a batch of curves, "
            f"and every torcharc function works on all of them at once."
        )


def check_finite(name: str, value: Tensor) -> None:
    """Raise ``ValueError`` if ``value`` holds NaN or infinity (a construction-time check).

    Skipped while ``torch.compile`` traces: the check reads a result back from the device,
    which would split the compiled graph (the eager call checks).
    """
    if torch.compiler.is_compiling():
        return
    if value.numel() and not bool(torch.isfinite(value).all()):
        bad = (~torch.isfinite(value)).sum().item()
        raise ValueError(f"{name} must be finite, but {bad} entries are NaN or infinite")


def control_points(name: str, value, *, min_points: int, what: str = "") -> Tensor:
    """Validate control data of shape ``(*batch, n, D)`` with ``n >= min_points``."""
    points = as_float_tensor(name, value)
    if points.ndim < 2:
        raise ValueError(
            f"{name} must have shape (*batch, n, D), got shape {tuple(points.shape)}; "
            f"a single 2D point set of n points is a tensor of shape (n, 2)"
        )
    if points.shape[-1] < 1:
        raise ValueError(f"{name} must have at least one coordinate (D >= 1), got shape "
                         f"{tuple(points.shape)}")
    n = points.shape[-2]
    if n < min_points:
        reason = f" {what}" if what else ""
        raise ValueError(
            f"{name} needs at least {min_points} points along dimension -2{reason}, "
            f"got shape {tuple(points.shape)} (n = {n})"
        )
    check_finite(name, points)
    return points


def broadcast_shapes(*shapes) -> torch.Size:
    """``torch.broadcast_shapes`` of shapes (sequences of ints), in plain Python.

    torch's own imports its symbolic-shape module at its first call (0.4–0.5 s, a third of
    a first font-sized call and most of a first one-curve call) and then costs some 17 µs
    a call, a tenth of which this takes; under ``torch.compile`` (symbolic sizes) torch's
    own is used. Raises ``RuntimeError`` as torch's does.
    """
    if torch.compiler.is_compiling():
        return torch.broadcast_shapes(*shapes)
    ndim = max((len(s) for s in shapes), default=0)
    out = [1] * ndim
    for shape in shapes:
        for i, size in enumerate(shape, ndim - len(shape)):
            if size != 1:
                if out[i] == 1:
                    out[i] = size
                elif out[i] != size:
                    raise RuntimeError(f"shapes {[tuple(s) for s in shapes]} do not broadcast "
                                       f"(dimension {i - ndim}: {out[i]} and {size})")
    return torch.Size(out)


def broadcast_batch(name_a: str, shape_a, name_b: str, shape_b) -> torch.Size:
    """Broadcast two batch shapes, or raise ``ValueError`` naming both."""
    try:
        return broadcast_shapes(tuple(shape_a), tuple(shape_b))
    except RuntimeError as err:
        raise ValueError(
            f"batch shapes do not broadcast: {name_a} has batch shape {tuple(shape_a)} and "
            f"{name_b} has batch shape {tuple(shape_b)}"
        ) from err


def check_device(name: str, value: Tensor, device: torch.device) -> None:
    if value.device != device:
        raise ValueError(
            f"{name} is on {value.device} but the curve is on {device}; move it with "
            f"{name}.to({str(device)!r})"
        )


def check_choice(name: str, value: str, choices: Sequence[str]) -> str:
    """Raise ``ValueError`` listing the valid choices if ``value`` is not one of them."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, one of {list(choices)}, got "
                        f"{type(value).__name__}")
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; valid choices are {list(choices)}")
    return value


def check_positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_bool(name: str, value) -> bool:
    """``value`` if it is a bool, else TypeError naming ``name``."""
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__}")
    return value


def check_offsets(name: str, offsets, rows: int) -> Tensor:
    """``offsets`` of ``B >= 1`` packed curves: an integer tensor ``(B + 1,)`` rising from 0
    to ``rows``, the number of packed rows; returned as int64.

    Raises:
        TypeError: ``offsets`` is not an integer tensor.
        ValueError: a shape other than ``(B + 1,)`` with ``B >= 1``, or values that do not
            rise from 0 to ``rows``.
    """
    if not isinstance(offsets, Tensor) or offsets.dtype not in (torch.int32, torch.int64):
        kind = offsets.dtype if isinstance(offsets, Tensor) else type(offsets).__name__
        raise TypeError(f"{name} must be an integer tensor (B + 1,), got {kind}")
    offsets = offsets.to(torch.int64)
    if offsets.ndim != 1 or offsets.shape[0] < 2:
        raise ValueError(f"{name} must have shape (B + 1,) with B >= 1, got "
                         f"{tuple(offsets.shape)}")
    if int(offsets[0]) != 0 or int(offsets[-1]) != rows or bool((offsets.diff() < 0).any()):
        raise ValueError(f"{name} must rise from 0 to the number of rows {rows}, got "
                         f"{offsets.tolist()[:8]}{'...' if len(offsets) > 8 else ''}")
    return offsets
