"""Constant-speed profiles: a given speed, or the speed that fits a given duration."""

from __future__ import annotations

import torch

from .base import DurationProfile, LengthProfile, check_positive

Tensor = torch.Tensor

__all__ = ["ConstantSpeed", "FixedDuration"]


class ConstantSpeed(LengthProfile):
    """Constant speed ``v``: ``s(τ) = v·τ`` until ``length`` is covered at ``T = length / v``.

    Args:
        speed: ``v > 0``, a number or ``(*batch,)`` tensor (the buffer ``v``).
        length: distance to cover, ``(*batch,)``; ``None`` to bind the curve length later.

    Raises:
        TypeError: non-floating tensors.
        ValueError: NaN/Inf values, ``speed <= 0``, ``length < 0``.

    Shape:
        - ``speed``, ``length``: ``(*batch,)`` or numbers; ``T``: their broadcast.

    Example:
        >>> ConstantSpeed(2.0, length=10.0).distance(torch.tensor([1.0, 6.0]))
        tensor([ 2., 10.])
    """

    def __init__(self, speed, length=None) -> None:
        super().__init__()
        self._register(v=("speed", speed), length=("length", length))
        check_positive("speed", self.v)
        if self.length is not None:
            self._check_length()

    @property
    def duration(self) -> Tensor:
        return torch.broadcast_tensors(self._require_length() / self.v, self.v)[0]

    def _distance(self, tau: Tensor) -> Tensor:
        return self.v[..., None] * tau

    def _speed(self, tau: Tensor) -> Tensor:
        return self.v[..., None] * torch.ones_like(tau)


class FixedDuration(DurationProfile):
    """Constant speed chosen to cover ``length`` in ``duration``: ``s(τ) = length·τ / T``.

    Args:
        duration: ``T > 0``, a number or ``(*batch,)`` tensor (the buffer ``T``).
        length: distance to cover; ``None`` to bind the curve length later.

    Raises:
        TypeError: non-floating tensors.
        ValueError: NaN/Inf values, ``duration <= 0``, ``length < 0``.

    Shape:
        - ``duration``, ``length``: ``(*batch,)`` or numbers.
    """

    def __init__(self, duration, length=None) -> None:
        super().__init__(duration, length)

    def _unit(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return x, torch.ones_like(x)
