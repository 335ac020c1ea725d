"""Half-precision curves: stored as given, computed in float32, answered in their own dtype.

float16 and bfloat16 resolve a curve parameter ``t`` near 1 only to ``2^-11`` and ``2^-8``:
far too coarse for the arc-length machinery (tables, quadrature, Newton, ODE), whose
tolerances are relative errors of ``1e-6`` and below, and some kernels of the evaluation
(``linalg.vander``) have no half versions. So a half curve keeps its parameters in their
dtype, but every evaluation and every arc-length computation runs on its ``Float32View``:
the same curve with each half tensor cast to float32 for the call (differentiably, so
gradients reach the half parameters), whose results are rounded to the curve's dtype once,
at the end.

Inside ``torch.autocast`` the internal computations run with autocast disabled, so a
matrix product of the float32 machinery is not silently done in bfloat16.

This module holds the dtype and autocast rules; the float32 view itself, and the helpers the
two seams call ([`Curve`][torcharc.Curve]'s evaluation, and the arc-length entry points
``arc_length``, ``invert``, ``sample_constant_speed``, ``ArcLengthCurve`` and the losses),
are in ``torcharc.curves.float32``.
"""

from __future__ import annotations

import contextlib

import torch

Tensor = torch.Tensor

#: The dtypes computed in float32 and answered in their own precision.
HALF_DTYPES = (torch.float16, torch.bfloat16)

#: The dtype half curves are computed in.
COMPUTE_DTYPE = torch.float32


def is_half(dtype: torch.dtype) -> bool:
    return dtype in HALF_DTYPES


def compute_dtype(dtype: torch.dtype) -> torch.dtype:
    """The dtype a curve of ``dtype`` is computed in: float32 for half dtypes, else itself."""
    return COMPUTE_DTYPE if dtype in HALF_DTYPES else dtype


def autocast_enabled(device: torch.device) -> bool:
    """Whether ``torch.autocast`` is active for ``device``'s type."""
    try:
        return torch.is_autocast_enabled(device.type)
    except TypeError:                                   # torch < 2.4: no device argument
        if device.type == "cpu":
            return torch.is_autocast_cpu_enabled()
        return device.type == "cuda" and torch.is_autocast_enabled()


def guarded(curve) -> bool:
    """Whether evaluating ``curve`` needs this module: a half dtype, or autocast active."""
    return curve.dtype in HALF_DTYPES or autocast_enabled(curve.device)


def no_autocast(device: torch.device):
    """A context with autocast disabled for ``device``'s type (a no-op when it is off)."""
    if autocast_enabled(device):
        return torch.autocast(device.type, enabled=False)
    return contextlib.nullcontext()


def cast(value, dtype: torch.dtype):
    """Floating tensors in ``value`` (a tensor, tuple, NamedTuple or list) cast to ``dtype``."""
    if isinstance(value, Tensor):
        return value.to(dtype) if value.dtype.is_floating_point else value
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        return type(value)(*(cast(v, dtype) for v in value))
    if isinstance(value, (list, tuple)):
        return type(value)(cast(v, dtype) for v in value)
    return value
