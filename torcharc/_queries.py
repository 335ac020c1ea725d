"""Validation of per-call query tensors (``t``, ``s``, ``u``) against a curve's batch."""

from __future__ import annotations

import torch

from ._validation import as_float_tensor, broadcast_shapes, check_device, reject_vmap

Tensor = torch.Tensor


def check_curve(curve, name: str = "curve") -> None:
    """The one curve check: ``curve`` (the argument ``name``) is a torcharc Curve whose
    tensors are not under ``torch.func.vmap``, else TypeError."""
    from .curves.base import Curve

    if not isinstance(curve, Curve):
        raise TypeError(f"{name} must be a torcharc Curve, got {type(curve).__name__}")
    for name, tensor in (*curve.named_parameters(), *curve.named_buffers()):
        reject_vmap(f"the curve's {name}", tensor)


def queries(name: str, value, curve) -> tuple[Tensor, bool, bool]:
    """Return ``(x, shared, scalar)``: ``x`` of shape ``(N,)`` (shared) or ``(*batch, N)``.

    A scalar becomes ``(1,)`` with ``scalar=True`` (callers squeeze the result); a batched
    query must have exactly the curve's batch shape (or broadcast to it).
    """
    x = as_float_tensor(name, value, dtype=curve.dtype)
    check_device(name, x, curve.device)
    scalar = x.ndim == 0
    if scalar:
        x = x.reshape(1)
    if x.ndim == 1:
        return x, True, scalar
    batch = tuple(curve.batch_shape)
    try:
        out = broadcast_shapes(x.shape[:-1], batch)
    except RuntimeError:
        out = None
    if out != torch.Size(batch):
        raise ValueError(f"{name} must have shape (N,) or (*batch, N) with batch {batch} (the "
                         f"curve's batch shape), got shape {tuple(x.shape)}")
    return x.expand(*batch, x.shape[-1]), False, scalar


def expand_shared(x: Tensor, curve) -> Tensor:
    return x.expand(*curve.batch_shape, x.shape[-1])


def is_empty(curve, x: Tensor) -> bool:
    return x.shape[-1] == 0 or any(d == 0 for d in curve.batch_shape)
