"""The arc-length table of a ragged batch: one table per bucket of equal-size curves.

Each bucket of a [`RaggedCurve`][torcharc.RaggedCurve] is a rectangular
batch; it gets its own [`ArcLengthTable`][torcharc.ArcLengthTable], as wide as that bucket's
hardest curve needs (never as wide as the whole batch's hardest). Queries are split by
bucket and the answers put back in the batch's order.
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
        parts: the bucket tables, in the curve's bucket order.
        length: ``L`` ``(B,)``.
    """

    def __init__(self, curve, **options) -> None:
        nn.Module.__init__(self)
        check_curve(curve)
        object.__setattr__(self, "curve", curve)
        buckets = curve.buckets()
        self.parts = nn.ModuleList(ArcLengthTable(c, **options) for _, c in buckets)
        first = self.parts[0]
        self.mode, self.interpolation, self.tol = first.mode, first.interpolation, first.tol
        self.register_buffer("length", curve.combine([p.length for p in self.parts]))

    def bucket_curves(self) -> list[tuple[Tensor, object]]:
        """``[(rows, curve)]`` as the parts were built for (the curves their tables know)."""
        rows = self.curve.bucket_rows()
        return [(r, p.curve) for r, p in zip(rows, self.parts, strict=True)]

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
        return self.curve.combine(parts, -2)

    @property
    def size(self) -> Tensor:
        """Intervals of every curve's table ``(B,)`` (int64)."""
        return self.curve.combine([torch.full(p.length.shape, p.size, dtype=torch.int64,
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
