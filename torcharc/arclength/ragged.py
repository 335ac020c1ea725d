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
from ..curves.ragged import RaggedCurve, over_buckets
from .table import ArcLengthTable

Tensor = torch.Tensor


class RaggedArcLengthTable(nn.Module):
    """The arc-length table of a ragged batch ([`RaggedCurve`][torcharc.RaggedCurve]): a
    sibling of [`ArcLengthTable`][torcharc.ArcLengthTable] with the same options and the same
    public interface (``length``, ``size``, ``t_of_s``, ``s_of_t``, ``check_for``), holding
    one [`ArcLengthTable`][torcharc.ArcLengthTable] per part of the batch.

    ``methods.Table(...).build(curve)`` (what ``method="table"`` and ``"newton"`` use) picks
    it for a ragged batch; ``ArcLengthTable(ragged_curve)`` is a TypeError that points here.

    Args:
        curve: a [`RaggedCurve`][torcharc.RaggedCurve].
        **options: the options of [`ArcLengthTable`][torcharc.ArcLengthTable] (``size``,
            ``tol``, ``mode``, ``interpolation``, ``max_size``), shared by every part.

    Raises:
        TypeError: ``curve`` is not a ragged batch.

    Shape:
        - ``length``, ``size``: ``(B,)``.
        - ``t_of_s(s)``, ``s_of_t(t)``: queries ``(N,)`` or ``(B, N)``; returns ``(B, N)``.

    Attributes:
        parts: the part tables: the curve's buckets, each split into groups of curves of
            like difficulty (see ``bucket_curves``).
        length: ``L`` ``(B,)``.
    """

    def __init__(self, curve, **options) -> None:
        super().__init__()
        check_curve(curve)
        if not isinstance(curve, RaggedCurve):
            raise TypeError(f"RaggedArcLengthTable takes a ragged batch (a RaggedCurve), got "
                            f"{type(curve).__name__}; build ArcLengthTable(curve) for it")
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

    def bucket_tables(self) -> list[tuple[Tensor, ArcLengthTable]]:
        """``[(rows, part table)]``, in the order of
        [`bucket_curves`][torcharc.RaggedArcLengthTable.bucket_curves]."""
        return list(zip(self.part_rows.split(self._counts), self.parts, strict=True))

    def _each(self, fn, x: Tensor | None = None) -> Tensor:
        """``fn(part, x_k)`` per part table (``x`` split by rows unless it is shared ``(N,)``)."""
        return self.combine(over_buckets(self.bucket_tables(), fn, x), -2)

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
