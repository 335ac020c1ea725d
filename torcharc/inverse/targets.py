"""Targets of an inversion: from what the caller gave to distances in ``[0, L]``."""

from __future__ import annotations

import torch

Tensor = torch.Tensor


def distances(x: Tensor, L: Tensor, normalized: bool, loop: bool) -> Tensor:
    """Absolute distances in ``[0, L]`` from targets ``x`` ``(*batch, N)``.

    ``x`` are fractions ``u = s/L`` when ``normalized``; ``loop`` (a closed curve with
    ``wrap=True``) takes them modulo ``L``, otherwise they are clamped. ``L``: ``(*batch, 1)``.
    """
    target = x * L if normalized else x
    if loop:
        target = torch.remainder(target, L)
    return torch.minimum(target.clamp_min(0.0), L)


def zero_length(t: Tensor, x: Tensor, L: Tensor, normalized: bool) -> Tensor:
    """A curve of length 0 is one point: return ``t = u`` (``t = 0`` for absolute ``s``)."""
    positive = L > 0
    if bool(positive.all()):
        return t
    u = x.clamp(0.0, 1.0) if normalized else torch.zeros_like(x)
    return torch.where(positive, t, u)
