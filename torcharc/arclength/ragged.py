"""The arc-length table of a ragged batch: one table per group of like curves.

Each bucket of a [`RaggedCurve`][torcharc.RaggedCurve] is a rectangular batch of
equal-size curves. In a table refined to a tolerance (the default), buckets of one uniform
piecewise Bezier family and degree (Bezier paths, Hermite, Catmull-Rom, polylines) whose
segment counts are within a factor of two are measured together, their segments stacked
with each curve's own count (`torcharc.curves.segment_rows.SegmentRows`): a table build
and its lookups cost some hundreds of small tensor operations, and a font's seventy
buckets are seven such groups. Each group (or bucket of another family) has its own
[`ArcLengthTable`][torcharc.ArcLengthTable], in which every curve gets the intervals it
needs (a narrower curve's other columns are free slots). A Hermite or linear table refined
to a tolerance first predicts how many intervals each curve needs (one measurement,
`ArcLengthTable.predicted_sizes`), and a group whose hardest curve needs more than four
times its median curve is split into groups whose needs are within a factor of two, each
with its own table (the free slots of so wide a table would cost more than a build per
group). A default (``"gauss"``) table is never split: its first layout asks at most some
16 parts of a piece, and the prediction would cost a measurement of its own. Queries are
split by part and the answers put back in the batch's order.
"""

from __future__ import annotations

import torch
from torch import nn

