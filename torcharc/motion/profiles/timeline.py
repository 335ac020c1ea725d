"""Playback of a profile: frames at an fps, loop modes, and distances wrapped onto a curve."""

from __future__ import annotations

import math

import torch

from ..._validation import check_choice, check_positive_int
from .base import SpeedProfile, prepare

Tensor = torch.Tensor

__all__ = ["LOOP_MODES", "Timeline", "wrap_distance"]

LOOP_MODES = ("once", "loop", "ping-pong")

# A period that is a whole number of frames up to rounding (T·fps = 60.000000000001) gets
# no extra frame.
_FRAME_ROUNDING = 1e-9


def wrap_distance(s: Tensor, length: Tensor, closed: bool) -> Tensor:
    """Distances mapped onto a curve of length ``L``: modulo ``L`` if closed, else clamped.

    Args:
        s: distances, ``(*batch, N)``.
        length: curve lengths ``L``, ``(*batch,)``.
        closed: whether the curve is a closed loop.

    Returns:
        ``(*batch, N)``: closed, ``s mod L`` taken in ``(0, L]`` for ``s > 0`` (so a
            follower that stops after whole laps reads ``L``, not 0; ``L = 0`` gives 0); open,
            ``clamp(s, 0, L)``.
    """
    length = length[..., None]
    if closed:
        positive = length > 0
        safe = torch.where(positive, length, torch.ones_like(length))
        r = torch.remainder(s, safe)
        r = torch.where((r == 0) & (s > 0), safe.expand_as(r), r)
        return torch.where(positive, r, torch.zeros_like(s))
    return torch.minimum(s.clamp(min=0.0), length)


class Timeline:
    """A playback clock around a profile: frames at ``fps`` and a loop mode.

    - ``"once"``: play ``[0, T]`` and hold the end.
    - ``"loop"``: restart at ``τ mod T`` (period ``T``);
      [`unwrapped_distance`][torcharc.Timeline.unwrapped_distance] keeps counting laps,
      ``k·s(T) + s(τ mod T)``, for marker crossings.
    - ``"ping-pong"``: forward then backward, period ``2T``; the speed changes sign.

    Args:
        profile: the [`SpeedProfile`][torcharc.SpeedProfile] to play.
        mode: one of ``"once"``, ``"loop"``, ``"ping-pong"``.
        fps: frames per second, ``> 0``.

    Raises:
        TypeError: ``profile`` not a [`SpeedProfile`][torcharc.SpeedProfile], a non-string mode,
            non-real fps.
        ValueError: an unknown mode, ``fps <= 0``.

    Shape:
        - ``tau``: ``(N,)`` or ``(*batch, N)``; outputs ``(*batch, N)``.
    """

    def __init__(self, profile: SpeedProfile, *, mode: str = "once", fps: float = 30.0) -> None:
        if not isinstance(profile, SpeedProfile):
            raise TypeError(f"profile must be a SpeedProfile, got {type(profile).__name__}")
        self.profile = profile
        self.mode = check_choice("mode", mode, LOOP_MODES)
        if isinstance(fps, bool) or not isinstance(fps, (int, float)):
            raise TypeError(f"fps must be a real number, got {type(fps).__name__}")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a finite number > 0, got {fps}")
        self.fps = float(fps)

    @property
    def period(self) -> Tensor:
        """Length of one playback cycle, ``(*batch,)``: ``T`` (once, loop) or ``2T``."""
        T = self.profile.duration
        return 2.0 * T if self.mode == "ping-pong" else T

    def frame_count(self) -> int:
        """Frames in one cycle of the longest curve: ``once`` includes both ends
        (``ceil(T·fps) + 1``); ``loop`` and ``ping-pong`` leave out the frame that repeats
        the first (``ceil(period·fps)``)."""
        period = self.period
        longest = float(period.detach().max()) if period.numel() else 0.0
        frames = math.ceil(longest * self.fps - _FRAME_ROUNDING)
        return frames + 1 if self.mode == "once" else max(frames, 1)

    def frame_times(self, num_frames: int | None = None) -> Tensor:
        """Times ``τ_k = k / fps`` of ``num_frames`` frames (default
        [`frame_count`][torcharc.Timeline.frame_count]), in the profile's dtype."""
        n = self.frame_count() if num_frames is None else check_positive_int("num_frames",
                                                                              num_frames)
        p = self.profile
        return torch.arange(n, dtype=p.dtype, device=p.device) / self.fps

    def _cycle(self, tau) -> tuple[Tensor, Tensor, Tensor, SpeedProfile]:
        """Local profile time, completed laps and the sign of the motion, ``(*batch, N)``, and
        the profile to evaluate them with."""
        p, tau, _ = prepare(self.profile, tau)
        T = p.duration[..., None]
        if self.mode == "once":
            return tau, torch.zeros_like(tau + T), torch.ones_like(tau + T), p
        period = 2.0 * T if self.mode == "ping-pong" else T
        safe = torch.where(period > 0, period, torch.ones_like(period))
        laps = torch.floor(tau / safe).detach()
        r = tau - laps * safe
        if self.mode == "loop":
            return r, laps, torch.ones_like(r), p
        back = r > T
        sign = torch.where(back, -1.0, 1.0).to(r.dtype)
        return torch.where(back, 2.0 * T - r, r), laps, sign, p

    def distance(self, tau) -> Tensor:
        """Distance along the path at playback time ``τ``, ``(*batch, N)``."""
        local, _, _, p = self._cycle(tau)
        return p.distance(local)

    def speed(self, tau) -> Tensor:
        """Signed speed ``ds/dτ`` (negative on the way back in ping-pong), ``(*batch, N)``."""
        local, _, sign, p = self._cycle(tau)
        return sign * p.speed(local)

    def unwrapped_distance(self, tau) -> Tensor:
        """Distance counting completed loops, ``laps·s(T) + s(local τ)`` (``"loop"`` mode);
        equal to [`distance`][torcharc.Timeline.distance] otherwise. Feed it to marker crossing
        queries."""
        local, laps, _, p = self._cycle(tau)
        s = p.distance(local)
        if self.mode != "loop":
            return s
        return s + laps * p.total_distance[..., None]
