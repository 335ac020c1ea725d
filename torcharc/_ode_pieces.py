"""The ODE plumbing shared by the ODE measurement (``arclength/ode.py``) and the ODE
inversion (``inverse/ode.py``): solving ``ds/dσ`` along parameter segments, each in its own
pseudo-time ``σ ∈ [0, 1]`` (``t = a + σ (b - a)``), with the floors that rounding sets.

- `ode_segment_solution`: the ``"torcharc"`` solve of ``ds/dσ = (b - a)‖P'(t)‖`` along a set of
  segments (the pieces of a curve, or pieces and queries), with its dense output.
- `SpeedAlongSegments`: that right-hand side, for either backend.
- `resolution_step`, `strictly_inside`: the finest step a segment's error test can use,
  and where on a segment the speed may be evaluated.
- `rounding`, `noise_floor`, `segment_scale`: what rounding leaves of a curve's speed and
  length, and each segment's units.
- `STAGE_TIMES`: the stage times of the ``"torcharc"`` solver's steps.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ._math import safe_norm
from ._odeint import STAGE_TIMES, DenseSolution, ODEOptions, curve_name, integrate
from .arclength.gauss import interval_lengths
from .arclength.quadrature import lost, resolution

Tensor = torch.Tensor

__all__ = ["RESOLUTION_SHARE", "STAGE_TIMES", "SpeedAlongSegments", "noise_floor",
           "ode_segment_solution", "resolution_step", "rounding", "segment_label",
           "segment_scale", "strictly_inside"]


def resolution_step(a: Tensor, b: Tensor) -> Tensor:
    """The pseudo-time step (``t = a + σ (b - a)``) below which ``t`` moves by fewer than 16
    of its floating-point spacings: the finest step an error test can use on ``[a, b]``.

    Shape: ``a``, ``b`` and the result ``(*batch, M)`` (float64)."""
    ulp = torch.nextafter(torch.maximum(a.abs(), b.abs()), torch.full_like(a, math.inf))
    ulp = ulp - torch.maximum(a.abs(), b.abs())
    width = (b - a).abs()
    return torch.where(width > 0, 16 * ulp / torch.where(width > 0, width, 1.0), 1.0).to(
        torch.float64)


def strictly_inside(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
    """The first and last floating-point numbers strictly inside ``[a, b]`` (``a`` for a
    segment too narrow to have any), in their own dtype.

    A right-hand side evaluated at a breakpoint may see the neighbouring piece (a joint
    belongs to the piece on its right, and a rounded breakpoint can fall on either side).
    A speed that jumps at the very end of a step is a discontinuity no step size resolves:
    the step is rejected until it underflows. Evaluating one unit in the last place inside
    keeps every solve on its own piece's polynomial.
    """
    lo, hi = torch.nextafter(a, b), torch.nextafter(b, a)
    narrow = lo > hi
    return torch.where(narrow, a, lo), torch.where(narrow, a, hi)


class SpeedAlongSegments(nn.Module):
    """``d/dσ y = (b - a) ‖P'(a + σ (b - a))‖ / scale`` for a set of parameter segments,
    evaluated strictly inside each (see `strictly_inside`).

    Shape: ``start``, ``width``, ``scale`` ``(*batch, M)``."""

    def __init__(self, curve, start: Tensor, width: Tensor, scale: Tensor) -> None:
        super().__init__()
        self.curve = curve
        self.start, self.width, self.scale = start, width, scale
        self.lo, self.hi = strictly_inside(start, start + width)

    def forward(self, sigma: Tensor, y: Tensor) -> Tensor:
        return self.rate(sigma.unsqueeze(-1)).squeeze(-1)

    def rate(self, sigma: Tensor) -> Tensor:
        """The right-hand side at pseudo-times ``(*batch, M, n)`` (``n`` per segment), in one
        evaluation of the curve."""
        t = self.start.unsqueeze(-1) + sigma * self.width.unsqueeze(-1)
        t = torch.minimum(torch.maximum(t, self.lo.unsqueeze(-1)), self.hi.unsqueeze(-1))
        lead, (m, n) = t.shape[:-2], t.shape[-2:]
        v = safe_norm(self.curve.velocity(t.reshape(*lead, m * n))).reshape(t.shape)
        return v * (self.width / self.scale).unsqueeze(-1)


def rounding(curve, edges: Tensor) -> tuple[Tensor, Tensor]:
    """The curve's resolution and whether it is lost in rounding, both ``(*batch, 1)``.

    The resolution is [resolution][torcharc.arclength.quadrature.resolution]
    (``½·eps·max|P - P(0)|``, the rounding of the curve's own size); a curve is lost when its
    first measurement (16-point Gauss–Legendre per piece, as the quadrature's) is
    [lost][torcharc.arclength.quadrature.lost]: its speeds are noise, and the quadrature
    and the table keep their first measurement of it.
    """
    with torch.no_grad():
        res = resolution(curve, edges)
        lo, hi = edges[..., :-1], edges[..., 1:]
        first = interval_lengths(curve, lo, hi, 16).sum(-1, keepdim=True)
        return res, lost(first, res)


#: The floors of a segment's steps add up to this fraction of the curve's resolution (plus
#: the rounding of its length): a whole resolution, spread over the steps, leaves a float32
#: curve's dense output a few resolutions off where its coordinates are ~100 times its
#: length; a sixteenth starts to cost steps on pieces whose speed is noise.
RESOLUTION_SHARE = 4


def noise_floor(curve, res: Tensor, width: Tensor, vmax: Tensor) -> Tensor:
    """The speed error that rounding leaves in ``‖P'‖`` on segments of ``width``:
    ``eps·vmax`` (the speed's own rounding, ``vmax`` its largest sampled value) plus
    ``res / (4·width)`` (moving the curve by a quarter of its resolution across the
    segment). Integrated over a segment it is a length error of ``eps·vmax·width + res/4``:
    below the rounding of the length and of the curve's size.

    Shape: ``res`` ``(*batch, 1)``, ``width`` and ``vmax`` ``(*batch, M)``; returns
    ``(*batch, M)``."""
    eps = torch.finfo(curve.dtype).eps
    return eps * vmax + res / (RESOLUTION_SHARE * width.clamp_min(torch.finfo(width.dtype).tiny))


def segment_scale(curve, start: Tensor, width: Tensor) -> tuple[Tensor, Tensor]:
    """A rough length of each segment (5-point average speed × width), never 0, and the
    largest of the 5 speeds.

    Shape: ``start``, ``width`` and both results ``(*batch, M)``."""
    with torch.no_grad():
        frac = torch.tensor([0.1, 0.3, 0.5, 0.7, 0.9], dtype=start.dtype, device=start.device)
        t = (start.unsqueeze(-1) + width.unsqueeze(-1) * frac)
        flat = t.reshape(*t.shape[:-2], t.shape[-2] * t.shape[-1])
        v = safe_norm(curve.velocity(flat)).reshape(t.shape)
        est = v.mean(-1) * width
        return torch.where(est > 0, est, torch.ones_like(est)), v.amax(-1)


def segment_label(pieces: int):
    """Names a failing state element ``(*batch, k)`` of a segment solve: the first
    ``pieces`` segments are whole pieces, the others queries."""
    def label(idx: tuple[int, ...]) -> str:
        which = curve_name(idx[:-1])
        k = idx[-1]
        return f"{which}, piece {k}" if k < pieces else f"{which}, query {k - pieces}"
    return label


def ode_segment_solution(curve, start: Tensor, width: Tensor, opts: ODEOptions,
                     pieces: int | None = None,
                     rounded: tuple[Tensor, Tensor] | None = None, *,
                     dense: bool = False) -> tuple[DenseSolution, Tensor]:
    """The ``"torcharc"`` solve of ``ds/dσ`` along segments, without gradient: its solution
    (``dense``: with every step's interpolant of ``s`` along the segment) in state units,
    and the units.

    ``s`` along segment ``m`` is ``scale_m · y_m(σ)`` at ``t = start_m + σ·width_m``.
    ``pieces``: how many of the segments are whole pieces (for error messages).
    ``rounded``: the curve's resolution and whether it is lost, ``(*batch, 1)`` (see
    `rounding`). Each step's error test then has an absolute floor of the length error
    rounding leaves over the step (`noise_floor` times its share of the segment, so the
    floors of a segment's steps add up to ``eps·vmax·width + res/4``): speeds that are
    rounding noise, near a zero of the speed or on a segment only a few resolutions long,
    cost a few steps instead of the step budget. A lost curve's steps all pass.

    Shape: ``start``, ``width`` and the units ``(*batch, M)``.
    """
    start, width = start.detach(), width.detach()
    scale, vmax = segment_scale(curve, start, width)
    func = SpeedAlongSegments(curve, start, width, scale)
    label = segment_label(start.shape[-1] if pieces is None else pieces)
    floor = None
    if rounded is not None:
        res, gone = rounded
        # Per unit of pseudo-time (σ ∈ [0, 1] spans the segment), in state units.
        per_step = torch.where(gone, math.inf, noise_floor(curve, res, width, vmax)
                               * width / scale).to(torch.float64)

        def floor(tau, h, k, dy):
            return h * per_step

    sol = integrate(None, torch.zeros_like(start), opts, dense=dense, label=label,
                    min_step=resolution_step(start, start + width), floor=floor,
                    rate=func.rate)
    return sol, scale
