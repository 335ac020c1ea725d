"""Where a table's knots go: the layout of its intervals, and the measurements behind it.

A table interval is measured by sampling the speed at Gauss–Legendre nodes (and at its
ends): its length, its end speeds and an estimate of its interpolation error. Three layouts
start from those measurements:

- **refined to a tolerance** (`TableLayout._refine`, the default table): one measurement
  predicts the parts each interval needs, laid out in one go (each curve with its own,
  narrower curves padded with free slots); intervals the prediction missed are split again
  in rounds, equal parts or graded towards a slow end, until every interval is within its
  budget;
- **fixed capacity** (`TableLayout._refine_fixed`, the same table under ``torch.compile``):
  shapes that follow from the curve's alone, two equidistributing passes and fixed rounds
  that split each curve's worst intervals;
- **fixed size** (`TableLayout._layout`): ``size`` intervals where a coarse measurement puts
  the error, in one pass.

`TableLayout` is the part of [`ArcLengthTable`][torcharc.ArcLengthTable] that does this; the
table module holds the buffers and the lookups, `interpolant` and `hermite` the
interpolants.
"""

from __future__ import annotations

import math
import warnings

import torch

from .._math import blocks, cached, rows_at
from . import interpolant as gauss_series
from .gauss import gauss_legendre, speed_at_intervals, speed_at_real_intervals
from .hermite import slope_ratios
from .pieces import piece_grid
from .quadrature import lost
from .subdivide import cut_fraction, parts_needed, subdivide
from .zero_layout import layout_from_zeros, piece_lengths, speed_zeros

Tensor = torch.Tensor

# Gauss–Legendre points per table interval. Refined intervals are short next to the speed's
# variation, where 6 points (exact for degree 11) integrate to rounding level.
_NODES = 6

# The error control samples the interpolant's error e(x) = s(t̂(x)) - s_0 - x·h at
# x = j/8, j = 1..7: enough points that no shape of e (symmetric, antisymmetric, or skewed by
# the slope limiter) hides its peak between them (the largest sample is within 3 % of the
# peak for the Hermite error x²(1-x)²·(a + b·x + c·x²)).
_CHECK_POINTS = 7

# Each interval's estimated error must stay under this fraction of tol·L: the samples may
# miss the peak by a few per cent, and the knots' s_k carry their own (tiny) error.
_MARGIN = 0.8

# A fixed-size table measures its pieces in this many equal parts first, then lays out its
# `size` intervals from the errors measured.
_COARSE_PARTS = 4
_MAX_ROUNDS = 30

# A refinement round splits an interval geometrically towards its slow end when the speed
# there is under this fraction of the speed at its other end, into this many parts (widths
# 2^-k: that many halvings at once); any other interval into 2 to this many equal parts.
_SLOW_END = 0.1
_GRADED_PARTS = 8
_SLOW_SAFETY = 10.0
# The first round's most equal parts of an interval (the first measurement's prediction).
_FIRST_PARTS = 64

# Under torch.compile a tolerance-driven table has a fixed capacity: this many intervals per
# piece of the curve's breakpoints, laid out in two passes, then this many rounds that each
# split a curve's `compiled_splits` worst intervals (see `TableLayout._refine_fixed`).
_COMPILED_PER_PIECE = 16
_COMPILED_ROUNDS = 3
_COMPILED_COARSE = 2


