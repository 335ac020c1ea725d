"""The arc-length table of a ragged batch: one table per bucket of equal-size curves.

Each bucket of a [`RaggedCurve`][torcharc.RaggedCurve] is a rectangular
batch. A tolerance-driven table first predicts how many intervals each curve needs (one
measurement, `ArcLengthTable.predicted_sizes`) and splits the bucket into groups whose
needs are within a factor of two, each with its own
[`ArcLengthTable`][torcharc.ArcLengthTable]: an easy curve no longer gets a table as wide
as its bucket's hardest. Queries are split by part and the answers put back in the batch's
order.
"""

from __future__ import annotations

import torch
from torch import nn

from .._queries import check_curve
from .table import ArcLengthTable

Tensor = torch.Tensor


class RaggedArcLengthTable(ArcLengthTable):
    """[`ArcLengthTable`][torcharc.ArcLengthTable] of a ragged batch (made by
    ``ArcLengthTable(ragged_curve, ...)``; the options are those of the table).

    Attributes:
        parts: the part tables: the curve's buckets, each split into groups of curves of
            like difficulty (see ``bucket_curves``).
        length: ``L`` ``(B,)``.
    """

    def __init__(self, curve, **options) -> None:
        nn.Module.__init__(self)
        check_curve(curve)
        object.__setattr__(self, "curve", curve)
        rows, curves = [], []
        for k, (bucket_rows, bucket) in enumerate(curve.buckets()):
            for index in _difficulty_groups(bucket, options):
                rows.append(bucket_rows if index is None else bucket_rows[index])
                curves.append(bucket if index is None else curve.bucket_part(k, index))
        object.__setattr__(self, "_part_curves", curves)
        self._counts = [r.numel() for r in rows]
        order = torch.cat(rows)
        self.register_buffer("part_rows", order)
        self.register_buffer("_inverse", torch.argsort(order))
        self.parts = nn.ModuleList(ArcLengthTable(c, **options) for c in curves)
        first = self.parts[0]
        self.mode, self.interpolation, self.tol = first.mode, first.interpolation, first.tol
        self.register_buffer("length", self.combine([p.length for p in self.parts]))

    def combine(self, parts, dim: int = 0) -> Tensor:
        """Per-part results (each with its part's rows along ``dim``) in the batch's order."""
        return torch.cat(list(parts), dim).index_select(dim, self._inverse)

    def bucket_curves(self) -> list[tuple[Tensor, object]]:
        """``[(rows, curve)]`` as the parts were built for (the curves their tables know):
        the curve's buckets of equal-size curves, each split into groups whose predicted
        table sizes are within a factor of two."""
        return list(zip(self.part_rows.split(self._counts), self._part_curves, strict=True))

    def check_for(self, curve) -> None:
        if curve is not self.curve:
            raise ValueError(f"table= was built for another curve ({type(self.curve).__name__} "
                             f"with batch shape {tuple(self.curve.batch_shape)}), not for this "
                             f"{type(curve).__name__} with batch shape "
                             f"{tuple(curve.batch_shape)}; build ArcLengthTable(curve) for it")
        if self.length.dtype != curve.dtype or self.length.device != curve.device:
            raise ValueError(f"table= has dtype {self.length.dtype} on {self.length.device} but "
                             f"its curve now has {curve.dtype} on {curve.device}; move the "
                             f"table with the curve (table.to(...)) or rebuild it")

    def _each(self, fn, x: Tensor | None = None) -> Tensor:
        """``fn(part, x_k)`` per bucket (``x`` split by rows unless it is shared ``(N,)``)."""
        parts = []
        for (rows, _), part in zip(self.bucket_curves(), self.parts, strict=True):
            xk = x if x is None or x.ndim == 1 else x.index_select(-2, rows)
            parts.append(fn(part, xk))
        return self.combine(parts, -2)

    @property
    def size(self) -> Tensor:
        """Intervals of every curve's table ``(B,)`` (int64)."""
        return self.combine([torch.full(p.length.shape, p.size, dtype=torch.int64,
                                        device=p.length.device) for p in self.parts])

    def t_of_s(self, s, *, normalized: bool = False) -> Tensor:
        s = torch.as_tensor(s, dtype=self.length.dtype, device=self.length.device) \
            if not isinstance(s, Tensor) else s
        return self._each(lambda p, x: p.t_of_s(x, normalized=normalized), s)

    def s_of_t(self, t) -> Tensor:
        t = torch.as_tensor(t, dtype=self.length.dtype, device=self.length.device) \
            if not isinstance(t, Tensor) else t
        return self._each(lambda p, x: p.s_of_t(x), t)

    def locate(self, s: Tensor) -> Tensor:
        raise TypeError("a ragged table has no single knot array; locate in its parts")

    def t_in_interval(self, k: Tensor, s: Tensor) -> Tensor:
        raise TypeError("a ragged table has no single knot array; interpolate in its parts")

    def extra_repr(self) -> str:
        return (f"batch_shape={tuple(self.length.shape)}, buckets={len(self.parts)}, "
                f"mode={self.mode!r}, interpolation={self.interpolation!r}")


# A bucket smaller than this is built whole: splitting it saves little and costs a table each.
_MIN_SPLIT = 8


def _difficulty_groups(bucket, options: dict) -> list[Tensor | None]:
    """Positions within ``bucket`` of each group of curves whose predicted table sizes are
    within a factor of two (``[None]``: the bucket whole)."""
    if bucket.batch_shape[0] < _MIN_SPLIT or options.get("mode", "integrated") != "integrated":
        return [None]
    need = ArcLengthTable.predicted_sizes(bucket, **options)
    if need is None:
        return [None]
    group = torch.log2(need.clamp_min(1).double()).ceil().long().cpu()
    keys = torch.unique(group)
    if keys.numel() == 1:
        return [None]
    return [torch.nonzero(group == key).squeeze(-1).to(need.device) for key in keys.tolist()]
