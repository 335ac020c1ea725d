"""Ragged batches: B curves of one family whose control data differ in size, stored packed.

A font's contours, an SVG drawing's subpaths or a data set of pen strokes come in many sizes.
``BezierSpline.ragged([ctrl_0, ctrl_1, ...])`` (any control-point family, with a list of
per-curve tensors) or ``BezierSpline.from_packed(values, offsets)`` makes one batch of ``B`` curves,
``batch_shape == (B,)``: the data are stored packed (every curve's rows one after another,
as varlen kernels and graph libraries lay them out), so memory grows with the total amount
of control data, never with ``B`` times the largest curve.

Work is grouped by size: the curves whose data have the same shape form a *bucket*, one
rectangular batch of the family gathered from the packed storage (gradients flow back to
every curve's own rows). Evaluation and every arc-length method run bucket by bucket (a
loop over the distinct sizes, never over curves) and the results are put back in the
batch's order.
"""

from __future__ import annotations

import inspect
import operator
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

from .._validation import as_float_tensor, check_device, check_finite, check_offsets
from .base import Curve

Tensor = torch.Tensor


def over_buckets(buckets, fn: Callable, x: Tensor | None = None, *, dim: int = -2,
                 shared: bool | None = None) -> list:
    """``[fn(item, x_k) for (rows, item) in buckets]``: the one loop over the buckets of a
    ragged batch (its curves, or its tables' parts), never over curves.

    ``x_k`` is ``x`` whole when it is ``None`` or ``shared`` (by default: when ``x`` is 1-D,
    e.g. ``(N,)`` queries shared by the batch), else ``x``'s rows of the bucket along
    ``dim``. The caller puts the parts back in the batch's order (``combine``).
    """
    if shared is None:
        shared = x is None or x.ndim == 1
    return [fn(item, x if shared or x is None else x.index_select(dim, rows))
            for rows, item in buckets]


def _is_ragged(value) -> bool:
    """A list or tuple of per-curve tensors or arrays (not a nested list of numbers)."""
    return (isinstance(value, (list, tuple)) and len(value) > 0
            and all(isinstance(v, (Tensor, np.ndarray)) for v in value))


def _pack(name: str, items: Sequence, row_ndim: int) -> tuple[Tensor, Tensor]:
    """Per-curve tensors ``(n_b, *row)`` -> packed values ``(Σ n_b, *row)`` and offsets."""
    tensors = []
    for i, item in enumerate(items):
        x = as_float_tensor(f"{name}[{i}]", item)
        if x.ndim != row_ndim:
            raise ValueError(f"{name}[{i}] must have {row_ndim} dimension(s) (one curve's "
                             f"rows), got shape {tuple(x.shape)}")
        if tensors:
            check_device(f"{name}[{i}]", x, tensors[0].device)
            if x.shape[1:] != tensors[0].shape[1:]:
                raise ValueError(f"{name}[{i}] has rows of shape {tuple(x.shape[1:])}, but "
                                 f"{name}[0] has {tuple(tensors[0].shape[1:])}: every curve "
                                 f"of a batch needs the same dimension")
        tensors.append(x)
    dtype = tensors[0].dtype
    for x in tensors[1:]:
        dtype = torch.promote_types(dtype, x.dtype)
    counts = torch.tensor([x.shape[0] for x in tensors], dtype=torch.int64)
    offsets = torch.cat([counts.new_zeros(1), counts.cumsum(0)]).to(tensors[0].device)
    return torch.cat([x.to(dtype) for x in tensors]), offsets


def _check_packed(name: str, values, offsets, row_ndim: int) -> tuple[Tensor, Tensor]:
    values = as_float_tensor(name, values)
    if values.ndim != row_ndim:
        raise ValueError(f"packed {name} must have shape (total rows, ...) with {row_ndim} "
                         f"dimension(s), got {tuple(values.shape)}")
    if isinstance(offsets, Tensor):
        check_device(f"offsets of {name}", offsets, values.device)
    return values, check_offsets(f"offsets of {name}", offsets, values.shape[0])


