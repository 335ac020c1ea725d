"""Trapezoidal speed: accelerate, cruise, decelerate, with two of acceleration, top speed and
duration given and the third fitted in closed form."""

from __future__ import annotations

from typing import NamedTuple

import torch

from .base import LengthProfile, check_positive

Tensor = torch.Tensor

__all__ = ["Trapezoid"]

# Rounding slack of the feasibility test a·T² >= 4L, in units of a²T²·eps: a duration fitted
# to the triangular profile (a·T² = 4L exactly in real numbers) must not be rejected.
_DISCRIMINANT_SLACK = 64


class _Fit(NamedTuple):
    acceleration: Tensor
    peak_speed: Tensor
    ramp_time: Tensor
    duration: Tensor
    length: Tensor


class Trapezoid(LengthProfile):
    """Trapezoidal speed: accelerate at ``a`` to ``v``, cruise, decelerate at ``a`` to rest.

    Give exactly two of ``a_max``, ``v_max`` and ``duration``; the third follows in closed
    form (per curve). With ramp time ``t_a = v/a`` the profile covers ``L = v·(T - t_a)``:

    - ``a_max, v_max`` (fit the time): ``T = L/v + v/a``; if ``L < v²/a`` the top speed is
      never reached and the profile is triangular with peak ``sqrt(a·L)``, ``T = 2·sqrt(L/a)``.
    - ``a_max, duration`` (fit the top speed): ``v = (aT - sqrt(a²T² - 4aL)) / 2``; needs
      ``a·T² >= 4L`` (equality is the triangular profile).
    - ``v_max, duration`` (fit the acceleration): ``t_a = T - L/v``, ``a = v/t_a``; needs
      ``L < v·T``. If ``L < v·T/2`` the cruise speed cannot be reached within ``T``: the
      profile is triangular with peak ``2L/T`` and ``a = 4L/T²``.

    Args:
        length: distance to cover; ``None`` to bind the curve length later.
        a_max, v_max, duration: positive numbers or ``(*batch,)`` tensors (two of them; the
            buffers ``a_max``, ``v_max``, ``T``, the third left ``None``).

    Raises:
        TypeError: non-floating tensors.
        ValueError: not exactly two of the three given, NaN/Inf or non-positive values,
            a duration too short for the distance at the given ``a_max`` or ``v_max``.

    Attributes (after the length is known):
        acceleration, peak_speed, ramp_time: ``(*batch,)`` tensors of the fitted profile.

    Shape:
        - parameters: ``(*batch,)`` or numbers; the fitted values: their broadcast.
    """

    def __init__(self, length=None, *, a_max=None, v_max=None, duration=None) -> None:
        super().__init__()
        given = [n for n, v in (("a_max", a_max), ("v_max", v_max), ("duration", duration))
                 if v is not None]
        if len(given) != 2:
            raise ValueError(f"Trapezoid needs exactly two of a_max, v_max, duration; got "
                             f"{given or 'none'}")
        self._register(a_max=("a_max", a_max), v_max=("v_max", v_max),
                       T=("duration", duration), length=("length", length))
        for name, value in (("a_max", self.a_max), ("v_max", self.v_max), ("duration", self.T)):
            if value is not None:
                check_positive(name, value)
        if self.length is not None:
            self._check_length()

    def _check_length(self) -> None:
        super()._check_length()
        L = self.length
        if self.v_max is None:                              # a_max, duration
            a, T = self.a_max, self.T
            disc = a * a * T * T - 4.0 * a * L
            tol = _DISCRIMINANT_SLACK * torch.finfo(disc.dtype).eps * (a * a * T * T)
            if bool((disc < -tol).any()):
                worst = (4.0 * L / (a * T * T)).max().item()
                raise ValueError(
                    f"duration is too short: covering length L at a_max needs "
                    f"a_max·duration² >= 4·L, but 4L/(a_max·T²) reaches {worst:.6g} > 1; "
                    f"lengthen duration or raise a_max"
                )
        elif self.a_max is None:                            # v_max, duration
            v, T = self.v_max, self.T
            if bool((L >= v * T).any()):
                worst = (L / (v * T)).max().item()
                raise ValueError(
                    f"duration is too short: length L needs L < v_max·duration to be covered "
                    f"with finite acceleration, but L/(v_max·T) reaches {worst:.6g}; "
                    f"lengthen duration or raise v_max"
                )

    def _fit(self) -> _Fit:
        """The fitted profile, each field broadcast to ``(*batch,)``."""
        L = self._require_length()
        if self.T is None:                                  # a_max, v_max: fit the time
            L, a, v = torch.broadcast_tensors(L, self.a_max, self.v_max)
            triangular = L < v * v / a
            peak = torch.where(triangular, torch.sqrt(a * L), v)
            ta = peak / a
            T = torch.where(triangular, 2.0 * ta, L / v + ta)
        elif self.v_max is None:                            # a_max, duration: fit the speed
            L, a, T = torch.broadcast_tensors(L, self.a_max, self.T)
            disc = a * a * T * T - 4.0 * a * L
            peak = 0.5 * (a * T - torch.sqrt(disc.clamp(min=0.0)))
            ta = peak / a
        else:                                               # v_max, duration: fit the accel.
            L, v, T = torch.broadcast_tensors(L, self.v_max, self.T)
            triangular = L < 0.5 * v * T
            peak = torch.where(triangular, 2.0 * L / T, v)
            ta = torch.where(triangular, 0.5 * T, T - L / v)
            safe_ta = torch.where(ta > 0, ta, torch.ones_like(ta))
            a = torch.where(ta > 0, peak / safe_ta, torch.zeros_like(ta))
        return _Fit(a, peak, ta, T, L)

    @property
    def acceleration(self) -> Tensor:
        """Fitted acceleration ``a``, ``(*batch,)``."""
        return self._fit().acceleration

    @property
    def peak_speed(self) -> Tensor:
        """Fitted top speed ``v`` (the cruise speed, or the triangle's peak), ``(*batch,)``."""
        return self._fit().peak_speed

    @property
    def ramp_time(self) -> Tensor:
        """Fitted time ``t_a`` of each ramp, ``(*batch,)``."""
        return self._fit().ramp_time

    @property
    def duration(self) -> Tensor:
        return self._fit().duration

    def _distance(self, tau: Tensor) -> Tensor:
        a, v, ta, T, L = (x[..., None] for x in self._fit())
        rise = 0.5 * a * tau * tau
        cruise = 0.5 * a * ta * ta + v * (tau - ta)
        fall = L - 0.5 * a * (T - tau) ** 2
        return torch.where(tau <= ta, rise, torch.where(tau >= T - ta, fall, cruise))

    def _speed(self, tau: Tensor) -> Tensor:
        a, v, ta, T, _ = (x[..., None] for x in self._fit())
        return torch.where(tau <= ta, a * tau,
                           torch.where(tau >= T - ta, a * (T - tau), v))
