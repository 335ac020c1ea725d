"""Eased motion: start and stop smoothly, covering a distance in a given duration."""

from __future__ import annotations

import math

import torch

from ..._validation import check_choice
from .base import DurationProfile

Tensor = torch.Tensor

__all__ = ["EASE_ENDS", "EASINGS", "Ease"]

EASINGS = ("smoothstep", "cubic", "sine")
EASE_ENDS = ("in-out", "in", "out")


def _in_out(kind: str, x: Tensor) -> tuple[Tensor, Tensor]:
    """In-out easing ``e(x)`` on ``[0, 1]`` and its derivative ``e'(x)``."""
    if kind == "smoothstep":
        return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
    if kind == "cubic":
        low = x < 0.5
        y = 1.0 - x
        return (torch.where(low, 4.0 * x**3, 1.0 - 4.0 * y**3),
                torch.where(low, 12.0 * x * x, 12.0 * y * y))
    return 0.5 * (1.0 - torch.cos(math.pi * x)), 0.5 * math.pi * torch.sin(math.pi * x)


def easing(kind: str, ease: str, x: Tensor) -> tuple[Tensor, Tensor]:
    """Easing ``e(x)`` on ``[0, 1]`` (``e(0) = 0``, ``e(1) = 1``) and its derivative.

    Args:
        kind: one of ``EASINGS``.
        ease: one of ``EASE_ENDS``.
        x: points in ``[0, 1]``, any shape.
    """
    if ease == "in-out":
        return _in_out(kind, x)
    if kind == "sine":                     # exact zeros at the ends: no 1 - cos cancellation
        h = 0.5 * math.pi
        if ease == "in":
            return 1.0 - torch.cos(h * x), h * torch.sin(h * x)
        return torch.sin(h * x), h * torch.cos(h * x)
    y = x if ease == "in" else 1.0 - x
    if kind == "cubic":                    # e_in = x³
        e, de = y**3, 3.0 * y * y
    else:                                  # smoothstep: e_in = 2·e(x/2) = x²(3 - x)/2
        e, de = 0.5 * y * y * (3.0 - y), 1.5 * y * (2.0 - y)
    return (e, de) if ease == "in" else (1.0 - e, de)


class Ease(DurationProfile):
    """Eased motion over ``duration``: ``s(τ) = length · e(τ / T)``.

    The in-out easings ``e`` are smoothstep ``3x² - 2x³``, cubic (``4x³`` then
    ``1 - 4(1-x)³``) and sine ``(1 - cos πx)/2``. ``ease="in"`` uses the first half of the
    curve rescaled, ``e_in(x) = 2e(x/2)`` (accelerate from rest, arrive at full speed), and
    ``"out"`` the second half, ``e_out(x) = 2e((1+x)/2) - 1``; for cubic and sine these are
    the usual ``x³``, ``1 - (1-x)³``, ``1 - cos(πx/2)``, ``sin(πx/2)``.

    Args:
        duration: ``T > 0``, a number or ``(*batch,)`` tensor (the buffer ``T``).
        length: distance to cover; ``None`` to bind the curve length later.
        kind: ``"smoothstep"``, ``"cubic"`` or ``"sine"``.
        ease: ``"in-out"``, ``"in"`` or ``"out"``.

    Raises:
        TypeError: non-floating tensors, a non-string ``kind``/``ease``.
        ValueError: NaN/Inf values, ``duration <= 0``, ``length < 0``, an unknown ``kind``
            or ``ease``.

    Shape:
        - ``duration``, ``length``: ``(*batch,)`` or numbers.
    """

    def __init__(self, duration, length=None, *, kind: str = "smoothstep",
                 ease: str = "in-out") -> None:
        kind = check_choice("kind", kind, EASINGS)
        ease = check_choice("ease", ease, EASE_ENDS)
        super().__init__(duration, length)
        self.kind, self.ease = kind, ease

    def _unit(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return easing(self.kind, self.ease, x)

    def extra_repr(self) -> str:
        return f"kind={self.kind!r}, ease={self.ease!r}, {super().extra_repr()}"