from .._copy import deepcopy_detached
from .._queries import check_curve
from ..curves.float32 import float32_view
from ..curves.ragged import RaggedCurve, over_buckets
from ..curves.segment_rows import SegmentRows, merge_key
from .table import ArcLengthTable, default_interpolation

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
        parts: the part tables: the curve's buckets (those of like sizes stacked), some
            split into groups of curves of like difficulty (see ``bucket_curves``).
        length: ``L`` ``(B,)``.
        error_ratio: each curve's largest estimated interval error over its budget
            ``(B,)`` for tables refined to a tolerance (``None`` otherwise).
    """

    def __init__(self, curve, **options) -> None:
        super().__init__()
        check_curve(curve)
        if not isinstance(curve, RaggedCurve):
            raise TypeError(f"RaggedArcLengthTable takes a ragged batch (a RaggedCurve), got "
                            f"{type(curve).__name__}; build ArcLengthTable(curve) for it")
        object.__setattr__(self, "curve", curve)
        buckets = curve.buckets()
        # Buckets of one uniform piecewise Bezier family and degree whose segment counts are
        # within a factor of two are measured as one group (their segments stacked, each
        # curve keeping its own count): a table and its lookups cost some hundreds of small
        # tensor operations, and a font has some seventy buckets but seven such groups.
        self._groups = _merged_groups(buckets, options)
        # Each part is remembered by its group and its curves' positions in that group
        # (buffers, so state_dict and .to() carry them); its curve is gathered from the
        # ragged curve's packed tensors whenever it is used, never kept as a copy.
        rows, self._part_groups, self._whole = [], [], []
        for g, members in enumerate(self._groups):
            group_rows = torch.cat([buckets[k][0] for k in members])

            def group(members=members):
                return (buckets[members[0]][1] if len(members) == 1 else
                        SegmentRows.stack([buckets[k][1] for k in members]))

            for index in _difficulty_groups(group_rows.numel(), group, options):
                self._whole.append(index is None)
                if index is None:
                    index = torch.arange(group_rows.numel(), device=group_rows.device)
                self.register_buffer(f"part{len(rows)}_positions", index)
                rows.append(group_rows[index])
                self._part_groups.append(g)
        self._counts = [r.numel() for r in rows]
        order = torch.cat(rows)
        self.register_buffer("part_rows", order)
        self.register_buffer("_inverse", torch.argsort(order))
        self.parts = nn.ModuleList(
            ArcLengthTable.with_rows(c, self._rows_of(j, c), **options)
            for j, c in enumerate(self._gather()))
        first = self.parts[0]
        self.mode, self.interpolation, self.tol = first.mode, first.interpolation, first.tol
        self.register_buffer("length", self.combine([p.length for p in self.parts]))

    def __deepcopy__(self, memo):
        # (As a part table's: the copy holds the values of tensors with a graph.)
        return deepcopy_detached(self, memo)

    def _gather(self) -> list:
        """Each part's curve, gathered now from the ragged curve's packed tensors (a group
        of several buckets as their stacked segments)."""
        stacked = {}
        out = []
        for j, g in enumerate(self._part_groups):
            members, positions = self._groups[g], getattr(self, f"part{j}_positions")
            if len(members) == 1:
                out.append(self.curve.bucket_part(members[0], positions))
                continue
            if g not in stacked:
                stacked[g] = SegmentRows.stack([self.curve.bucket_part(k) for k in members])
            out.append(stacked[g] if self._whole[j] else stacked[g].rows(positions))
        return out

    def _rows_of(self, j: int, curve):
        """Rows ``index`` of part ``j``'s curve ``curve`` (its table's refinement measures
        only the rows it splits): gathered from the packed tensors for a bucket, from the
        stacked segments for a group."""
        if isinstance(curve, SegmentRows):
            return curve.rows
        k, positions = self._groups[self._part_groups[j]][0], getattr(self, f"part{j}_positions")
        return lambda index: self.curve.bucket_part(k, positions[index])

    def _bind(self) -> list:
        """The parts' curves as the ragged curve is now (after ``load_state_dict``, ``.to()``
        or an optimiser step on its packed tensors), each part table bound to its own (the
        part tables answer for these, as any table for its curve)."""
        curves = self._gather()
        for part, sub in zip(self.parts, curves, strict=True):
            object.__setattr__(part, "curve", float32_view(sub))
        return curves

    def combine(self, parts, dim: int = 0) -> Tensor:
        """Per-part results (each with its part's rows along ``dim``) in the batch's order."""
        return torch.cat(list(parts), dim).index_select(dim, self._inverse)

    def bucket_curves(self) -> list[tuple[Tensor, object]]:
        """``[(rows, curve)]`` per part: the rows of the batch it holds and its curve,
        gathered from the ragged curve's packed tensors now (gradients flow back); the
        curve's buckets of equal-size curves (those of like sizes stacked into one
        `torcharc.curves.segment_rows.SegmentRows`), those of very mixed
        difficulty split into groups whose predicted table sizes are within a factor of
        two. Each part table answers for its curve."""
        return list(zip(self.part_rows.split(self._counts), self._bind(), strict=True))

    def check_for(self, curve) -> None:
        """Raise ValueError unless this table was built for ``curve``, as it is now
        ([`ArcLengthTable.check_for`][torcharc.ArcLengthTable.check_for], for the batch and
        then for every part)."""
        if curve is not self.curve:
            # ArcLengthTable's own check, run on this table's curve: it refuses ``curve``.
            ArcLengthTable.check_for(self, curve)
        for (_, sub), part in zip(self.bucket_curves(), self.parts, strict=True):
            part.check_for(sub)

    def bucket_tables(self) -> list[tuple[Tensor, ArcLengthTable]]:
        """``[(rows, part table)]``, in the order of
        [`bucket_curves`][torcharc.RaggedArcLengthTable.bucket_curves]."""
        return list(zip(self.part_rows.split(self._counts), self.parts, strict=True))

    def _each(self, fn, x: Tensor | None = None) -> Tensor:
        """``fn(part, x_k)`` per part table (``x`` split by rows unless it is shared ``(N,)``)."""
        # A lookup reads only the part tables' buffers (their curves give the queries' dtype
        # and device): the curves are gathered again only when the table has been moved.
        if any(p.curve.dtype != p.length.dtype or p.curve.device != p.length.device
               for p in self.parts):
            self._bind()
        return self.combine(over_buckets(self.bucket_tables(), fn, x), -2)

    @property
    def error_ratio(self) -> Tensor | None:
        """Each curve's largest estimated interval error over its budget ``(B,)`` (at most
        1: its table meets the tolerance), as
        [`ArcLengthTable.error_ratio`][torcharc.ArcLengthTable]; ``None`` for fixed-size
        or chord tables."""
        ratios = [p.error_ratio for p in self.parts]
        if any(r is None for r in ratios):
            return None
        return self.combine(ratios)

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
# A bucket is split only when its hardest curve is predicted to need more than this many
# times the median curve's intervals. A table gives every curve the intervals it needs
# (the others' columns are free slots), so a split saves only the free slots' share of the
# first measurement and of the lookup columns, and costs a table build per group: on the
# DejaVu Sans contours, splitting at every factor of two was 1.3-1.6x slower than not.
_SPREAD = 4.0


def _merged_groups(buckets, options: dict) -> list[list[int]]:
    """The buckets measured together: lists of bucket indices, those with one
    `merge_key` in one list (in order of first appearance), every other bucket alone.

    Only for a table refined to a tolerance from its own first layout (no ``size``): its
    knots are each curve's own whatever the batch, so a curve's padded pieces become free
    slots. A fixed-size table (or one started from ``size`` intervals) spreads its
    intervals over the batch's pieces, padded ones included: its buckets stay apart, each
    curve with the knots it has alone."""
    merge = options.get("mode", "integrated") == "integrated" and options.get("size") is None
    groups: dict = {}
    for k, (_, bucket) in enumerate(buckets):
        key = merge_key(bucket) if merge else None
        groups.setdefault(("bucket", k) if key is None else key, []).append(k)
    return list(groups.values())


def _difficulty_groups(count: int, curve, options: dict) -> list[Tensor | None]:
    """Positions within a bucket (or group) of ``count`` curves of each group of curves whose
    predicted table sizes are within a factor of two (``[None]``: the bucket whole, also
    when the hardest curve needs at most ``_SPREAD`` times the median curve). ``curve()``
    makes the bucket's curve, only where a prediction is needed (a default table's never)."""
    if count < _MIN_SPLIT or options.get("mode", "integrated") != "integrated":
        return [None]
    if default_interpolation(options.get("mode", "integrated"), options.get("size"),
                             options.get("tol")) == "gauss" and options.get(
                                 "interpolation") in (None, "gauss"):
        # A "gauss" table's first layout asks at most ~16 parts of a piece (its error falls
        # as h^9), so its widest curve costs the others little; the prediction would cost a
        # slow-point search and a measurement of the bucket.
        return [None]
    need = ArcLengthTable.predicted_sizes(curve(), **options)
    if need is None:
        return [None]
    spread = need.max() / need.median().clamp_min(1)
    if float(spread) <= _SPREAD:
        return [None]
    group = torch.log2(need.clamp_min(1).double()).ceil().long().cpu()
    keys = torch.unique(group)
    if keys.numel() == 1:
        return [None]
    return [torch.nonzero(group == key).squeeze(-1).to(need.device) for key in keys.tolist()]