def compiled_splits(pieces: int) -> int:
    """Intervals per curve that each fixed-shape refinement round splits: one per two
    pieces of the curve's breakpoints, at least 4."""
    return max(4, pieces // 2)


def error_budget(lengths: Tensor, tol: float, res: Tensor, relative: bool = False) -> Tensor:
    """Each interval's error budget ``(*batch, 1)`` from the intervals' lengths
    ``(*batch, I)``: ``0.8·tol·L``, never below the curve's resolution ``res``
    ``(*batch, 1)``, and infinite for a curve lost in rounding (not refined).

    ``relative`` (a ``"gauss"`` table): also at most ``sqrt(tol)·h_k`` per interval
    ``(*batch, I)``. Its ``s(y)`` errs by the series' error, but its length (a Gauss–Legendre
    sum) by about that error squared over ``h_k``, at most ``tol·h_k``, and lengths add up
    along the curve: held so, they add up to at most ``tol·L`` however many intervals a
    long spline has."""
    L = lengths.sum(-1, keepdim=True)
    budget = _MARGIN * tol * L.abs()
    if relative:
        budget = torch.minimum(budget, math.sqrt(tol) * lengths.abs())
    budget = torch.maximum(budget, res)
    return torch.where(lost(L, res), torch.full_like(budget, torch.inf), budget)


@cached(maxsize=8)


def _length_picks(nodes: int, dtype: torch.dtype, device: torch.device,
                  grad: bool) -> Tensor:
    """``(nodes + 2, 3)``: an interval's samples (start, Gauss–Legendre nodes, end) times it
    give its start speed, its length over the width, and its end speed. One product, whose
    gradient is one product too (slices of the samples would each make a full-size one).
    (``grad``: whether the caller records gradients; one made without may be an inference
    tensor, which autograd cannot save.)"""
    _, w = gauss_legendre(nodes, dtype, device)
    picks = torch.zeros(nodes + 2, 3, dtype=dtype, device=device)
    picks[0, 0] = picks[-1, 2] = 1.0
    picks[1:-1, 1] = w
    return picks


@cached(maxsize=8)


def _check_maps(dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor, Tensor]:
    """Linear maps from an interval's 8 speed samples to its error checks.

    The samples sit at ``y = 0``, the 6 Gauss–Legendre nodes and ``y = 1`` (``y`` the local
    parameter); ``p`` is the degree-7 polynomial through them. Returns ``y_j = j/8``
    (``j = 1..7``), ``S`` ``(8, 8)`` with ``v @ S = (∫_0^{y_j} p, ..., ∫_0^1 p)`` and ``V``
    ``(8, 7)`` with ``v @ V = p(y_j)``. Built in float64 (in ``z = 2y - 1`` the monomials are
    well conditioned at degree 7), then cast.
    """
    x, _ = gauss_legendre(_NODES, torch.float64, torch.device("cpu"))
    nodes = torch.cat([x.new_zeros(1), x, x.new_ones(1)])
    k = torch.arange(nodes.numel(), dtype=torch.float64)
    coef = torch.linalg.inv((2 * nodes - 1).unsqueeze(-1) ** k)       # Lagrange, (powers, 8)
    y = torch.arange(1, _CHECK_POINTS + 1, dtype=torch.float64) / (_CHECK_POINTS + 1)
    ends = torch.cat([y, y.new_ones(1)])
    z = (2 * ends - 1).unsqueeze(-1)
    # ∫_0^y z^k dy = (z^(k+1) - (-1)^(k+1)) / (2(k+1)), z = 2y - 1.
    integrals = (z ** (k + 1) - (-1.0) ** (k + 1)) / (2 * (k + 1))   # (8 ends, powers)
    S = (integrals @ coef).T                                          # (8 samples, 8 ends)
    V = ((2 * y - 1).unsqueeze(-1) ** k @ coef).T                     # (8 samples, 7)
    return tuple(c.to(dtype=dtype, device=device) for c in (y, S, V))


def _cut(lo: Tensor, hi: Tensor, v0: Tensor, v1: Tensor) -> Tensor:
    """The ends ``(*batch, I, G + 1)`` of `_GRADED_PARTS` = G parts of every interval
    ``[lo, hi]`` ``(*batch, I)`` with speeds ``v0``, ``v1`` near its ends: widths ``2^-k``
    towards an end slower than `_SLOW_END` of the other (a near-cusp), else equal."""
    k = torch.arange(_GRADED_PARTS + 1, dtype=lo.dtype, device=lo.device)
    cut = cut_fraction(k, k.new_tensor(float(_GRADED_PARTS)), _grading(v0, v1).unsqueeze(-1))
    return lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * cut


def _slow_end(v0: Tensor, v1: Tensor) -> Tensor:
    """Whether intervals with speeds ``v0``, ``v1`` near their ends sit next to a slow
    point: the speed at one end under `_SLOW_END` of the other's."""
    return torch.minimum(v0, v1) < _SLOW_END * torch.maximum(v0, v1)


def _grading(v0: Tensor, v1: Tensor, slow: Tensor | None = None) -> Tensor:
    """`cut_fraction`'s grading of intervals with speeds ``v0``, ``v1`` near their ends:
    towards an end slower than `_SLOW_END` of the other (1 the start, 2 the end), else 0
    (``slow``: `_slow_end` of them, if known)."""
    slow = _slow_end(v0, v1) if slow is None else slow
    return torch.where(slow, torch.where(v0 <= v1, 1, 2), 0)


def _pooled(measured: list[Tensor], pool: list[Tensor] | None) -> list[Tensor]:
    """``measured`` (``[lo, hi, h, err, v0, v1, samples]``) with its samples ``(*batch, P,
    n)`` put in ``pool`` and replaced by their indices in it, ``(*batch, P)`` (unchanged
    without a pool)."""
    if pool is None:
        return measured
    v = measured[6]
    start = sum(block.shape[-2] for block in pool)
    pool.append(v)
    index = torch.arange(start, start + v.shape[-2], device=v.device)
    return [*measured[:6], index.expand(v.shape[:-1]).contiguous()]


class TableLayout:
    """The layout half of [`ArcLengthTable`][torcharc.ArcLengthTable]: measuring intervals and
    placing knots. Uses the table's ``curve``, ``interpolation``, ``resolution`` and
    ``_gauss_nodes`` (a ``"gauss"`` table's Gauss–Legendre nodes per interval)."""

    def _start_size(self, pieces: int) -> int:
        """Intervals a tolerance-driven table starts from: 8 per piece (Hermite, linear), one
        per piece for ``"gauss"`` (whose intervals resolve a smooth piece whole)."""
        return pieces if self.interpolation == "gauss" else 8 * pieces

    def _first_layout(self, curve, edges: Tensor, tol: float, max_size: int) -> Tensor | None:
        """Knots ``(*batch, K + 1)`` a ``"gauss"`` table's refinement starts from where its
        pieces' speed zeros have a closed form (`zero_layout`): the intervals they predict,
        checked and mended by `_refine`. ``None`` otherwise (the start is then one interval
        per piece, and the first measurement predicts)."""
        # (Only plane cubics have closed-form zeros here: the degree says so before the
        # velocity is made.)
        if (self.interpolation != "gauss" or curve.dim != 2 or not edges.numel()
                or getattr(curve, "degree", 3) != 3):
            return None
        with torch.no_grad():
            q = curve._velocity_polynomial(edges[..., :-1], edges[..., 1:])
            zeros = None if q is None else speed_zeros(q)
            if zeros is None:
                return None
            return layout_from_zeros(edges, *zeros, piece_lengths(q, edges), tol,
                                     self._gauss_nodes, max_size,
                                     margin=_MARGIN, slow_safety=_SLOW_SAFETY)

    def _order(self) -> int:
        """The error falls about as ``h^order`` when an interval is split."""
        if self.interpolation == "gauss":
            return gauss_series.order(self._gauss_nodes)
        return 2 if self.interpolation == "linear" else 4

    def _measure(self, lo: Tensor, hi: Tensor, exact: bool = True,
                 curve=None) -> tuple[Tensor, ...]:
        """Length, estimated spacing error and both end speeds of every interval, each
        ``(*batch, I)`` from interval ends ``(*batch, I)``.

        The speeds are sampled at ``lo``, at the 6 Gauss–Legendre nodes and just inside
        ``hi`` (see `_errors`), in blocks of a few MB
        along the intervals: the dozen temporaries per block then stay in cache.
        ``curve``: rows of the table's curve to measure instead (see `_measured_rows`).
        """
        curve = self.curve if curve is None else curve
        if self.interpolation == "gauss":
            x, _ = gauss_legendre(self._gauss_nodes, lo.dtype, lo.device)
            v = speed_at_intervals(curve, lo, hi, x)
            h, err = gauss_series.lengths_and_errors(v, hi - lo)
            # (The speeds at the nodes nearest the ends stand for the end speeds: a
            # refinement compares them, a build samples again.)
            return h, err, v[..., 0], v[..., -1]
        return self._sampled(lo, hi, lambda a, b, v: (*self._errors(a, b, v, exact),
                                                      v[..., 0], v[..., -1]), curve)

    def _lengths_and_speeds(self, lo: Tensor, hi: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Length (6-point Gauss–Legendre) and both end speeds of every interval, each
        ``(*batch, I)``: the same samples as `_measure` without the error estimate (the
        differentiable pass of a build)."""
        picks = _length_picks(_NODES, lo.dtype, lo.device, torch.is_grad_enabled())

        def reduce(a, b, v):
            v0, length, v1 = torch.matmul(v, picks).unbind(-1)
            return length * (b - a), v0, v1

        return self._sampled(lo, hi, reduce)

    def _sampled(self, lo: Tensor, hi: Tensor, reduce, curve=None) -> tuple[Tensor, ...]:
        """``reduce(lo, hi, v)`` over blocks of intervals, ``v`` ``(*block, 8)`` the speeds at
        ``lo``, the 6 Gauss–Legendre nodes and at ``hi`` from inside the interval; results
        concatenated."""
        curve = self.curve if curve is None else curve
        x, _ = gauss_legendre(_NODES, lo.dtype, lo.device)
        y = torch.cat([x.new_zeros(1), x, x.new_ones(1)])
        count = lo.shape[-1]
        rows = lo.numel() // max(1, count)
        step = blocks(count, rows, (_NODES + 2) * (curve.dim + 6) * 8)
        parts = []
        for a, b in zip(lo.split(step, -1), hi.split(step, -1), strict=True):
            parts.append(reduce(a, b, speed_at_intervals(curve, a, b, y)))
        if len(parts) == 1:
            return parts[0]
        return tuple(torch.cat(p, -1) for p in zip(*parts, strict=True))

    def _errors(self, lo: Tensor, hi: Tensor, v: Tensor,
                exact: bool = True) -> tuple[Tensor, Tensor]:
        """Length ``h`` (6-point Gauss–Legendre) and estimated spacing error of every interval.

        With ``p`` the degree-7 polynomial through the 8 speed samples (exact to rounding
        where the 6-point rule is: its error falls as ``Δt^8``, the interpolant's as
        ``Δt^4``), the points ``y_j = j/8`` (``j = 1..7``) of the interval have
        ``s_j - s_0 = Δt·∫_0^{y_j} p``; the interpolant maps their fraction
        ``x_j = (s_j - s_0)/h`` to ``t̂(x_j)``, which misses ``y_j`` by ``δ_j``, a spacing
        error of ``p(y_j)·δ_j·Δt`` (to first order in ``δ``). The estimate is the largest,
        and at least the gap between ``Δt·∫_0^1 p`` and ``h`` (a sign that 8 samples do not
        resolve the speed). Two small matrix products and a few operations per point.
        Shapes: ``lo``, ``hi`` ``(*batch, I)``, ``v`` ``(*batch, I, 8)``.
        """
        # The error is a difference of nearly equal fractions: float64 where it decides
        # refinement to tolerances near float32's epsilon; a layout (``exact=False``) only
        # compares errors of 1e-3..1e-6 with each other.
        work = torch.float64 if exact else v.dtype
        _, w = gauss_legendre(_NODES, v.dtype, v.device)
        dt = hi - lo
        h = torch.matmul(v[..., 1:-1], w) * dt
        y, S, V = _check_maps(work, v.device)
        vw, dtw, hw = v.to(work), dt.to(work).unsqueeze(-1), h.to(work).unsqueeze(-1)
        sj = torch.matmul(vw, S) * dtw                                    # (*batch, I, 8)
        pj = torch.matmul(vw, V)                                          # (*batch, I, 7)
        x = sj[..., :-1] / torch.where(hw > 0, hw, torch.ones_like(hw))
        if self.interpolation == "linear":
            y_hat = x
        else:
            r0, r1 = slope_ratios(hw, dtw, vw[..., :1], vw[..., -1:])
            y_hat = x * (r0 + x * ((3 - 2 * r0 - r1) + x * (r0 + r1 - 2)))
        e = (pj * (y_hat - y)).abs().amax(-1) * dtw.squeeze(-1)
        err = torch.maximum(e, (sj[..., -1] - hw.squeeze(-1)).abs())
        return h, err.to(v.dtype)

    def _refine(self, knots: Tensor, tol: float,
                max_size: int) -> tuple[Tensor, ...]:
        """Place knots until every interval's estimated spacing error is ``<= tol·L``.

        The first measurement predicts, per interval, how many equal parts bring its error
        under the budget (the error falls as ``h^order``; up to `_FIRST_PARTS` parts, graded
        towards a slow end); the parts are laid out in one round, each curve with the parts
        it needs and the batch's narrower curves padded with free (zero-width) slots.
        Intervals the prediction missed are split again in further rounds. Every round
        (`_split_missed`) measures only the new intervals (each interval's error depends on
        its own samples alone: the intervals kept and the free slots are not measured
        again) and puts them in the curve's free slots first: the batch widens by the most
        any one curve still needs, not by the sum of every curve's needs.

        A ``"gauss"`` table keeps the speed samples of its intervals (taken in the caller's
        autograd mode: the build uses them, instead of sampling the final knots again).

        Returns the knots, and the lengths and both end speeds of their intervals (for the
        build), each ``(*batch, K)``, and for a ``"gauss"`` table the samples
        ``(*batch, K, n)`` (else ``None``).
        """
        order = self._order()
        keep = self.interpolation == "gauss"
        if keep:
            measure = self._measure_kept
        else:
            def measure(a, b, curve=None):
                with torch.no_grad():
                    return self._measure(a, b, curve=curve)
        lo, hi = knots[..., :-1], knots[..., 1:]
        # A "gauss" table's samples stay where they were measured (the pool); the rounds
        # move their indices, and one gather takes the final intervals' samples (its
        # backward is one scatter, not a copy of every round's samples).
        pool: list[Tensor] | None = [] if keep else None
        state = _pooled([lo, hi, *measure(lo, hi)], pool)
        # What a free slot holds: the zero-width interval at t = 1, measured (when a round
        # first adds columns).
        fill: list[Tensor] = []
        for round_ in range(_MAX_ROUNDS):
            with torch.no_grad():
                budget = error_budget(state[2], tol, self.resolution.unsqueeze(-1), keep)
            # The first round lays out what the first measurement predicts (up to
            # `_FIRST_PARTS` equal parts an interval); later ones mend what it missed.
            most = _FIRST_PARTS if round_ == 0 else _GRADED_PARTS
            if self._split_missed(state, fill, budget, order, max_size, tol, measure, most,
                                  pool):
                break
        else:
            budget = None                       # (the last round changed the intervals)
        self._error_ratio(state, tol, keep, budget)
        if round_ == 0 and budget is not None:
            # Nothing was split (the first layout sufficed): the intervals are the knots'
            # own, in order, and their samples the pool's first block.
            lo, hi, h, _, v0, v1 = state[:6]
            samples = pool[0] if keep else None
            return torch.cat([lo, hi[..., -1:]], -1), h, v0, v1, samples
        return self._sorted(state, keep, pool)

    def _error_ratio(self, state: list[Tensor], tol: float, keep: bool,
                     budget: Tensor | None = None) -> None:
        """Keep each curve's largest estimated interval error over its budget, ``(*batch,)``,
        as the buffer ``error_ratio`` (``budget``: the intervals' budget, if known)."""
        with torch.no_grad():
            if budget is None:
                budget = error_budget(state[2], tol, self.resolution.unsqueeze(-1), keep)
            self.register_buffer("error_ratio", self._over_budget(state, budget).amax(-1))

    def _refine_fixed(self, edges: Tensor, tol: float,
                      width: int | None = None) -> tuple[Tensor, ...]:
        """`_refine` with shapes that follow from the curve's alone (under
        ``torch.compile``: one graph, no value read back, no recompile as the curves change).

        Every curve gets the same width: ``width`` (a given ``max_size``) or
        `_COMPILED_PER_PIECE` intervals per piece of its breakpoints plus what the rounds
        add. The smooth pieces are measured whole, laid out in a coarse grid (parts graded
        towards a slow end, else equal), which is measured and laid out again in the
        capacity (both times the parts equidistribute the predicted ``h^order`` error);
        then `_COMPILED_ROUNDS` rounds each split a curve's `compiled_splits` worst
        intervals into `_GRADED_PARTS` parts (graded towards a slow end, as `_split_missed`
        does; an interval already within its budget keeps its width and its parts are free
        slots at ``t = 1``). Each interval's error is estimated as in `_refine`; what the
        capacity leaves over budget stays, and ``error_ratio`` says by how much (an eager
        build of the same curves refines on, and warns where it must stop)."""
        order = self._order()
        keep = self.interpolation == "gauss"
        measure = self._measure_kept if keep else torch.no_grad()(self._measure)
        res = self.resolution.unsqueeze(-1)
        pieces = self.curve.breakpoints.shape[-1] - 1
        splits = compiled_splits(pieces)
        grow = _COMPILED_ROUNDS * splits * (_GRADED_PARTS - 1)
        real = edges.shape[-1] - 1
        if width is None:
            width = _COMPILED_PER_PIECE * pieces + grow
        capacity = max(real, width - grow)
        with torch.no_grad():
            # Two passes: the pieces' errors lay out a coarse grid (graded towards a slow
            # end, where equal parts would waste the capacity), whose errors, a far better
            # prediction, lay out the capacity.
            _, err, v0, v1 = self._measure(edges[..., :-1], edges[..., 1:])
            coarse = max(real, capacity // _COMPILED_COARSE)
            knots = subdivide(edges, err, None, coarse, order, total=coarse,
                              graded=_grading(v0, v1))
            _, err, _, _ = self._measure(knots[..., :-1], knots[..., 1:])
            knots = subdivide(knots, err, None, capacity, order, total=capacity)
        lo, hi = knots[..., :-1], knots[..., 1:]
        state = [lo, hi, *measure(lo, hi)]
        for _ in range(_COMPILED_ROUNDS):
            with torch.no_grad():
                budget = error_budget(state[2], tol, res, keep)
                new_lo, new_hi, worst = self._worst_parts(state, budget, splits)
            measured = [new_lo, new_hi, *measure(new_lo, new_hi)]
            # Each split interval's first part takes its place; the others are new columns.
            axis = new_lo.ndim - 1
            for k, (old, new) in enumerate(zip(state, measured, strict=True)):
                at = worst
                if old.ndim > worst.ndim:                     # the samples, (*batch, W, n)
                    at = worst.unsqueeze(-1).expand(*worst.shape, old.shape[-1])
                state[k] = torch.cat([old.scatter(axis, at, new.narrow(axis, 0, splits)),
                                      new.narrow(axis, splits, new.shape[axis] - splits)],
                                     axis)
        self._error_ratio(state, tol, keep)
        return self._sorted(state, keep)

    def _over_budget(self, state: list[Tensor], budget: Tensor) -> Tensor:
        """Each interval's estimated error over its budget ``(*batch, W)`` (held to a tenth
        next to a slow end by a ``"gauss"`` table, see `_missed_parts`)."""
        _, _, _, err, v0, v1 = state[:6]
        if self.interpolation == "gauss":
            err = torch.where(_slow_end(v0, v1), _SLOW_SAFETY * err, err)
        return err / budget.clamp_min(torch.finfo(err.dtype).tiny)

    def _worst_parts(self, state: list[Tensor], budget: Tensor,
                     splits: int) -> tuple[Tensor, Tensor, Tensor]:
        """The parts of a fixed-shape round: each curve's ``splits`` intervals furthest over
        their budget, each cut into `_GRADED_PARTS` parts (graded towards a slow end, else
        equal); one within its budget is kept whole (its other parts are free slots at
        ``t = 1``). Returns the parts' ends ``(*batch, splits·G)`` (every interval's first
        part, then the others) and the intervals' indices ``(*batch, splits)``."""
        lo, hi, _, _, v0, v1 = state[:6]
        ratio = self._over_budget(state, budget)
        top, worst = torch.topk(ratio, splits, dim=-1)
        a, b = torch.gather(lo, -1, worst), torch.gather(hi, -1, worst)
        ends = _cut(a, b, torch.gather(v0, -1, worst), torch.gather(v1, -1, worst))
        split = (top > 1).unsqueeze(-1)
        one = torch.ones_like(ends[..., :-1])
        new_lo = torch.where(split, ends[..., :-1], one)
        new_hi = torch.where(split, ends[..., 1:], one)
        # Kept whole: the first part is the interval itself.
        new_lo[..., 0] = torch.where(split[..., 0], new_lo[..., 0], a)
        new_hi[..., 0] = torch.where(split[..., 0], new_hi[..., 0], b)
        parts = (new_lo.movedim(-1, -2), new_hi.movedim(-1, -2))  # (*batch, G, s)
        return (*(p.flatten(-2) for p in parts), worst)

    def _sorted(self, state: list[Tensor], keep: bool,
                pool: list[Tensor] | None = None) -> tuple[Tensor, ...]:
        """The knots, lengths, end speeds (and a ``"gauss"`` table's samples) of the
        intervals ``state`` (in any order) sorted along the curve: what `_refine` returns.
        With a ``pool`` the state holds each interval's index into its samples (`_pooled`)."""
        with torch.no_grad():
            lo, hi = state[:2]
            # Sort by (lo, hi): a zero-width interval [a, a] comes before [a, b].
            order_ = torch.argsort(hi, dim=-1, stable=True)
            order_ = torch.gather(order_, -1, torch.argsort(torch.gather(lo, -1, order_),
                                                            dim=-1, stable=True))
            lo, hi, h, _, v0, v1 = (torch.gather(x, -1, order_) for x in state[:6])
        samples = None
        if keep and pool is not None:
            where_ = torch.gather(state[6], -1, order_)
            v = torch.cat(pool, -2) if len(pool) > 1 else pool[0]
            # Rows of the flattened pool: one index per interval (a gather along -2 would
            # read an expanded index per sample), and its backward one scatter_add.
            rows = v.shape[-2]
            start = torch.arange(0, where_[..., 0].numel() * rows, rows, device=v.device)
            flat = where_ + start.reshape(*where_.shape[:-1], 1)
            samples = rows_at(v.reshape(-1, v.shape[-1]), flat.reshape(-1)).reshape(
                *where_.shape, v.shape[-1])
        elif keep:
            v = state[6]
            samples = torch.gather(v, -2, order_.unsqueeze(-1).expand_as(v))
        return torch.cat([lo, hi[..., -1:]], -1), h, v0, v1, samples

    def _measure_kept(self, lo: Tensor, hi: Tensor, curve=None) -> tuple[Tensor, ...]:
        """`_measure` of a ``"gauss"`` table, plus the speed samples ``(*batch, I, n)``
        themselves, taken in the caller's autograd mode (the rest without gradients)."""
        curve = self.curve if curve is None else curve
        x, _ = gauss_legendre(self._gauss_nodes, lo.dtype, lo.device)
        v = speed_at_real_intervals(curve, lo, hi, x)
        with torch.no_grad():
            vd = v.detach()
            h, err = gauss_series.lengths_and_errors(vd, hi - lo)
            return h, err, vd[..., 0], vd[..., -1], v

    def _split_missed(self, state: list[Tensor], fill: list[Tensor], budget: Tensor,
                      order: int, max_size: int, tol: float, measure,
                      most: int = _GRADED_PARTS, pool: list[Tensor] | None = None) -> bool:
        """One refinement round on ``state = [lo, hi, h, err, v0, v1]`` (each ``(*batch,
        W)``, intervals in any order; updated in place), plus the speed samples
        ``(*batch, W, n)`` of a ``"gauss"`` table: every interval over its ``budget`` is
        split, and the parts measured by ``measure``. Returns whether the table is done
        (nothing over budget, or ``max_size`` reached, with a warning).

        An interval whose speed at one end is under ``_SLOW_END`` of the other's sits next
        to a slow point (a near-cusp: the speed's complex zeros close to that end), where
        equal parts converge only as one halving per round: it is split geometrically
        towards the slow end, into ``_GRADED_PARTS`` parts of widths ``2^-k``, as many
        halvings in one round. Any other is split into the equal parts its error predicts
        (2 to 8). A part goes into a free slot of its curve (a zero-width interval) where
        there is one, else into a new column; the curves that need fewer columns than the
        batch's widest get free slots."""
        with torch.no_grad():
            parts = self._missed_parts(state, budget, order, max_size, tol, most)
        if parts is None:
            return True
        dest, new_lo, new_hi, grow, every_row = parts
        valid = dest < state[0].shape[-1] + grow
        measured = _pooled(self._measured_rows(new_lo, new_hi, valid, measure), pool)
        # (Where every row fills every new column, as a single curve does, the parts
        # overwrite them all and no free slot needs measuring.)
        if grow and not fill and not every_row:
            one = torch.ones_like(new_lo[..., :1])
            fill.extend(_pooled([one, one, *measure(one, one)], pool))
        axis = dest.ndim - 1
        for k, (old, new) in enumerate(zip(state, measured, strict=True)):
            at = dest
            if old.ndim > dest.ndim:                      # the samples, (*batch, W, n)
                at = dest.unsqueeze(-1).expand(*dest.shape, old.shape[-1])
            # The new columns hold free slots, then one that takes the parts not kept.
            extra = [old.narrow(axis, 0, 1)]
            if grow:
                shape = (*old.shape[:axis], grow, *old.shape[axis + 1:])
                extra.insert(0, (fill[k] if fill else old.narrow(axis, 0, 1)).expand(shape))
            # (In place into the fresh concatenation: one copy of the state per round.)
            wide = torch.cat([old, *extra], axis).scatter_(axis, at, new)
            state[k] = wide.narrow(axis, 0, wide.shape[axis] - 1)
        return False

    def _measured_rows(self, lo: Tensor, hi: Tensor, valid: Tensor, measure) -> list[Tensor]:
        """``[lo, hi, *measure(lo, hi)]`` for a round's parts ``(B, P)``, measured only where
        ``valid`` ``(B, P)`` (the other parts are placeholders, never kept) when the table
        can gather rows of its curve (``_select_rows``: a ragged batch's buckets) and
        that saves half the samples: each part is measured on its own row of a curve
        gathered with one row per part. A round that splits one curve's near-cusp then
        costs that curve's parts, not the batch's rows times the most parts of any."""
        select = getattr(self, "_select_rows", None)
        if select is None or lo.ndim != 2:
            return [lo, hi, *measure(lo, hi)]
        row, col = torch.nonzero(valid, as_tuple=True)
        if 2 * row.numel() >= valid.numel() or row.numel() == 0:
            return [lo, hi, *measure(lo, hi)]
        some = measure(lo[row, col].unsqueeze(-1), hi[row, col].unsqueeze(-1),
                       curve=select(row))
        out = [lo, hi]
        for part in some:
            full = part.new_zeros((*lo.shape, *part.shape[2:]))
            out.append(full.index_put((row, col), part[:, 0]))
        return out

    def _missed_parts(self, state, budget, order, max_size, tol, most=_GRADED_PARTS):
        """The round's new intervals ``(new_lo, new_hi)`` ``(*batch, P)``, where each goes
        (``dest``), how many columns the batch grows by and whether every row fills all of
        them; ``None`` when done."""
        lo, hi, h, err, v0, v1 = state[:6]
        slow = _slow_end(v0, v1)
        if self.interpolation == "gauss":
            # Next to a slow end the series' last coefficients underestimate its error (by
            # 2.5x on a random spline's near-cusp): there it is held to a tenth.
            err = torch.where(slow, _SLOW_SAFETY * err, err)
        bad = err > budget
        if not bool(bad.any()):
            return None
        equal = parts_needed(err, budget, order).clamp(2, most)
        parts = torch.where(bad, torch.where(slow, _GRADED_PARTS, equal),
                            torch.zeros_like(equal)).long()
        ends = torch.cumsum(parts, -1)
        free = (hi <= lo) & ~bad
        # New intervals beyond each split's first part, against the free slots.
        extra = ends[..., -1] - bad.sum(-1)
        width = lo.shape[-1]
        free_count = free.sum(-1)
        columns = (extra - free_count).clamp_min(0)
        produced, grow, least, any_free = (int(x) for x in torch.stack(
            [ends[..., -1].max(), columns.max(), columns.min(), free_count.max()]).tolist())
        if produced == 0:
            return None
        if width + grow > max_size:
            worst = (err / budget.clamp_min(torch.finfo(err.dtype).tiny)).max().item()
            warnings.warn(f"ArcLengthTable stopped at max_size={max_size} intervals with a "
                          f"spacing error {worst:.1f}x the tolerance {tol:.1e}; raise "
                          f"max_size or loosen tol", RuntimeWarning, stacklevel=5)
            return None
        # The parts: j-th of its row, from interval i, its q-th of n.
        j = torch.arange(produced, device=lo.device).expand(*lo.shape[:-1], produced)
        valid = j < ends[..., -1:]
        i = torch.searchsorted(ends, j.contiguous(), right=True).clamp_max(width - 1)
        n = torch.gather(parts, -1, i).clamp_min(1)
        q = j - torch.gather(ends, -1, i) + n
        a, b = torch.gather(lo, -1, i), torch.gather(hi, -1, i)
        grading = torch.gather(_grading(v0, v1, slow), -1, i)
        # Both ends of every part at once: its q-th and (q+1)-th cuts of n.
        cuts = torch.stack([q, q + 1]).to(a.dtype)
        ends_ = a + (b - a) * cut_fraction(cuts, n.to(a.dtype), grading)
        one = torch.ones_like(a)
        new_lo = torch.where(valid, torch.where(q > 0, ends_[0], a), one)
        new_hi = torch.where(valid, torch.where(q + 1 < n, ends_[1], b), one)
        # Destinations: a first part replaces its interval; the e-th other part of a row
        # takes the row's e-th free slot, then the columns added after the last.
        later = valid & (q > 0)
        e = torch.cumsum(later.long(), -1) - 1
        if any_free:
            slots = torch.argsort((~free).to(torch.int8), dim=-1, stable=True)
            count = free_count.unsqueeze(-1)
            slot = torch.gather(slots, -1, e.clamp(0, width - 1))
            dest = torch.where(e < count, slot, width + e - count)
        else:                                   # (no free slot in any row: a single curve)
            dest = width + e
        dest = torch.where(later, dest, i)
        dest = torch.where(valid, dest, torch.full_like(dest, width + grow))
        return dest, new_lo, new_hi, grow, least == grow

    def _layout(self, edges: Tensor, size: int) -> Tensor:
        """Knots of a fixed-size table: ``size`` intervals per curve (at least one per piece),
        where a measurement of every piece in a few equal parts says the interpolation error
        is (the parts equidistribute the predicted ``h^4`` error; ``h^2`` when linear). The
        number of intervals is known in advance and nothing is read back from the device, so
        the build makes one graph under ``torch.compile`` and never waits for a GPU."""
        pieces = edges.shape[-1] - 1
        # At most half the intervals in the coarse grid: the rest go where its errors say.
        parts = max(1, min(_COARSE_PARTS, size // (2 * pieces)))
        coarse = piece_grid(edges, parts)
        if parts * pieces >= size:
            return coarse
        # (A `with` block, not a decorator: torch.compile traces through it.)
        with torch.no_grad():
            _, err, _, _ = self._measure(coarse[..., :-1], coarse[..., 1:], exact=False)
            return subdivide(coarse, err, None, size, self._order(), total=size)
