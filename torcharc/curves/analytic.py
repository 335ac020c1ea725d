"""Analytic curves with closed-form length: circular arcs and helices.

They are the independent references of the test suite (their lengths are known exactly)
and handy primitives for camera paths.
"""

from __future__ import annotations

import functools
import math

import torch

from .._validation import as_float_tensor, broadcast_batch, broadcast_shapes, check_finite
from .base import Curve

Tensor = torch.Tensor


def _param(name: str, value, dtype=None) -> Tensor:
    out = as_float_tensor(name, value, dtype=dtype)
    check_finite(name, out)
    return out


class _AnalyticCurve(Curve):
    def _init_params(self, learnable: bool, **params) -> None:
        dtype = next((v.dtype for v in params.values() if isinstance(v, Tensor)
                      and v.dtype.is_floating_point), None)
        tensors = {k: _param(k, v, dtype) for k, v in params.items()}
        dtype = functools.reduce(torch.promote_types, [v.dtype for v in tensors.values()])
        self._names = list(tensors)
        for name, value in tensors.items():
            value = value.to(dtype)
            if learnable:
                self.register_parameter(name, torch.nn.Parameter(value))
            else:
                self.register_buffer(name, value)

    def _tensors(self) -> list[Tensor]:
        return [getattr(self, n) for n in self._names]

    @property
    def dtype(self) -> torch.dtype:
        return self._tensors()[0].dtype

    @property
    def device(self) -> torch.device:
        return self._tensors()[0].device


class Arc(_AnalyticCurve):
    """A circular arc in the plane, ``P(t) = c + r (cos θ(t), sin θ(t))``, ``θ = θ0 + t·sweep``.

    Its length is ``r·|sweep|`` exactly ([`exact_length`][torcharc.Arc.exact_length]).
    ``sweep = ±2π`` gives a full, closed circle (see [`Circle`][torcharc.Circle]).

    Args:
        radius: ``(*batch,)`` or a number, ``> 0``... or ``0`` for a degenerate point.
        center: ``(*batch, 2)``; default the origin.
        start_angle: ``θ0`` in radians, ``(*batch,)`` or a number.
        sweep: swept angle in radians (negative runs clockwise).
        learnable: store the parameters as ``nn.Parameter`` (else buffers).
    """

    def __init__(self, radius=1.0, center=(0.0, 0.0), start_angle=0.0, sweep=math.pi, *,
                 learnable: bool = False) -> None:
        super().__init__()
        self._init_params(learnable, radius=radius, center=center, start_angle=start_angle,
                          sweep=sweep)
        if self.center.ndim < 1 or self.center.shape[-1] != 2:
            raise ValueError(f"center must have shape (*batch, 2), got {tuple(self.center.shape)}")
        if bool((self.radius < 0).any()):
            raise ValueError("radius must be >= 0")
        self._batch = broadcast_batch("radius", self.radius.shape, "center",
                                      self.center.shape[:-1])
        self._batch = broadcast_batch("the arc", self._batch, "start_angle/sweep",
                                      broadcast_shapes(self.start_angle.shape,
                                                             self.sweep.shape))

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size(self._batch)

    @property
    def dim(self) -> int:
        return 2

    @property
    def closed(self) -> bool:
        return bool(torch.all(torch.isclose(self.sweep.abs(),
                                            torch.tensor(2 * math.pi, dtype=self.dtype,
                                                         device=self.device))))

    def exact_length(self) -> Tensor:
        """Closed-form length ``r·|sweep|``, shape ``(*batch,)``."""
        return (self.radius * self.sweep.abs()).expand(self.batch_shape)

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        r = self.radius[..., None]
        w = self.sweep[..., None]
        theta = self.start_angle[..., None] + t * w
        # Every derivative has the full batch shape, whichever parameter carries the batch.
        theta = theta.expand(*broadcast_batch("the curve", self.batch_shape, "t", t.shape[:-1]),
                             t.shape[-1])
        c, s = torch.cos(theta), torch.sin(theta)
        # d^k/dt^k (cos θ, sin θ) = w^k (cos(θ + kπ/2), sin(θ + kπ/2)): cycle through 4 forms.
        forms = [(c, s), (-s, c), (-c, -s), (s, -c)]
        out = []
        for k in range(order + 1):
            fx, fy = forms[k % 4]
            val = torch.stack([fx, fy], dim=-1) * (r * w**k)[..., None]
            if k == 0:
                val = val + self.center[..., None, :]
            out.append(val)
        return out


class Circle(Arc):
    """A full circle of radius ``r`` about ``center``, closed, length ``2πr``."""

    def __init__(self, radius=1.0, center=(0.0, 0.0), start_angle=0.0, *,
                 learnable: bool = False) -> None:
        super().__init__(radius, center, start_angle, 2 * math.pi, learnable=learnable)

    @property
    def closed(self) -> bool:
        return True


class Helix(_AnalyticCurve):
    """A circular helix ``P(t) = (r cos θ, r sin θ, h·t)`` with ``θ = 2π·turns·t``.

    ``pitch`` is the rise per turn, so the total rise is ``h = pitch·turns`` and the length
    is ``turns·sqrt((2πr)² + pitch²)`` ([`exact_length`][torcharc.Helix.exact_length]); curvature
    ``r / (r² + c²)`` and torsion ``c / (r² + c²)`` with ``c = pitch / 2π`` are constant.

    Args:
        radius, pitch, turns: numbers or ``(*batch,)`` tensors.
        learnable: store the parameters as ``nn.Parameter`` (else buffers).
    """

    def __init__(self, radius=1.0, pitch=1.0, turns=2.0, *, learnable: bool = False) -> None:
        super().__init__()
        self._init_params(learnable, radius=radius, pitch=pitch, turns=turns)
        self._batch = broadcast_shapes(self.radius.shape, self.pitch.shape,
                                             self.turns.shape)

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size(self._batch)

    @property
    def dim(self) -> int:
        return 3

    def exact_length(self) -> Tensor:
        """Closed-form length, shape ``(*batch,)``."""
        return (self.turns * torch.sqrt((2 * math.pi * self.radius) ** 2 + self.pitch**2)
                ).expand(self.batch_shape)

    def curvature_torsion(self) -> tuple[Tensor, Tensor]:
        """Closed-form (constant) curvature and torsion, each ``(*batch,)``."""
        c = self.pitch / (2 * math.pi)
        den = self.radius**2 + c**2
        return (self.radius / den).expand(self.batch_shape), (c / den).expand(self.batch_shape)

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        r = self.radius[..., None]
        w = (2 * math.pi * self.turns)[..., None]
        h = (self.pitch * self.turns)[..., None]
        theta = t * w
        theta = theta.expand(*broadcast_batch("the curve", self.batch_shape, "t", t.shape[:-1]),
                             t.shape[-1])
        c, s = torch.cos(theta), torch.sin(theta)
        forms = [(c, s), (-s, c), (-c, -s), (s, -c)]
        out = []
        for k in range(order + 1):
            fx, fy = forms[k % 4]
            rw = r * w**k
            if k == 0:
                z = h * t
            elif k == 1:
                z = h
            else:
                z = torch.zeros_like(theta)
            x, y = torch.broadcast_tensors(rw * fx, rw * fy)
            out.append(torch.stack([x, y, z.expand_as(x)], dim=-1))
        return out
