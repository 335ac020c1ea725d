"""Diagnostics of motion: how fast a path appears to move, and how much it surges.

Constant-``t`` animation lurches; these measure by how much, from frames (``frame_speeds``),
from a curve and its frame parameters (``apparent_speed``), or side by side for both ways of
stepping (``compare_speeds``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .. import methods as M
from .._math import safe_norm
from .._validation import check_positive_int
from ..arclength.table import ArcLengthTable
from ..curves.base import Curve
from ..entry import inverse, measure, prepare

Tensor = torch.Tensor

__all__ = ["SpeedComparison", "apparent_speed", "compare_speeds", "frame_speeds", "surge_ratio"]


def frame_speeds(positions: Tensor, fps: float) -> Tensor:
    """Apparent speed between consecutive frames, ``‖P_{k+1} - P_k‖ · fps``.

    What a viewer sees: a constant-speed animation gives a flat line (up to the chord/arc
    difference), a constant-``t`` one surges where the parametrisation is uneven.

    Args:
        positions: ``(*batch, F, D)``.
        fps: frames per second.

    Returns:
        ``(*batch, F - 1)`` speeds.
    """
    return safe_norm(torch.diff(positions, dim=-2)) * float(fps)


def apparent_speed(curve: Curve, t: Tensor, tau: Tensor) -> Tensor:
    """Speed a viewer sees: arc length between consecutive frames over their time step.

    ``|s(t_{k+1}) - s(t_k)| / (τ_{k+1} - τ_k)`` with ``s`` measured by adaptive quadrature
    ([`torcharc.arc_length`][torcharc.arc_length]), independently of how the frames were made: a
    constant-speed animation gives a flat line, a constant-``t`` one surges where the
    parametrisation is uneven. Unlike chords between frames
    ([`frame_speeds`][torcharc.diagnostics.frame_speeds]) it is exact in tight turns.

    Args:
        curve: the animated curve.
        t: frame parameters ``(*batch, F)``.
        tau: frame times ``(F,)``.

    Returns:
        ``(*batch, F - 1)`` mean speeds of the frame intervals.
    """
    p = prepare(curve)
    with p.computing():
        return p.answer(_apparent_speed(p.work, t, tau))


def _apparent_speed(curve: Curve, t: Tensor, tau: Tensor) -> Tensor:
    s = measure(curve, t, M.Quadrature())
    return torch.diff(s, dim=-1).abs() / torch.diff(tau.to(s.dtype), dim=-1)


def surge_ratio(speeds: Tensor) -> Tensor:
    """Max over min of speeds along the last dimension (``inf`` if the minimum is 0).

    Shape:
        - ``speeds``: ``(*batch, N)``; returns ``(*batch,)``.
    """
    hi, lo = speeds.amax(-1), speeds.amin(-1)
    return torch.where(lo > 0, hi / torch.where(lo > 0, lo, torch.ones_like(lo)),
                       torch.full_like(hi, math.inf))


class SpeedComparison(NamedTuple):
    """Apparent speeds of the same motion stepped at constant ``t`` and at constant speed.

    Attributes:
        tau: frame times ``(F,)`` over ``[0, duration]``.
        t_constant_t, t_constant_speed: frame parameters ``(*batch, F)``.
        constant_t, constant_speed: apparent speeds ``(*batch, F - 1)`` per frame interval
            (see [`apparent_speed`][torcharc.diagnostics.apparent_speed]).
        surge_constant_t, surge_constant_speed: their max/min ratios ``(*batch,)``.
        method: the inversion method that produced the constant-speed frames.
    """

    tau: Tensor
    t_constant_t: Tensor
    t_constant_speed: Tensor
    constant_t: Tensor
    constant_speed: Tensor
    surge_constant_t: Tensor
    surge_constant_speed: Tensor
    method: str


def compare_speeds(curve: Curve, num_frames: int = 100, *, duration: float = 1.0,
                   method="table", table: ArcLengthTable | None = None,
                   **options) -> SpeedComparison:
    """The lurch and its cure in numbers: constant ``t`` against constant speed.

    Both animations take ``duration`` seconds over ``num_frames`` frames from ``P(0)`` to
    ``P(1)``: one steps ``t`` uniformly, the other ``u = s/L`` (inverted with ``method``).
    Their apparent speeds are measured the same way, by quadrature between frames.

    Args:
        curve: any [`Curve`][torcharc.Curve].
        num_frames: frames per animation, ``>= 2``.
        duration: seconds.
        method, table, **options: as [`torcharc.invert`][torcharc.invert].

    Returns:
        [`SpeedComparison`][torcharc.diagnostics.SpeedComparison].

    Raises:
        ValueError: ``num_frames < 2`` or ``duration <= 0``.
    """
    p = prepare(curve, method, M.INVERSION_METHODS, options, table)
    num_frames = check_positive_int("num_frames", num_frames, minimum=2)
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0, got {duration!r}")
    name = method if isinstance(method, str) else type(method).__name__.lower()
    with p.computing():
        work = p.work
        u = torch.linspace(0.0, 1.0, num_frames, dtype=work.dtype, device=work.device)
        tau = u * float(duration)
        t_s = inverse(work, u, p.config, normalized=True, table=table)
        t_t = u.expand_as(t_s)
        v_t, v_s = _apparent_speed(work, t_t, tau), _apparent_speed(work, t_s, tau)
        return p.answer(SpeedComparison(tau, t_t, t_s, v_t, v_s, surge_ratio(v_t),
                                        surge_ratio(v_s), name))