class RaggedCurve(Curve):
    """A batch of ``B`` curves of one control-point family with different data sizes.

    Made by a family's classmethods: [`ragged`][torcharc.ControlPointCurve.ragged] given
    per-curve lists (``BezierSpline.ragged([c0, c1], degree=2)``,
    ``Hermite.ragged([p0, p1], [v0, v1])``) or
    [`from_packed`][torcharc.ControlPointCurve.from_packed] given packed rows and offsets
    (``BezierSpline.from_packed(values, offsets, degree=2)``); the family's constructor
    itself always returns the family (a list of tensors there is a TypeError);
    every other argument (degree, ``alpha``…) is shared by the batch, and ``closed`` may
    also be a list of per-curve flags. It is a
    [`Curve`][torcharc.Curve] of batch shape ``(B,)``: arc length, tables, inversion,
    constant-speed sampling, frames and animation work on it as on any batch, with the same
    results as each curve alone.

    Attributes:
        family: the curve class (e.g. ``BezierSpline``).
        offsets: ``{name: (B + 1,)}`` row offsets of each packed per-curve argument.

    Shape:
        - packed values: ``(Σ n_b, D)`` per curve-point argument.
        - [`breakpoints`][torcharc.RaggedCurve.breakpoints]: ``(B, K_max + 1)``,
          each row padded with 1.0 after its curve's last breakpoint.
    """

    def __init__(self, family: type, packed: dict[str, tuple[Tensor, Tensor]],
                 options: dict, learnable: bool = False) -> None:
        super().__init__()
        self.family = family
        self._options = dict(options)
        self._names = tuple(packed)
        counts = []
        # Per-curve arguments the family takes only as one row shared by a batch (a
        # BSpline's knots): each bucket holds curves whose rows are equal, passed as one.
        self._shared = tuple(n for n in getattr(family, "RAGGED_SHARED", ()) if n in packed)
        for name, (values, offsets) in packed.items():
            check_finite(name, values)
            if learnable and name not in self._shared:
                self.register_parameter(name, nn.Parameter(values))
            else:
                self.register_buffer(name, values)
            self.register_buffer(f"{name}_offsets", offsets)
            counts.append(offsets.diff())
        lengths = {len(c) for c in counts}
        if len(lengths) != 1:
            raise ValueError(f"the per-curve arguments {list(self._names)} list different "
                             f"numbers of curves: {[len(c) for c in counts]}")
        # One bucket per distinct combination of sizes: its rows and, per argument, the
        # gather index of its (B_k, n) rectangular block.
        keys = torch.stack(counts, -1).cpu()
        # Per-curve closed flags (a list) split buckets too: each bucket is open or closed.
        flags = self._closed_flags(self._options, keys.shape[0])
        if flags is not None:
            keys = torch.cat([keys, flags.unsqueeze(-1)], -1)
        if self._shared:
            keys = torch.cat([keys] + [self._value_ids(name, *packed[name], keys[:, j])
                                       for j, name in enumerate(self._names)
                                       if name in self._shared], -1)
        self._bucket_options = []
        distinct, which = torch.unique(keys, dim=0, return_inverse=True)
        self._buckets = len(distinct)
        for k in range(self._buckets):
            rows = torch.nonzero(which == k).squeeze(-1).to(counts[0].device)
            self.register_buffer(f"bucket{k}_rows", rows)
            for j, name in enumerate(self._names):
                n = int(distinct[k, j])
                start = getattr(self, f"{name}_offsets")[rows].unsqueeze(-1)
                index = start + torch.arange(n, device=rows.device)
                self.register_buffer(f"bucket{k}_{name}", index)
            options = dict(self._options)
            if flags is not None:
                options["closed"] = bool(distinct[k, len(self._names)])   # the flags column
            self._bucket_options.append(options)
        self.register_buffer("_order", torch.cat([getattr(self, f"bucket{k}_rows")
                                                  for k in range(self._buckets)]))
        self.register_buffer("_inverse", torch.argsort(self._order))
        self._check_buckets()

    # ------------------------------------------------------------------ construction
    @staticmethod
    def per_curve_arguments(family: type) -> tuple[tuple[str, int], ...]:
        """``(name, row ndim)`` of the family's per-curve arguments, from ``family.RAGGED``."""
        return getattr(family, "RAGGED", ())

    @classmethod
    def from_call(cls, family: type, args: tuple, kwargs: dict) -> RaggedCurve:
        """The ragged batch of the call ``family.ragged(*args, **kwargs)``: the arguments of
        ``family``'s constructor, with per-curve lists for its per-curve arguments."""
        spec = cls.per_curve_arguments(family)
        if not spec:
            raise TypeError(f"{family.__name__} does not take ragged batches")
        bound = inspect.signature(family.__init__).bind(None, *args, **kwargs)
        arguments = dict(bound.arguments)
        arguments.pop(next(iter(arguments)))                  # self
        first = arguments.get(spec[0][0])
        if not _is_ragged(first):
            raise TypeError(f"{spec[0][0]} of {family.__name__}.ragged(...) must be a list of "
                            f"per-curve tensors (n_b, ...), got {type(first).__name__}; one "
                            f"tensor (*batch, n, D) is a rectangular batch: "
                            f"{family.__name__}(...)")
        packed = {}
        for name, ndim in spec:
            value = arguments.pop(name, None)
            if value is None:
                continue
            if not _is_ragged(value):
                raise TypeError(f"{name} must be a list of per-curve tensors like "
                                f"{spec[0][0]}, got {type(value).__name__}")
            packed[name] = _pack(name, value, ndim)
        learnable = arguments.pop("learnable", False)
        return cls(family, packed, arguments, learnable)

    @staticmethod
    def _closed_flags(options: dict, count: int) -> Tensor | None:
        """Per-curve ``closed`` flags ``(B,)`` when ``closed`` is a list, else None."""
        closed = options.get("closed")
        if not isinstance(closed, (list, tuple)):
            return None
        if len(closed) != count or not all(isinstance(c, bool) for c in closed):
            raise ValueError(f"closed must be a bool or a list of {count} bools (one per "
                             f"curve), got {closed!r}")
        return torch.tensor(closed, dtype=torch.int64)

    @staticmethod
    def _value_ids(name: str, values: Tensor, offsets: Tensor, counts: Tensor) -> Tensor:
        """``(B, 1)`` ids that are equal for two curves exactly when their rows of ``name``
        are (among curves with as many rows; a loop over the distinct counts)."""
        values, offsets = values.detach().cpu(), offsets.cpu()
        ids = torch.zeros(counts.shape[0], 1, dtype=torch.int64)
        for n in torch.unique(counts).tolist():
            rows = torch.nonzero(counts == n).squeeze(-1)
            index = offsets[rows].unsqueeze(-1) + torch.arange(n)
            ids[rows, 0] = torch.unique(values[index], dim=0, return_inverse=True)[1]
        return ids

    @classmethod
    def from_packed(cls, family: type, values, offsets, *, learnable: bool = False,
                    **options) -> RaggedCurve:
        """A ragged batch from packed rows ``values`` and ``offsets`` ``(B + 1,)``; other
        per-curve arguments (e.g. Hermite's ``tangents``) as ``name=(values, offsets)``."""
        spec = cls.per_curve_arguments(family)
        if not spec:
            raise TypeError(f"{family.__name__} does not take ragged batches")
        packed = {spec[0][0]: _check_packed(spec[0][0], values, offsets, spec[0][1])}
        for name, ndim in spec[1:]:
            if isinstance(options.get(name), tuple) and len(options[name]) == 2:
                packed[name] = _check_packed(name, *options.pop(name), ndim)
        return cls(family, packed, options, learnable)

    # ------------------------------------------------------------------ the buckets
    def _check_buckets(self) -> None:
        """Build every bucket once, so that bad data fail here, not at first use, with the
        family's own error for the first bad curve (its shapes, not the bucket's stacked
        ones), named by its index in the batch."""
        for k in range(self._buckets):
            try:
                self.bucket_part(k)
            except (ValueError, TypeError) as err:
                for i in getattr(self, f"bucket{k}_rows").tolist():
                    try:
                        self.curve(i)
                    except (ValueError, TypeError) as alone:
                        raise type(alone)(f"curve {i} of the ragged batch: {alone}") from err
                raise                            # (no curve fails alone: the bucket's error)

    def buckets(self) -> list[tuple[Tensor, Curve]]:
        """``[(rows, curve)]``: each bucket's batch rows ``(B_k,)`` and its rectangular
        curve of batch ``(B_k,)``, gathered from the packed data (gradients flow back)."""
        out = []
        for k in range(self._buckets):
            data = {name: getattr(self, name)[getattr(self, f"bucket{k}_{name}")]
                    for name in self._names}
            for name in self._shared:                 # equal rows: the bucket's one row
                data[name] = data[name][0]
            out.append((getattr(self, f"bucket{k}_rows"),
                        self.family(**data, **self._bucket_options[k])))
        return out

    def bucket_part(self, k: int, index: Tensor | None = None) -> Curve:
        """Curves ``index`` (positions within bucket ``k``, ``(n,)``; by default all) of
        bucket ``k`` as one rectangular curve of batch ``(n,)``, gathered from the packed
        data (gradients flow back): for tables that split a bucket by how hard its curves
        are."""
        data = {name: getattr(self, name)[getattr(self, f"bucket{k}_{name}") if index is None
                                          else getattr(self, f"bucket{k}_{name}")[index]]
                for name in self._names}
        for name in self._shared:
            data[name] = data[name][0]
        return self.family(**data, **self._bucket_options[k])

    def bucket_rows(self) -> list[Tensor]:
        """Each bucket's batch rows ``(B_k,)``, in bucket order."""
        return [getattr(self, f"bucket{k}_rows") for k in range(self._buckets)]

    def combine(self, parts: Sequence[Tensor], dim: int = 0) -> Tensor:
        """Put per-bucket results (each with its bucket's rows along ``dim``) back in the
        batch's order."""
        return torch.cat(list(parts), dim).index_select(dim, self._inverse)

    def map(self, fn: Callable[[Curve, Tensor], Tensor], x: Tensor | None = None,
            shared: bool = True, dim: int = 0) -> Tensor:
        """``fn(bucket_curve, x_k)`` over the buckets, combined along batch dimension ``dim``.

        ``x`` is passed whole when ``shared`` (e.g. ``(N,)`` targets) and else split by rows
        along ``dim``."""
        return self.combine(over_buckets(self.buckets(), fn, x, dim=dim, shared=shared), dim)

    def curve(self, i: int) -> Curve:
        """Curve ``i`` of the batch alone, as its family (batch shape ``()``)."""
        b = self.batch_shape[0]
        if not -b <= i < b:
            raise IndexError(f"curve index {i} out of range for a batch of {b}")
        i %= b
        data = {}
        for name in self._names:
            off = getattr(self, f"{name}_offsets")
            data[name] = getattr(self, name)[int(off[i]):int(off[i + 1])]
        options = dict(self._options)
        if isinstance(options.get("closed"), (list, tuple)):
            options["closed"] = options["closed"][i]
        return self.family(**data, **options)

    def __len__(self) -> int:
        """``B``, the number of curves."""
        return self.batch_shape[0]

    def __getitem__(self, i: int) -> Curve:
        """Curve ``i`` alone (an integer: ``int``, a NumPy integer or a 0-d integer tensor;
        see [`curve`][torcharc.RaggedCurve.curve]).

        Raises:
            TypeError: a bool, float, slice or any other index.
            IndexError: ``i`` outside ``[-B, B)``.
        """
        # Any integer scalar (numpy's, a 0-d integer tensor) indexes; bools and slices not.
        if isinstance(i, (bool, np.bool_)) or (isinstance(i, Tensor) and (
                i.dtype == torch.bool or i.is_floating_point() or i.ndim)):
            raise TypeError(f"a ragged batch is indexed by an int (one curve), got "
                            f"{type(i).__name__}")
        try:
            i = operator.index(i)
        except TypeError:
            raise TypeError(f"a ragged batch is indexed by an int (one curve), got "
                            f"{type(i).__name__}") from None
        return self.curve(i)

    def __iter__(self):
        """The curves of the batch one by one, each alone (as
        [`curve`][torcharc.RaggedCurve.curve] gives them)."""
        return (self.curve(i) for i in range(len(self)))

    # ------------------------------------------------------------------ the Curve protocol
    @property
    def _reference(self) -> Tensor:
        return getattr(self, self._names[0])

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size([getattr(self, f"{self._names[0]}_offsets").shape[0] - 1])

    @property
    def dim(self) -> int:
        return self._reference.shape[-1]

    @property
    def dtype(self) -> torch.dtype:
        return self._reference.dtype

    @property
    def device(self) -> torch.device:
        return self._reference.device

    @property
    def closed(self) -> bool:
        """Whether every curve of the batch is closed (``closed`` may be a per-curve list)."""
        closed = self._options.get("closed", False)
        return all(closed) if isinstance(closed, (list, tuple)) else bool(closed)

    @property
    def num_segments(self) -> Tensor:
        """Pieces of every curve ``(B,)`` (int64)."""
        return self.map(lambda c, _: torch.full(c.batch_shape, c.breakpoints.shape[-1] - 1,
                                                dtype=torch.int64, device=self.device))

    @property
    def breakpoints(self) -> Tensor:
        """``(B, K_max + 1)``: each curve's breakpoints, padded with 1.0 (zero-width pieces)."""
        parts = [(rows, c.breakpoints) for rows, c in self.buckets()]
        width = max(b.shape[-1] for _, b in parts)
        padded = []
        for rows, b in parts:
            b = b.expand(rows.shape[0], b.shape[-1])
            padded.append(torch.cat([b, b.new_ones(rows.shape[0], width - b.shape[-1])], -1))
        return self.combine(padded)

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        # t is (N,) shared, or (..., B, N); results are (..., B, N, D).
        parts = over_buckets(self.buckets(), lambda c, tk: c.derivatives(tk, order), t)
        return [self.combine([p[j] for p in parts], -3) for j in range(order + 1)]

    def extra_repr(self) -> str:
        return (f"family={self.family.__name__}, batch_shape={tuple(self.batch_shape)}, "
                f"dim={self.dim}, buckets={self._buckets}")


def is_ragged(curve) -> bool:
    return isinstance(curve, RaggedCurve)
