"""Profiles keyed by time: speeds joined linearly, or distances joined monotonically."""

from __future__ import annotations

import abc

import torch

from ... import _interp1d as interp1d
from ..._validation import broadcast_shapes, check_choice
from .base import SpeedProfile, check_positive

Tensor = torch.Tensor

__all__ = ["Checkpoints", "PiecewiseLinearSpeed"]

CHECKPOINT_ENDS = ("pchip", "rest")


def _check_keys(times: Tensor, values: Tensor, names: tuple[str, str]) -> None:
    if times.ndim < 1 or values.ndim < 1:
        raise ValueError(f"{names[0]} and {names[1]} must have shape (*batch, K) or (K,), got "
                         f"{tuple(times.shape)} and {tuple(values.shape)}")
    if times.shape[-1] != values.shape[-1]:
        raise ValueError(f"{names[0]} and {names[1]} must have the same number of keys K, got "
                         f"shapes {tuple(times.shape)} and {tuple(values.shape)}")
    if times.shape[-1] < 2:
        raise ValueError(f"{names[0]} needs at least 2 keys, got shape {tuple(times.shape)}")
    try:
        broadcast_shapes(times.shape[:-1], values.shape[:-1])
    except RuntimeError as err:
        raise ValueError(f"batch shapes of {names[0]} {tuple(times.shape)} and {names[1]} "
                         f"{tuple(values.shape)} do not broadcast") from err
    if bool((torch.diff(times, dim=-1) <= 0).any()):
        raise ValueError(f"{names[0]} must be strictly increasing along the last dimension")
    if bool((times[..., 0] < 0).any()):
        raise ValueError(f"{names[0]} must start at a time >= 0")


class _Keyed(SpeedProfile):
    """Keys ``(times, values)`` with ``T`` the last time; nothing moves before the first."""

    times: Tensor

    @abc.abstractmethod
    def _keys(self) -> Tensor:
        """The values keyed by ``times``, ``(*batch, K)``."""

    @property
    def batch_shape(self) -> torch.Size:
        return broadcast_shapes(self.times.shape[:-1], self._keys().shape[:-1])

    @property
    def duration(self) -> Tensor:
        return self.times[..., -1].expand(self.batch_shape)

    def _before(self, tau: Tensor) -> Tensor:
        return tau < self.times[..., :1]


class PiecewiseLinearSpeed(_Keyed):
    """Speed keys ``(τ_k, v_k)`` joined linearly; distance is their exact integral.

    On ``[τ_k, τ_{k+1}]`` with ``h = τ_{k+1} - τ_k`` and ``x = τ - τ_k``:

        s(τ) = S_k + v_k·x + (v_{k+1} - v_k)·x² / (2h),   S_k = Σ_{j<k} h_j (v_j + v_{j+1}) / 2.

    Before ``τ_0`` the follower waits at ``s = 0``; ``T = τ_{K-1}``; the total distance is
    the area under the keys (clamped or wrapped onto the curve by the animation).

    Args:
        times: key times, strictly increasing, ``>= 0``, ``(K,)`` or ``(*batch, K)``.
        speeds: key speeds ``>= 0``, same ``K``.

    Raises:
        TypeError: non-floating tensors.
        ValueError: fewer than 2 keys, mismatched ``K``, non-increasing or negative times,
            negative speeds, NaN/Inf values.

    Shape:
        - ``times``, ``speeds``: ``(K,)`` or ``(*batch, K)``, batch shapes broadcast.
    """

    def __init__(self, times, speeds) -> None:
        super().__init__()
        self._register(times=("times", times), speeds=("speeds", speeds))
        _check_keys(self.times, self.speeds, ("times", "speeds"))
        check_positive("speeds", self.speeds, allow_zero=True)

    def _keys(self) -> Tensor:
        return self.speeds

    def _distance(self, tau: Tensor) -> Tensor:
        return interp1d.linear_integral(self.times, self.speeds[..., None], tau)[..., 0]

    def _speed(self, tau: Tensor) -> Tensor:
        v = interp1d.linear(self.times, self.speeds[..., None], tau)[..., 0]
        return torch.where(self._before(tau), torch.zeros_like(v), v)


class Checkpoints(_Keyed):
    """Reach distance ``s_k`` at time ``τ_k`` ("be at s = 40 at τ = 12"), monotonically.

    Between checkpoints ``s(τ)`` is the monotone piecewise-cubic Hermite interpolant
    (PCHIP: Fritsch-Carlson slopes, the same as SciPy's ``PchipInterpolator``), so the
    follower never moves backwards and never overshoots a checkpoint; the speed is
    continuous. ``ends="rest"`` sets the speed to 0 at the first and last checkpoint
    (start and stop at rest). Before ``τ_0`` the follower waits at ``s_0``; ``T = τ_{K-1}``.

    Args:
        times: strictly increasing times ``>= 0``, ``(K,)`` or ``(*batch, K)``.
        distances: non-decreasing distances ``>= 0``, same ``K``.
        ends: ``"pchip"`` (SciPy's one-sided end slopes) or ``"rest"``.

    Raises:
        TypeError: non-floating tensors.
        ValueError: fewer than 2 keys, mismatched ``K``, non-increasing times, decreasing or
            negative distances, NaN/Inf values, an unknown ``ends``.

    Shape:
        - ``times``, ``distances``: ``(K,)`` or ``(*batch, K)``, batch shapes broadcast.
    """

    def __init__(self, times, distances, *, ends: str = "pchip") -> None:
        super().__init__()
        self.ends = check_choice("ends", ends, CHECKPOINT_ENDS)
        self._register(times=("times", times), distances=("distances", distances))
        _check_keys(self.times, self.distances, ("times", "distances"))
        if bool((torch.diff(self.distances, dim=-1) < 0).any()):
            raise ValueError("distances must be non-decreasing (a follower cannot move back "
                             "along the path); use ping-pong playback to reverse")
        check_positive("distances", self.distances, allow_zero=True)

    def _keys(self) -> Tensor:
        return self.distances

    def _hermite(self, tau: Tensor, derivative: bool) -> Tensor:
        values = self.distances[..., None]
        slopes = interp1d.pchip_slopes(self.times, values, rest_ends=self.ends == "rest")
        return interp1d.hermite(self.times, values, slopes, tau, derivative=derivative)[..., 0]

    def _distance(self, tau: Tensor) -> Tensor:
        return self._hermite(tau, derivative=False)

    def _speed(self, tau: Tensor) -> Tensor:
        v = self._hermite(tau, derivative=True)
        return torch.where(self._before(tau), torch.zeros_like(v), v)

    def extra_repr(self) -> str:
        return f"ends={self.ends!r}, {super().extra_repr()}"
