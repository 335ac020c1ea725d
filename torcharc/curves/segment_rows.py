"""Piecewise Bezier curves of one degree whose segment counts differ from row to row.

A ragged batch groups its curves by data size (its buckets): a font's contours fall into
some seventy buckets, and every arc-length table or lookup then runs once per bucket,
several hundred small tensor operations each. Curves of the uniform piecewise Bezier
families (Bezier paths, Hermite, Catmull-Rom, polylines) all evaluate through their
segments' control points, so buckets of one degree can be stacked into one batch of
segments padded to the largest count, each curve keeping its own count ``m_b``:
`torcharc.curves.segment_rows.SegmentRows`. Segment ``k`` of curve ``b`` still
covers ``[k/m_b, (k+1)/m_b]``, every quotient the correctly rounded one, so each curve is
evaluated exactly as alone; the padded segments are never read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from contextlib import nullcontext

import torch
import torch.nn.functional as F

from .._math import POWER_BASIS_MAX_DEGREE, forward_differences, power_coefficients
from .._precision import HALF_DTYPES, guarded
from .base import Curve
from .bezier import (
    PiecewiseBezier,
    interval_end,
    locate_segments,
    plane_rows,
    segment_derivative,
    taylor_shift,
)

Tensor = torch.Tensor

# What a family must not override for its curves to be evaluated from their segments alone.
_SEGMENT_METHODS = ("breakpoints", "_derivatives", "_derivative", "_velocity_polynomial",
                    "_segment_derivative")


class SegmentRows(Curve):
    """A batch of ``n`` uniform piecewise Bezier curves of one degree, curve ``b`` made of
    its first ``counts[b]`` segments of ``segments[b]``.

    Args:
        segments: Bezier control points of every segment ``(n, m_max, degree + 1, D)``;
            the rows past a curve's count are padding (never evaluated).
        counts: segments of every curve ``(n,)``, integers in ``[1, m_max]``.
        closed: whether every curve is closed.

    Shape:
        - [`breakpoints`][torcharc.Curve.breakpoints]: ``(n, m_max + 1)``, each row
          ``k/m_b`` and then 1.0 (zero-width pieces).
    """

    def __init__(self, segments: Tensor, counts: Tensor, closed: bool = False,
                 origins: Tensor | None = None) -> None:
        super().__init__()
        if segments.ndim != 4 or counts.shape != segments.shape[:1]:
            raise ValueError(f"segments must have shape (n, m_max, degree + 1, D) and counts "
                             f"(n,), got {tuple(segments.shape)} and {tuple(counts.shape)}")
        if origins is not None and origins.shape != (segments.shape[0], 1, segments.shape[-1]):
            raise ValueError(f"origins must have shape (n, 1, D) = ({segments.shape[0]}, 1, "
                             f"{segments.shape[-1]}), got {tuple(origins.shape)}")
        self.register_buffer("_all_segments", segments)
        self.register_buffer("counts", counts)
        # Each curve's segments are about its origin where its family makes them so (see
        # `PiecewiseBezier._ABOUT_ORIGIN`): positions add it back, as the curve alone does.
        self.register_buffer("_all_origins", origins)
        self._closed = bool(closed)
        # A batch of rows of another batch (`rows`): its segments are the parent's rows
        # ``_index``, whose velocity coefficients it reads in place (the refinement of a
        # table measures a few intervals of many rows, one row per interval).
        self._index: Tensor | None = None
        self._cache: dict = {}

    @classmethod
    def stack(cls, curves: Sequence[PiecewiseBezier]) -> SegmentRows:
        """The curves of several batches ``(n_i,)`` of one uniform piecewise Bezier family
        and degree (see `merge_key`), one after another, as one batch
        ``(Σ n_i,)``; gradients flow back to each curve's data."""
        parts = [c._segments_about(c._origin()).expand(*c.batch_shape, -1, -1, -1)
                 for c in curves]
        width = max(p.shape[-3] for p in parts)
        segments = torch.cat([F.pad(p, (0, 0, 0, 0, 0, width - p.shape[-3])) for p in parts])
        counts = torch.cat([torch.full(c.batch_shape, p.shape[-3], dtype=torch.int64,
                                       device=p.device) for c, p in zip(curves, parts,
                                                                          strict=True)])
        origins = None
        if curves[0]._origin() is not None:           # (one family: all or none have one)
            origins = torch.cat([c._origin().expand(*c.batch_shape, 1, c.dim)
                                 for c in curves])
        return cls(segments, counts, curves[0].closed, origins)

    def rows(self, index: Tensor) -> SegmentRows:
        """Curves ``index`` ``(k,)`` of the batch, as a batch ``(k,)`` (gradients flow back)."""
        parent = self if self._index is None else self._parent
        view = SegmentRows.__new__(SegmentRows)
        Curve.__init__(view)
        view.register_buffer("_all_segments", parent._all_segments)
        view.register_buffer("counts", self.counts.index_select(0, index))
        view.register_buffer("_all_origins", parent._all_origins)
        view._closed = self._closed
        view._index = index if self._index is None else self._index.index_select(0, index)
        object.__setattr__(view, "_parent", parent)
        view._cache = {}
        return view

    def __getstate__(self) -> dict:
        # The velocity coefficients are remade at first use (and may carry a graph).
        return {**super().__getstate__(), "_cache": {}}

    @property
    def segments(self) -> Tensor:
        """The curves' segments ``(n, m_max, degree + 1, D)``."""
        if self._index is None:
            return self._all_segments
        return self._all_segments.index_select(0, self._index)

    @property
    def origins(self) -> Tensor | None:
        """Each curve's origin ``(n, 1, D)``, its segments' zero, or ``None`` (they are
        absolute)."""
        if self._all_origins is None or self._index is None:
            return self._all_origins
        return self._all_origins.index_select(0, self._index)

    def _moved(self, positions: Tensor) -> Tensor:
        origins = self.origins
        return positions if origins is None else positions + origins

    @property
    def _counts(self) -> Tensor:
        """The segment counts as floats ``(n, 1)``, the ``m`` of every curve's ``k/m``."""
        return self.counts.to(self.dtype).unsqueeze(-1)

    @property
    def batch_shape(self) -> torch.Size:
        return self.counts.shape

    @property
    def dim(self) -> int:
        return self._all_segments.shape[-1]

    @property
    def dtype(self) -> torch.dtype:
        return self._all_segments.dtype

    @property
    def device(self) -> torch.device:
        return self._all_segments.device

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def degree(self) -> int:
        return self._all_segments.shape[-2] - 1

    @property
    def breakpoints(self) -> Tensor:
        k = torch.arange(self._all_segments.shape[-3] + 1, dtype=self.dtype, device=self.device)
        return (k / self._counts).clamp_(max=1.0)

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        segments, m = self.segments, self._counts
        out = [segment_derivative(segments, t, k, m) for k in range(order + 1)]
        out[0] = self._moved(out[0])
        return out

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        value = segment_derivative(self.segments, t, k, self._counts)
        return self._moved(value) if k == 0 else value

    def _velocity_planes(self) -> Tensor:
        """The velocity's power-form coefficients of every segment of the parent batch,
        coordinates first ``(D, n·m_max, r)``: each interval's are one row of them. Made
        once per batch (with gradients, whatever the mode of the first call: a table asks
        for them without gradients first, for its layout)."""
        parent = self if self._index is None else self._parent
        planes = parent._cache.get("planes")
        if planes is None:
            segments = parent._all_segments
            with torch.enable_grad() if not torch.is_inference_mode_enabled() else nullcontext():
                coef = power_coefficients(forward_differences(segments, 1)) * (
                    self.degree * parent._counts).unsqueeze(-1).unsqueeze(-1)
                planes = coef.movedim(-1, 0).reshape(coef.shape[-1], -1, coef.shape[-2])
            if not torch.compiler.is_compiling():
                parent._cache["planes"] = planes
        return planes

    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        if guarded(self) or self.degree - 1 > POWER_BASIS_MAX_DEGREE or lo.dtype != self.dtype:
            return None
        if lo.shape[:-1] != self.batch_shape:
            return None
        m = self._counts
        index, a = locate_segments(lo, m)
        end = interval_end(hi, index, m)
        width = self._all_segments.shape[-3]
        rows = (torch.arange(lo.shape[0], device=lo.device) if self._index is None
                else self._index)
        flat = index + (rows * width).unsqueeze(-1)
        planes = self._velocity_planes()
        picked = plane_rows(planes.reshape(planes.shape[0], -1), flat, planes.shape[-1])
        return taylor_shift(picked, a, end)

    def extra_repr(self) -> str:
        return (f"batch_shape={tuple(self.batch_shape)}, degree={self.degree}, "
                f"segments<={self._all_segments.shape[-3]}, closed={self._closed}")


def merge_key(curve) -> tuple | None:
    """A key equal for batches whose curves can be stacked into one
    `torcharc.curves.segment_rows.SegmentRows` (one uniform piecewise Bezier
    family, degree, closedness and dtype; segment counts within a factor of two, so that
    padding costs at most as much again), else ``None``."""
    family = type(curve)
    if (not isinstance(curve, PiecewiseBezier) or curve.dtype in HALF_DTYPES
            or len(curve.batch_shape) != 1
            or any(getattr(family, name) is not getattr(PiecewiseBezier, name)
                   for name in _SEGMENT_METHODS)):
        return None
    m = curve.num_segments
    return (family, curve.degree, curve.closed, curve.dtype, math.ceil(math.log2(m)))
