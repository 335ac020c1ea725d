"""The arc-length lookup table ``(t_k, s_k)``: built once per batch of curves, reused per frame.

Game engines build this table from chords at uniform ``t`` and invert it by binary search
and linear interpolation. torcharc keeps that as ``mode="chord"``, ``interpolation="linear"``,
and by default does better on both counts:

- ``mode="integrated"``: ``s_k`` are sums of 6-point Gauss–Legendre integrals of the speed
  over the table's own intervals, knots never straddle a piece edge (joints, interior knots,
  cusps), and with ``tol`` the knots are refined where the interpolation error says they are
  needed (intervals that fine integrate to rounding level); with a fixed ``size`` they are laid
  out in one pass where a coarse measurement of that error says they are needed;
- ``interpolation="hermite"``: on each interval ``t(s)`` is the cubic Hermite interpolant with
  the exact end slopes ``dt/ds = 1/‖P'(t_k)‖``, so ``t(s)`` is C1 and the speed of the
  resampled curve has no jumps at knots. Slopes are limited to three times the secant
  (Fritsch–Carlson), which keeps ``t(s)`` monotone, also next to a cusp where ``1/‖P'‖ = ∞``.

This module holds the table (its buffers and lookups); where its knots go is
`layout.TableLayout`, its interpolants are `interpolant` (the series of ``"gauss"``) and
`hermite` (cubic Hermite and linear).

The table is an explicit object: if the curve's parameters change (an optimiser step), build
a new one. Gradients flow from ``s_k`` and the knot speeds to the curve's parameters; knot
positions ``t_k`` and the search for the bracketing interval carry none.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .._copy import deepcopy_detached
from .._math import blocks, rows_at, safe_norm
from .._queries import check_curve
from .._validation import (
    as_float_tensor,
    broadcast_shapes,
    check_choice,
    check_device,
    check_positive_int,
)
from ..curves.float32 import float32_view
from ..curves.measuring import measuring
from ..curves.ragged import is_ragged
from . import interpolant as gauss_series
from .brackets import bracket
from .gauss import gauss_legendre, inside, speed_at_intervals
from .hermite import hermite_columns, hermite_s_of_t, hermite_t_of_s, slope_ratios
from .implicit import Lookup, attach, columns_at
from .layout import TableLayout, error_budget
from .pieces import piece_edges, piece_grid
from .quadrature import Intervals, adaptive_intervals, default_max_intervals, resolution
from .quadrature import default_tol as default_quadrature_tol
from .subdivide import parts_needed

Tensor = torch.Tensor

MODES = ("integrated", "chord")
INTERPOLATIONS = ("gauss", "hermite", "linear")
# Newton's local integrals inside a table interval take 2·4 = 8 Gauss–Legendre points.
_QUADRATURE_NODES = 4


def default_table_tol(dtype: torch.dtype, interpolation: str = "hermite") -> float:
    """Default relative tolerance on the spacing error ``|s(t(s)) - s| / L`` of a table.

    Linear interpolation converges as ``h^2`` (Hermite as ``h^4``): at the Hermite default it
    would need ~10^5 knots per curve, so its default is looser.
    """
    if interpolation == "linear":
        return 1e-7 if dtype == torch.float64 else 1e-6
    return 1e-10 if dtype == torch.float64 else 2e-7


def default_interpolation(mode: str, size: int | None, tol: float | None) -> str:
    """The interpolation a table gets when none is named: ``"gauss"`` for an integrated
    table sized by its tolerance (the default table), ``"hermite"`` for a chord table and
    for a fixed-size one (``size`` without ``tol``)."""
    if mode == "integrated" and (size is None or tol is not None):
        return "gauss"
    return "hermite"


def check_nodes(nodes, interpolation: str, dtype: torch.dtype) -> int:
    """A ``"gauss"`` table's Gauss–Legendre nodes per interval: ``nodes`` (one of
    `interpolant.NODE_CHOICES`), by default `interpolant.nodes_for` the dtype."""
    if nodes is None:
        return gauss_series.nodes_for(dtype)
    choices = gauss_series.NODE_CHOICES
    if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes not in choices:
        raise ValueError(f"nodes must be one of {choices} (Gauss–Legendre nodes per interval "
                         f"of a 'gauss' table), got {nodes!r}")
    if interpolation != "gauss":
        raise ValueError(f"nodes applies to interpolation='gauss' only (the series of its "
                         f"intervals), got interpolation={interpolation!r}")
    return nodes


def default_max_size(pieces: int) -> int:
    """The cap on intervals per curve when none is given: ``16384 + 64·pieces``, so a long
    spline gets the same accuracy per piece as a short one (the quadrature's cap,
    `quadrature.default_max_intervals`: one rule for both)."""
    return default_max_intervals(pieces)


def _series_and_columns(v: Tensor, real: Tensor) -> tuple[Tensor, Tensor, Tensor | None]:
    """A ``"gauss"`` table's ``s(t)`` series (differentiable), lookup columns and their
    slot index, from the speed samples ``v`` ``(*batch, K, n)`` of its intervals, ``real``
    ``(*batch, K)`` where an interval has width.

    Every slot has its own series and columns (``(n + 1, *batch, K)``, ``(2n + 7, *batch,
    K)``; the index ``None``), except where most slots are free (zero-width intervals: two
    thirds of the slots of a font's ragged table). There only the real intervals have
    theirs, one after another, and one more column holds what every free slot reads (a
    zero series, the columns of ``F = y``): ``(n + 1, R + 1)``, ``(2n + 7, R + 1)`` and the
    index ``(*batch, K)`` of each slot's column. That skips the work and, more, the memory:
    the slots' columns are tens of MB a table, whose pages each build would touch anew.
    Where at least half the slots are real every slot keeps its own: packing a rectangular
    batch of 1024 random splines (60 % real slots) was 4–7 % faster, but its products
    round differently with the number of real intervals, and a ragged bucket's answers must
    be each curve's alone to the bit. Under ``torch.compile``, where nothing is read back,
    every slot has its own."""
    n = v.shape[-1]
    slots = real.numel()
    # (One curve has no free slots to skip: no search, no read back.)
    if torch.compiler.is_compiling() or slots == 0 or slots == real.shape[-1]:
        return gauss_series.series(v), gauss_series.columns(v.detach()), None
    index = torch.nonzero(real.reshape(-1)).squeeze(-1)
    if 2 * index.numel() > slots:
        return gauss_series.series(v), gauss_series.columns(v.detach()), None
    picked = torch.cat([rows_at(v.reshape(-1, n), index), v.new_zeros(1, n)])
    series = gauss_series.series(picked)                   # (the zero samples: a zero series)
    with torch.no_grad():
        cols = gauss_series.columns(picked.detach())       # (and the columns of F = y)
        flat = real.reshape(-1)
        column = torch.where(flat, torch.cumsum(flat, 0) - 1, index.numel())
    return series, cols, column.view(real.shape)


def _knot_distances(curve, t: Tensor, lengths: Tensor, quadrature: Intervals | None
                    ) -> tuple[Tensor, Tensor]:
    """``s_k`` at the knots ``t`` ``(*batch, K + 1)`` and the intervals' lengths: the running
    sum of ``lengths`` ``(*batch, K)``, or, when the table sits on an adaptive quadrature,
    that quadrature's own ``s(t_k)`` (so table and quadrature agree on every ``s_k``)."""
    if quadrature is None:
        return _cumulative(lengths, curve.dtype), lengths
    s = quadrature.s_at(curve, t)
    s = torch.cat([torch.zeros_like(s[..., :1]), s[..., 1:]], -1)
    return s, s[..., 1:] - s[..., :-1]


def _chord_lengths(curve, knots: Tensor) -> Tensor:
    pts = curve(knots)
    return safe_norm(pts[..., 1:, :] - pts[..., :-1, :])


def _cumulative(lengths: Tensor, dtype: torch.dtype) -> Tensor:
    """``s_k`` from interval lengths, summed in float64 so long tables do not drift."""
    zero = torch.zeros_like(lengths[..., :1])
    acc = torch.cumsum(lengths.to(torch.float64), dim=-1).to(dtype)
    return torch.cat([zero, acc], dim=-1)


def _gathered(x: Tensor, k: Tensor, offset: int = 0) -> Tensor:
    """``x`` at knots ``k + offset`` along its last axis (``k`` an interval index)."""
    return torch.gather(x, -1, k + offset if offset else k)


class ArcLengthTable(TableLayout, nn.Module):
    """Lookup table of arc length ``s_k = s(t_k)`` for a batch of curves.

    Args:
        curve: the [`Curve`][torcharc.Curve] (any batch shape).
        size: number of intervals per curve to start from, spread over the pieces
            (default: 8 per piece for ``"integrated"``, 200 in all for ``"chord"``, the
            three.js default). With ``tol=None`` and an explicit ``size`` the table has
            exactly ``size`` intervals (at least one per piece): an integrated one measures
            every piece in a few equal parts and lays them out where that measurement puts
            the interpolation error (no slow-point search, no refinement rounds, nothing read
            back from the device: a fixed cost and one graph under ``torch.compile``), and
            its ``s_k`` are 6-point Gauss–Legendre sums over them, as accurate as its
            intervals allow (never the weak point next to the interpolation error).
        tol: bound on the relative spacing error ``max |s(t(s)) - s| / L`` of
            [`t_of_s`][torcharc.ArcLengthTable.t_of_s]; each curve's intervals are split
            where its own errors ask (equal parts, or parts graded towards a slow end; each
            curve gets the intervals it needs, a narrower curve's other columns being
            zero-width free slots) until every interval's estimated error (the series' last
            coefficients for ``"gauss"``; 7 sampled points for Hermite and linear) is below
            ``0.8·tol·L``. Default ``1e-10`` (float64) / ``2e-7`` (float32) when
            ``size`` is not given (``1e-7`` / ``1e-6`` for ``interpolation="linear"``). Only
            for ``mode="integrated"``. In float32 the error has a floor of its own: ``t``
            itself is resolved to half a unit in the last place, which moves ``s`` by
            ``½·ulp(t)·‖P'(t)‖`` (about ``3e-8·‖P'‖/L`` of the length near ``t = 1``).
        mode: ``"integrated"`` (Gauss–Legendre ``s_k``) or ``"chord"`` (cumulative chord
            lengths at uniform ``t`` per piece, as game engines; biased low).
        interpolation: ``"gauss"`` (the default of a table sized by its tolerance: ``s(t)``
            per interval as a Chebyshev series from Gauss–Legendre speed samples, inverted
            by Newton), ``"hermite"`` (C1 cubic ``t(s)``; the default of a fixed-size or
            chord table) or ``"linear"``.
        max_size: cap on intervals per curve (default ``16384 + 64·pieces``). Under
            ``torch.compile`` a tolerance-driven table has a width that follows from the
            curve's shapes alone (one graph, no recompile as the curves change): a given
            ``max_size`` (never fewer than the pieces plus the rounds' parts), else 16
            intervals per piece plus three rounds of splits (see
            `_refine_fixed`); ``error_ratio`` says whether each curve fits.
        nodes: Gauss–Legendre nodes per interval of a ``"gauss"`` table, 8, 12 or 16 (more
            nodes: fewer, longer intervals, so a cheaper build and dearer lookups). Default
            12 in float64 and 8 in float32; ``methods.Table`` asks for 16 and 12 when the
            call that builds the table answers at most 64 targets per curve.

    The table is an ``nn.Module`` whose tensors are buffers: ``.to()`` moves it (a table held
    by a module, as in [`ArcLengthCurve`][torcharc.ArcLengthCurve], moves with it). It
    remembers the curve it was built for and refuses to answer for another
    ([`check_for`][torcharc.ArcLengthTable.check_for]).

    Attributes:
        curve: the curve the table was built for (not a submodule).
        t: knots ``(*batch, K)``, from 0 to 1.
        s: arc length at the knots ``(*batch, K)``, from 0 to ``L``.
        speed: ``‖P'(t_k)‖`` ``(*batch, K)`` (at a joint, the speed of the piece to its right).
        end_speed: ``‖P'‖`` at each interval's right end seen from inside the interval
            ``(*batch, K - 1)`` (at a joint, the speed of the piece to its left).
        length: ``L`` ``(*batch,)``.
        error_ratio: each curve's largest estimated interval error over its budget
            ``(*batch,)`` (at most 1: the table meets its tolerance), for a table refined to
            a tolerance; ``None`` for a fixed-size or chord table.
        resolution: ``½·eps·max|P|`` ``(*batch,)``, the distance the curve's coordinates
            resolve: no interval's error budget goes below it, and a curve within 64 times it
            (such as a float32 curve collapsing far from the origin) keeps a coarse table.

    Raises:
        TypeError: ``curve`` is not a Curve, or is a ragged batch (its table is a
            [`RaggedArcLengthTable`][torcharc.RaggedArcLengthTable]).
        ValueError: unknown ``mode``/``interpolation``, ``tol`` with ``mode="chord"``.
    """

    lengths: Tensor
    quadrature_lo: Tensor | None
    quadrature_hi: Tensor | None
    quadrature_length: Tensor | None

    def __init__(self, curve, *, size: int | None = None, tol: float | None = None,
                 mode: str = "integrated", interpolation: str | None = None,
                 max_size: int | None = None, nodes: int | None = None) -> None:
        super().__init__()
        check_curve(curve)
        if is_ragged(curve):
            raise TypeError("ArcLengthTable measures a rectangular batch; the table of a ragged "
                            "batch (a RaggedCurve) is a torcharc.RaggedArcLengthTable(curve, "
                            "...), or methods.Table(...).build(curve), which picks it")
        # A half-precision curve is measured in float32: on a float32 view, which this table
        # holds as its curve and through which it answers for the curve itself.
        curve = float32_view(curve)
        self.mode = check_choice("mode", mode, MODES)
        if interpolation is None:
            interpolation = default_interpolation(mode, size, tol)
        self.interpolation = check_choice("interpolation", interpolation, INTERPOLATIONS)
        if interpolation == "gauss" and mode == "chord":
            raise ValueError("interpolation='gauss' integrates the speed; a chord table "
                             "(mode='chord') takes 'hermite' or 'linear'")
        if size is not None:
            size = check_positive_int("size", size)
        if max_size is not None:
            max_size = check_positive_int("max_size", max_size)
        self._gauss_nodes = check_nodes(nodes, self.interpolation, curve.dtype)
        if tol is not None:
            if mode == "chord":
                raise ValueError("tol applies to mode='integrated' only; a chord table is "
                                 "sized by size=")
            if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
                raise ValueError(f"tol must be a positive number, got {tol!r}")
        elif size is None and mode == "integrated":
            tol = default_table_tol(curve.dtype, interpolation)
        # The curve is referenced, not registered: the table belongs to the curve, not the
        # other way round (and a table's state_dict holds only the table).
        object.__setattr__(self, "curve", curve)
        self.tol = tol
        # The build evaluates the curve many times: its derived data (segments, velocity
        # coefficients) are made once for all of them (see `measuring`).
        with measuring(curve):
            self._measure_and_build(curve, mode, size, tol, max_size)

    def _measure_and_build(self, curve, mode: str, size: int | None, tol: float | None,
                           max_size: int | None) -> None:
        """The layout and buffers of `__init__`, from its checked arguments."""
        # A refined table splits its pieces at slow points (cusps, where the speed has a
        # kink); a fixed-size one does not search for them (the search reads results back
        # from the device, and its layout already puts knots where the speed turns).
        # (A "gauss" table needs the split too: the error estimate of its series, from the
        # last coefficients, can miss a kink of the speed inside an interval.)
        edges = piece_edges(curve, split_slow=(mode == "integrated" and tol is not None))
        pieces = edges.shape[-1] - 1
        # (Under torch.compile a given max_size is the table's fixed width; see _refine_fixed.)
        width = max_size
        if max_size is None:
            max_size = default_max_size(pieces)
        self.register_buffer("resolution", resolution(curve, edges).squeeze(-1))
        if size is None:
            size = self._start_size(pieces) if mode == "integrated" else 200
        measured = None
        if mode == "chord" or not edges.numel():
            knots = piece_grid(edges, max(1, math.ceil(size / pieces)))
        elif tol is not None and torch.compiler.is_compiling():
            measured = self._refine_fixed(edges, tol, width)
            knots = measured[0]
        elif tol is not None:
            start = self._first_layout(curve, edges, tol, max_size)
            if start is None:
                start = piece_grid(edges, max(1, math.ceil(size / pieces)))
            measured = self._refine(start, tol, max_size)
            knots = measured[0]
        else:
            knots = self._layout(edges, size)
        # A table refined to a loose tolerance (as Newton starts from) has intervals too wide
        # for its 6-point sums to be exact: its s_k come from an adaptive quadrature, which
        # Newton reuses. Its tolerance stays below the table's, but not below half the
        # dtype's epsilon, where the rules' difference is rounding noise.
        quadrature = None
        if mode == "integrated" and tol is not None and tol > default_table_tol(
                curve.dtype, self.interpolation) and edges.numel():
            quad_tol = max(min(default_quadrature_tol(curve.dtype), tol / 2),
                           torch.finfo(curve.dtype).eps / 2)
            quadrature = adaptive_intervals(curve, edges, tol=quad_tol, nodes=_QUADRATURE_NODES)
        if measured is None:
            self.register_buffer("error_ratio", None)
        for name in ("lo", "hi", "length"):
            self.register_buffer(f"quadrature_{name}",
                                 None if quadrature is None else getattr(quadrature, name))
        self._build(knots, measured, quadrature)

    def __deepcopy__(self, memo):
        # A table built with gradients on holds distances with an autograd graph, which
        # torch does not deep-copy: the copy holds their values (see torcharc._copy).
        return deepcopy_detached(self, memo)

    @classmethod
    def with_rows(cls, curve, select_rows, **options) -> ArcLengthTable:
        """``ArcLengthTable(curve, **options)`` whose refinement rounds measure only the rows
        they split, through ``select_rows(index)``: the curve's rows ``index`` ``(n,)`` as
        a curve of batch ``(n,)`` (a ragged batch's bucket gathers them from its packed
        tensors). The same table as without it; the function is not kept.

        Raises:
            TypeError: ``select_rows`` is not callable.
        """
        if not callable(select_rows):
            raise TypeError(f"select_rows must be a function of row indices returning a "
                            f"curve, got {type(select_rows).__name__}")
        table = cls.__new__(cls)
        object.__setattr__(table, "_select_rows", lambda index: float32_view(
            select_rows(index)))
        try:
            table.__init__(curve, **options)
        finally:
            table.__dict__.pop("_select_rows", None)
        return table

    @classmethod
    @torch.no_grad()
    def predicted_sizes(cls, curve, *, size: int | None = None, tol: float | None = None,
                        interpolation: str | None = None, mode: str = "integrated",
                        nodes: int | None = None, **_) -> Tensor | None:
        """Intervals each curve's tolerance-driven table is predicted to need, ``(*batch,)``
        (int64), from the first measurement of its refinement (the one whose ``h^4``
        prediction lays out the knots); ``None`` for a fixed-size table. A ragged table uses
        it to build curves of like difficulty together, so that an easy curve does not
        get a table as wide as its bucket's hardest."""
        if tol is None and size is not None:
            return None
        probe = cls.__new__(ArcLengthTable)
        nn.Module.__init__(probe)
        object.__setattr__(probe, "curve", float32_view(curve))
        if interpolation is None:
            interpolation = default_interpolation(mode, size, tol)
        probe.interpolation = interpolation
        probe._gauss_nodes = check_nodes(nodes, interpolation, probe.curve.dtype)
        tol = default_table_tol(probe.curve.dtype, interpolation) if tol is None else tol
        edges = piece_edges(probe.curve)
        pieces = edges.shape[-1] - 1
        knots = piece_grid(edges, max(1, math.ceil((size or probe._start_size(pieces))
                                                    / pieces)))
        h, err, _, _ = probe._measure(knots[..., :-1], knots[..., 1:])
        budget = error_budget(h, tol, resolution(probe.curve, edges), interpolation == "gauss")
        parts = parts_needed(err, budget, probe._order())
        real = knots[..., 1:] > knots[..., :-1]
        return (parts * real).sum(-1).to(torch.int64)

    @property
    def quadrature(self) -> Intervals | None:
        """A quadrature exact to rounding behind ``s_k``: ``s(t)`` anywhere is the lengths of
        the intervals before ``t`` plus an 8-point Gauss–Legendre integral inside its own
        (Newton inversion uses it).

        A table refined to its default tolerance or a tighter one is its own (its intervals,
        fine enough for an ``h^4`` interpolation error of ``tol``, leave the 6-point rule's
        ``h^12`` error at rounding level); one refined to a looser ``tol`` keeps the adaptive
        quadrature its ``s_k`` come from; a fixed-size or chord table has none (``None``):
        its ``s_k`` are as accurate as its intervals allow.
        """
        if self.quadrature_lo is not None:
            return Intervals(self.quadrature_lo, self.quadrature_hi, self.quadrature_length,
                             torch.zeros_like(self.quadrature_length), _QUADRATURE_NODES)
        if self.mode != "integrated" or self.tol is None:
            return None
        nodes = (self._nodes // 2 if self.interpolation == "gauss"
                 else _QUADRATURE_NODES)
        return Intervals(self.t[..., :-1], self.t[..., 1:], self.lengths,
                         torch.zeros_like(self.lengths), nodes)

    @property
    def _nodes(self) -> int:
        """Gauss–Legendre nodes per interval of a ``"gauss"`` table: those it was built
        with (its series' length), also after ``.to()`` another dtype, whose own count
        may differ."""
        return self.series.shape[0] - 1

    def check_for(self, curve) -> None:
        """Raise ValueError unless this table was built for ``curve``, as it is now.

        A table answers for the curve it measured: another curve (even one of the same
        family and shape), or this one moved to another dtype or device, gets an error
        rather than wrong distances.
        """
        curve = float32_view(curve, reuse=self.curve)
        if curve is not self.curve:
            raise ValueError(f"table= was built for another curve ({type(self.curve).__name__} "
                             f"with batch shape {tuple(self.curve.batch_shape)}), not for this "
                             f"{type(curve).__name__} with batch shape "
                             f"{tuple(curve.batch_shape)}; build ArcLengthTable(curve) for it")
        for what, mine, theirs in (("batch shape", tuple(self.t.shape[:-1]),
                                    tuple(curve.batch_shape)),
                                   ("dtype", self.t.dtype, curve.dtype),
                                   ("device", self.t.device, curve.device)):
            if mine != theirs:
                raise ValueError(f"table= has {what} {mine} but its curve now has {theirs}; "
                                 f"move the table with the curve (table.to(...)) or rebuild it")

    # ------------------------------------------------------------------ construction
    def _coefficients(self, t, s, v, form) -> Tensor:
        """Per-interval cubics of ``form`` (`hermite_t_of_s` or `hermite_s_of_t`);
        ``v = (v_start, v_end)``, the speeds inside each interval's ends."""
        linear = self.interpolation == "linear"
        return form(s[..., :-1], s[..., 1:], t[..., :-1], t[..., 1:], v[0], v[1], linear)

    def _s_columns(self) -> Tensor:
        """The columns of ``s(t)``, made (and kept, as the buffer ``s_columns``) at first use;
        a compiled call makes them without keeping them."""
        if self.s_columns is not None:
            return self.s_columns
        with torch.no_grad():
            ends = (self.speed[..., :-1].detach(), self.end_speed.detach())
            coef = self._coefficients(self.t, self.s.detach(), ends, hermite_s_of_t)
            columns = hermite_columns(self.t, coef, self.interpolation == "linear")
        if not torch.compiler.is_compiling():
            self.s_columns = columns
        return columns

    def _end_speeds(self, knots: Tensor) -> tuple[Tensor, Tensor]:
        """Speeds at both ends of every interval, each seen from inside the interval.

        At a joint the speed may jump; a curve evaluated exactly at the joint gives the speed
        of the piece to its right, so each interval's right end is evaluated a few units in the
        last place to its left, where the curve is still on the interval's own piece.
        """
        v = self.curve.speed(torch.cat([knots, inside(knots[..., :-1], knots[..., 1:])], -1))
        count = knots.shape[-1]
        return v[..., : count - 1], v[..., count:]


    def _build(self, knots: Tensor, measured: tuple[Tensor, ...] | None = None,
               quadrature: Intervals | None = None) -> None:
        """Buffers from the knots; ``measured`` = ``(knots, lengths, v_start, v_end,
        samples)`` of a refinement (a Hermite or linear one measured without gradients, and
        measured again when gradients are on; a ``"gauss"`` one with its speed samples,
        taken with gradients when they are on); the ``quadrature``, if any, gives ``s_k``."""
        t = knots.detach()
        if self.interpolation == "gauss":
            return self._build_gauss(t, quadrature, None if measured is None else measured[4])
        integrated = self.mode == "integrated"
        if measured is not None and not torch.is_grad_enabled():
            _, lengths, *ends, _ = measured
        elif integrated:
            lengths, *ends = self._lengths_and_speeds(t[..., :-1], t[..., 1:])
        else:
            lengths, ends = _chord_lengths(self.curve, t), self._end_speeds(t)
        # Speeds at the knots, each seen from the interval to its right (the last from the left).
        speed = torch.cat([ends[0], ends[1][..., -1:]], -1)
        s, lengths = _knot_distances(self.curve, t, lengths, quadrature)
        # Gradients reach the curve through s_k, L and the speeds alone (see `_attach`), so the
        # interpolants' columns are built without an autograd graph.
        with torch.no_grad():
            sd, ends_d = s.detach(), tuple(e.detach() for e in ends)
            L = sd[..., -1:]
            # t(u) is keyed by u = s/L: its columns are then free of the curve's scale (a
            # float32 curve 1e-20 long interpolates as well as one 1 long). A zero-length
            # curve (answered by t = u) keys on t.
            positive = L > 0
            u = torch.where(positive, sd / torch.where(positive, L, torch.ones_like(L)), t)
            u = torch.cat([torch.zeros_like(u[..., :1]), u[..., 1:-1],
                           torch.ones_like(u[..., :1])], -1)
            t_coef = self._coefficients(t, sd, ends_d, hermite_t_of_s)
            # Per-interval columns (start, c0, c1/w, c2/w², c3/w³) with w the interval's width,
            # so a lookup is five small gathers, three for a linear table (each contiguous:
            # faster than one gather of packed rows) and a Horner step in the offset from the
            # interval's start.
            t_columns = hermite_columns(u, t_coef, self.interpolation == "linear")
        buffers = {
            "t": t, "s": s, "speed": speed, "end_speed": ends[1], "length": s[..., -1],
            "lengths": lengths,
            # (columns, *batch, K - 1): each column t_columns[i] is contiguous. Those of
            # s(t) are made by the first `s_of_t` (most tables only ever answer t(s)).
            "t_columns": t_columns,
            "s_inner": sd[..., 1:-1].contiguous(),
            "u_inner": u[..., 1:-1].contiguous(),
            "t_inner": t[..., 1:-1].contiguous(),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value)
        # A cache made at first use: not part of the table's state (a state saved before
        # and after an s(t) lookup must load into the same fresh table).
        self.register_buffer("s_columns", None, persistent=False)

    def _build_gauss(self, t: Tensor, quadrature: Intervals | None,
                     v: Tensor | None = None) -> None:
        """Buffers of a ``"gauss"`` table from its knots ``(*batch, K + 1)``: the speed
        samples at every interval's Gauss–Legendre nodes (differentiable: gradients reach
        the curve through them, ``s_k`` and ``L``), the lengths, and the packed series
        columns of every interval (see `interpolant.columns`)."""
        lo, hi = t[..., :-1], t[..., 1:]
        x, w = gauss_legendre(self._gauss_nodes, lo.dtype, lo.device)
        if v is None:
            v = speed_at_intervals(self.curve, lo, hi, x)               # (*batch, K, n)
        dt = hi - lo
        lengths = torch.matmul(v, w) * dt
        s, lengths = _knot_distances(self.curve, t, lengths, quadrature)
        with torch.no_grad():
            # The speeds at both ends of every interval, seen from inside it (attributes:
            # the lookups do not use them).
            ends = speed_at_intervals(self.curve, lo, hi, x.new_tensor([0.0, 1.0]))
            start, end = ends.unbind(-1)
            sd = s.detach()
            L = sd[..., -1:]
            positive = L > 0
            u = torch.where(positive, sd / torch.where(positive, L, torch.ones_like(L)), t)
            u = torch.cat([torch.zeros_like(u[..., :1]), u[..., 1:-1],
                           torch.ones_like(u[..., :1])], -1)
        series, cols, column = _series_and_columns(v, hi > lo)
        buffers = {
            "t": t, "s": s, "speed": torch.cat([start, end[..., -1:]], -1), "end_speed": end,
            "length": s[..., -1], "lengths": lengths, "series": series,
            "lookup_columns": cols, "column_of_slot": column, "t_columns": None,
            "s_inner": sd[..., 1:-1].contiguous(),
            "u_inner": u[..., 1:-1].contiguous(),
            "t_inner": t[..., 1:-1].contiguous(),
            "u_knots": u,
        }
        for name, value in buffers.items():
            self.register_buffer(name, value)
        self.register_buffer("s_columns", None, persistent=False)

    def _per_interval(self, name: str, k: Tensor) -> list[Tensor]:
        """Each row of a ``"gauss"`` table's ``series`` or ``lookup_columns`` at intervals
        ``k`` ``(*batch, N)``: from the slots' own columns, or through the slots' index
        into the real intervals' (see `_series_and_columns`)."""
        return columns_at(getattr(self, name), k, self.column_of_slot)

    def _gauss_t(self, k: Tensor, ud: Tensor) -> tuple[Tensor, Tensor, list[Tensor], Tensor,
                                                       Tensor]:
        """``t`` (detached), the local ``y``, the gathered lookup columns and the intervals'
        starts ``t0`` and widths ``dt`` (the knots carry no gradient) of a ``"gauss"`` table
        at detached fractions ``ud`` in intervals ``k``, all ``(*batch, N)``."""
        k1 = k + 1
        u0, u1 = _gathered(self.u_knots, k), _gathered(self.u_knots, k1)
        w = u1 - u0
        x = torch.where(w > 0, (ud - u0) / torch.where(w > 0, w, torch.ones_like(w)),
                        torch.zeros_like(w)).clamp(0.0, 1.0)
        cs = self._per_interval("lookup_columns", k)
        y = gauss_series.invert(cs, x, self._nodes,
                                converged=gauss_series.converged_step(x.dtype, self.tol))
        t0 = _gathered(self.t, k)
        dt = _gathered(self.t, k1) - t0
        return t0 + dt * y, y, cs, t0, dt

    def _gauss_s(self, k: Tensor, t: Tensor) -> Tensor:
        """The ``"gauss"`` table's ``s(t)`` on intervals ``k`` at parameters ``t`` (in
        them), both ``(*batch, N)``: ``s_k + Δt·Q(y)``, differentiable in the curve (speed
        samples, ``s_k``) and in ``t``."""
        t0 = _gathered(self.t, k)
        dt = _gathered(self.t, k, 1) - t0
        positive = dt > 0
        y = torch.where(positive, (t - t0) / torch.where(positive, dt, torch.ones_like(dt)),
                        torch.zeros_like(dt))
        return _gathered(self.s, k) + dt * gauss_series.clenshaw(
            self._per_interval("series", k), 2 * y - 1)

    def _attach_gauss(self, t: Tensor, k: Tensor, u: Tensor, y: Tensor, cs: list[Tensor],
                      t0: Tensor, dt: Tensor) -> Tensor:
        """``t`` (detached, at local ``y`` of intervals ``k`` with starts ``t0`` and widths
        ``dt``, found with the gathered columns ``cs``) carrying the implicit gradient of
        ``s(t; θ) = u·L(θ)`` through the table's ``s(t)``: that of two Newton steps from
        ``t`` (the speed in them held at its value), so first and second derivatives are
        exact (see `implicit`)."""
        if not torch.is_grad_enabled() or not (u.requires_grad or self.s.requires_grad):
            return t
        L = self.length.unsqueeze(-1)
        with torch.no_grad():
            one = torch.ones_like(t)
            live = (dt > 0) & (u > 0) & (u < 1) & (L > 0)
            # The speed of the table's s(t) at t: h·F'(y)/Δt.
            n = self._nodes
            h = _gathered(self.s, k, 1).detach() - _gathered(self.s, k).detach()
            slope = gauss_series.slope(cs, y, n) * h / torch.where(dt > 0, dt, one)
            floor = (torch.finfo(t.dtype).eps * L.detach().abs()).clamp_min(
                torch.finfo(t.dtype).tiny).expand_as(slope)
            v = torch.where(live, torch.where(slope > floor, slope, floor), one)
            inv_dt = torch.where(dt > 0, 1 / torch.where(dt > 0, dt, one), 0 * one)
        found = Lookup(k=k, t0=t0, dt=dt, inv_dt=inv_dt, t=t, v=v,
                       slope=torch.where(live, slope, one), live=live,
                       column_of_slot=self.column_of_slot)
        return attach(found, u, self.length, self.s, self.series)


    # ------------------------------------------------------------------ queries
    @property
    def size(self) -> int:
        """Number of intervals per curve."""
        return self.t.shape[-1] - 1

    def _queries(self, name: str, x, hi: Tensor) -> tuple[Tensor, Tensor | None]:
        """Validated queries clamped to ``[0, hi]``, ``(*batch, N)``, and for shared sorted
        ones their ``(N,)`` form (the merge search's guide), else ``None``."""
        x = as_float_tensor(name, x, dtype=self.curve.dtype)
        check_device(name, x, self.curve.device)
        if x.ndim == 0:
            raise ValueError(f"{name} must have shape (N,) or (*batch, N), got a scalar; "
                             f"use {name}.reshape(1)")
        batch = self.t.shape[:-1]
        if x.ndim > 1 and x.shape[:-1] != batch:
            try:
                out_batch = broadcast_shapes(x.shape[:-1], batch)
            except RuntimeError as err:
                raise ValueError(f"{name} has batch shape {tuple(x.shape[:-1])}, which does not "
                                 f"broadcast with the table's {tuple(batch)}") from err
            if out_batch != batch:
                raise ValueError(f"{name} has batch shape {tuple(x.shape[:-1])}; expected "
                                 f"(N,) or {tuple(batch)} + (N,)")
        shared = x.ndim == 1
        # Shared sorted targets (the constant-speed case) guide a faster exact search; the
        # check that they are sorted reads back from the device, so a compiled call (which
        # would split its graph there) takes the plain search.
        guide = None
        if shared and x.shape[-1] > 1 and not torch.compiler.is_compiling():
            guide = x.clamp_min(0.0) if bool((x[1:] >= x[:-1]).all()) else None
        # One pass: clamped to [0, hi] with the bounds broadcast per row.
        hi = hi.unsqueeze(-1)
        return torch.clamp(x.expand(*batch, x.shape[-1]), torch.zeros_like(hi), hi), guide

    def locate(self, s: Tensor) -> Tensor:
        """Index ``k`` of the interval ``[s_k, s_{k+1}]`` holding each distance.

        Args:
            s: distances ``(*batch, N)`` in ``[0, L]`` (the last interval holds ``L``).

        Returns:
            ``k`` ``(*batch, N)``, int64, in ``[0, size - 1]``; carries no gradient.
        """
        return bracket(self.s_inner, s.detach())

    def t_in_interval(self, k: Tensor, s: Tensor) -> Tensor:
        """The interpolant ``t(s)`` of interval ``k`` at distances ``s``, both ``(*batch, N)``
        (no gradient: a starting point for a solver, which attaches its own)."""
        L = self.length.unsqueeze(-1)
        u = s / torch.where(L > 0, L, torch.ones_like(L))
        if self.interpolation == "gauss":
            with torch.no_grad():
                return self._gauss_t(k, u.detach())[0]
        return self._interpolate(k, u, self.t_columns)

    @staticmethod
    def _interpolate(idx: Tensor, x: Tensor, cols: Tensor) -> Tensor:
        """The interpolant of interval ``idx`` at ``x``, both ``(*batch, N)``."""
        start, *coef = (torch.gather(c, -1, idx) for c in cols.unbind(0))
        y = x - start
        # Horner with fused multiply-adds (a linear table has only c0 and c1).
        acc = coef[-1]
        for c in reversed(coef[:-1]):
            acc = torch.addcmul(c, y, acc)
        return acc

    def t_of_s(self, s, *, normalized: bool = False) -> Tensor:
        """Curve parameter ``t`` at arc length ``s`` (clamped to ``[0, L]``).

        Args:
            s: distances ``(N,)`` shared or ``(*batch, N)``; with ``normalized=True`` they
                are fractions ``u = s / L`` in ``[0, 1]``.

        Returns:
            ``t`` of shape ``(*batch, N)``, finite and non-decreasing in ``s``; ``t = 0`` at
                ``s = 0`` and ``t = 1`` at ``s = L`` exactly (also when the first or last piece
                has zero length). For a zero-length curve ``t = u`` (every ``t`` is the same
                point; ``t = 0`` for distances).
        """
        L = self.length
        positive = L > 0
        if normalized:
            u, guide = self._queries("u", s, torch.ones_like(L))
            scale = None
        else:
            x, guide = self._queries("s", s, L)
            safe = torch.where(positive, L, torch.ones_like(L))
            u = x / safe.unsqueeze(-1)                  # exactly 1 at s = L
            scale = 1 / safe
            if guide is not None and not bool(positive.all()):
                guide = None                    # s -> u needs every L > 0
        t = self._t_of_u(u, guide, scale)
        # Where every curve has a length (the rule) the zero-length branch is skipped: on the
        # CPU, where reading the check back costs nothing (a GPU would wait for it).
        if (t.device.type == "cpu" and not torch.compiler.is_compiling()
                and bool(positive.all())):
            return t
        return torch.where(positive.unsqueeze(-1), t, u if normalized else u * 0)

    def _t_of_u(self, u: Tensor, guide: Tensor | None = None,
                scale: Tensor | None = None) -> Tensor:
        """``t`` at validated fractions ``u`` ``(*batch, N)`` already clamped to ``[0, 1]``.

        ``guide``: shared sorted targets ``(N,)`` with ``u = guide · scale`` per row (up to
        rounding and the clamp).
        """
        count = u.shape[-1]
        step = self._block(u)
        if step < count:
            us = u.split(step, -1)
            guides = guide.split(step) if guide is not None else [None] * len(us)
            parts = zip(us, guides, strict=True)
            return torch.cat([self._t_of_u(ub, gb, scale) for ub, gb in parts], -1)
        ud = u.detach()
        k = bracket(self.u_inner, ud, guide, scale)
        if self.interpolation == "gauss":
            with torch.no_grad():
                t, y, cs, t0, dt = self._gauss_t(k, ud)
            t = t.masked_fill_(ud >= 1, 1.0).masked_fill_(ud <= 0, 0.0)
            return self._attach_gauss(t, k, u, y, cs, t0, dt)
        # (In place: the lookup's result is a fresh tensor without gradient.)
        t = self._interpolate(k, ud, self.t_columns)
        t = t.masked_fill_(ud >= 1, 1.0).masked_fill_(ud <= 0, 0.0)
        return self._attach(t, k, u)

    def _s_in_interval(self, k: Tensor, x: Tensor) -> Tensor:
        """The table's ``s(t)`` on intervals ``k`` at parameters ``x`` (in them), both
        ``(*batch, N)``, written in the knots' ``t``, ``s`` and speeds: differentiable in
        the curve (through ``s_k`` and the speeds) and in ``x``, where the columns are not.
        On each interval it is the cubic Hermite interpolant of the knots' ``s`` and speeds
        (a line through the knots for a linear table)."""
        t0 = _gathered(self.t, k)
        dt = _gathered(self.t, k, 1) - t0
        positive = dt > 0
        y = torch.where(positive, (x - t0) / torch.where(positive, dt, torch.ones_like(dt)),
                        torch.zeros_like(dt))
        s0, s1 = _gathered(self.s, k), _gathered(self.s, k, 1)
        h = s1 - s0
        if self.interpolation == "linear":
            return s0 + y * h
        a, b = dt * _gathered(self.speed, k), dt * _gathered(self.end_speed, k)
        return s0 + y * (a + y * ((3 * h - 2 * a - b) + y * (a + b - 2 * h)))

    def _attach(self, t: Tensor, k: Tensor, u: Tensor) -> Tensor:
        """``t`` (detached, from the lookup at fractions ``u``) carrying the gradient of the
        same interpolant written in the knots' ``s``, ``L`` and speeds: one local cubic per
        query, instead of differentiating every column of the table. The ends (``t = 0``,
        ``t = 1``) stay constant."""
        if not torch.is_grad_enabled() or not (u.requires_grad or self.s.requires_grad):
            return t

        one = torch.ones_like(t)
        L = self.length.unsqueeze(-1)
        positive = L > 0
        L = torch.where(positive, L, torch.ones_like(L))
        s0, s1 = _gathered(self.s, k), _gathered(self.s, k, 1)
        t0 = _gathered(self.t, k)
        dt = _gathered(self.t, k, 1) - t0
        w = (s1 - s0) / L
        with torch.no_grad():
            live = (w > 0) & (u > 0) & (u < 1) & positive
        x = (u - s0 / L) / torch.where(live, w, one)
        if self.interpolation == "linear":
            local = x
        else:
            r0, r1 = slope_ratios(s1 - s0, dt, _gathered(self.speed, k),
                                   _gathered(self.end_speed, k))
            local = x * (r0 + x * ((3 - 2 * r0 - r1) + x * (r0 + r1 - 2)))
        change = torch.where(live, dt * local, torch.zeros_like(local))
        return t + (change - change.detach())

    def _block(self, x: Tensor) -> int:
        """Queries per block of a lookup of ``x`` ``(*batch, N)``: a lookup makes about a dozen
        temporaries of the size of ``x``; once each is larger than a few MB, blocks are
        faster. Blocks hold at least four queries per knot: the merge visits every knot."""
        count = x.shape[-1]
        rows = x.numel() // max(1, count)
        # A "gauss" lookup gathers 2n + 7 columns per query and iterates on them.
        width = (2 * self._nodes + 7 if self.interpolation == "gauss"
                 else 1)
        return max(blocks(count, rows, x.element_size() * width), 4 * self.t.shape[-1])

    def s_of_t(self, t) -> Tensor:
        """Arc length ``s(t)`` from the table's interpolant, shape ``(*batch, N)``."""
        x, guide = self._queries("t", t, torch.ones_like(self.length))
        xd = x.detach()
        k = bracket(self.t_inner, xd, guide)
        if self.interpolation == "gauss":
            if torch.is_grad_enabled() and (x.requires_grad or self.s.requires_grad):
                s = self._gauss_s(k, x)
            else:
                with torch.no_grad():
                    s = self._gauss_s(k, xd)
            L = self.length.unsqueeze(-1).expand_as(s)
            return torch.where(xd >= 1, L, s).masked_fill(xd <= 0, 0.0)
        s = self._interpolate(k, xd, self._s_columns())
        if torch.is_grad_enabled() and (x.requires_grad or self.s.requires_grad):
            # The value from the columns, the gradient (in the curve and in t) from the same
            # cubic written in the knots' s and speeds.
            local = self._s_in_interval(k, x)
            s = s + (local - local.detach())
        L = self.length.unsqueeze(-1).expand_as(s)
        return torch.where(xd >= 1, L, s).masked_fill(xd <= 0, 0.0)

    def extra_repr(self) -> str:
        return (f"batch_shape={tuple(self.t.shape[:-1])}, size={self.size}, "
                f"mode={self.mode!r}, interpolation={self.interpolation!r}")
