"""The arc-length lookup table ``(t_k, s_k)``: built once per batch of curves, reused per frame.

Game engines build this table from chords at uniform ``t`` and invert it by binary search
and linear interpolation. torcharc keeps that as ``mode="chord"``, ``interpolation="linear"``,
and by default does better on both counts:

- ``mode="integrated"``: ``s_k`` are Gauss–Legendre integrals of the speed (exact to
  rounding), knots never straddle a piece edge (joints, interior knots, cusps), and with
  ``tol`` the knots are refined where the interpolation error says they are needed;
- ``interpolation="hermite"``: on each interval ``t(s)`` is the cubic Hermite interpolant with
  the exact end slopes ``dt/ds = 1/‖P'(t_k)‖``, so ``t(s)`` is C1 and the speed of the
  resampled curve has no jumps at knots. Slopes are limited to three times the secant
  (Fritsch–Carlson), which keeps ``t(s)`` monotone, also next to a cusp where ``1/‖P'‖ = ∞``.

The table is an explicit object: if the curve's parameters change (an optimiser step), build
a new one. Gradients flow from ``s_k`` and the knot speeds to the curve's parameters; knot
positions ``t_k`` and the search for the bracketing interval carry none.
"""

from __future__ import annotations

import math
import warnings

import torch
from torch import nn

from .._math import blocks, safe_norm
from .._queries import check_curve
from .._validation import as_float_tensor, check_choice, check_device, check_positive_int
from .brackets import bracket
from .gauss import interval_lengths
from .pieces import piece_edges, piece_grid
from .quadrature import Intervals, adaptive_intervals
from .subdivide import subdivide

Tensor = torch.Tensor

MODES = ("integrated", "chord")
INTERPOLATIONS = ("hermite", "linear")
# Gauss–Legendre points per table interval. Refined intervals are short next to the speed's
# variation, where 6 points (exact for degree 11) integrate to rounding level; the midpoint
# check only has to resolve errors near the tolerance, for which 4 suffice.
_NODES = 6
_CHECK_NODES = 4
# n of the n/2n pair of the adaptive quadrature behind s_k: local integrals then take 2n = 8.
_QUADRATURE_NODES = 4
_MAX_ROUNDS = 30


def default_table_tol(dtype: torch.dtype, interpolation: str = "hermite") -> float:
    """Default relative tolerance on the spacing error ``|s(t(s)) - s| / L`` of a table.

    Linear interpolation converges as ``h^2`` (Hermite as ``h^4``): at the Hermite default it
    would need ~10^5 knots per curve, so its default is looser.
    """
    if interpolation == "linear":
        return 1e-7 if dtype == torch.float64 else 1e-6
    return 1e-10 if dtype == torch.float64 else 2e-7


def _chord_lengths(curve, knots: Tensor) -> Tensor:
    pts = curve(knots)
    return safe_norm(pts[..., 1:, :] - pts[..., :-1, :])


def _cumulative(lengths: Tensor, dtype: torch.dtype) -> Tensor:
    """``s_k`` from interval lengths, summed in float64 so long tables do not drift."""
    zero = torch.zeros_like(lengths[..., :1])
    acc = torch.cumsum(lengths.to(torch.float64), dim=-1).to(dtype)
    return torch.cat([zero, acc], dim=-1)


def _hermite_t_of_s(s0, s1, t0, t1, v0, v1, linear: bool) -> Tensor:
    """Power-form coefficients ``(c0, c1, c2, c3)`` of ``t(x)``, ``x = (s - s0)/(s1 - s0)``."""
    dt = t1 - t0
    h = s1 - s0
    zero = torch.zeros_like(dt)
    if linear:
        return torch.stack([t0, dt, zero, zero], dim=-1)
    secant = h / torch.where(dt > 0, dt, torch.ones_like(dt))
    # r = h·m / Δt with m = 1 / max(v, secant/3): the Fritsch–Carlson-limited slope ratio.
    def ratio(v):
        den = torch.maximum(v, secant / 3)
        return torch.where(den > 0, secant / torch.where(den > 0, den, torch.ones_like(den)),
                           torch.ones_like(den))
    r0, r1 = ratio(v0), ratio(v1)
    return torch.stack([t0, dt * r0, dt * (3 - 2 * r0 - r1), dt * (r0 + r1 - 2)], dim=-1)


def _hermite_s_of_t(s0, s1, t0, t1, v0, v1, linear: bool) -> Tensor:
    """Power-form coefficients of ``s(y)``, ``y = (t - t0)/(t1 - t0)``."""
    dt = t1 - t0
    h = s1 - s0
    zero = torch.zeros_like(dt)
    if linear:
        return torch.stack([s0, h, zero, zero], dim=-1)
    a, b = dt * v0, dt * v1
    return torch.stack([s0, a, 3 * h - 2 * a - b, a + b - 2 * h], dim=-1)


def _horner(c: Tensor, x: Tensor) -> Tensor:
    c0, c1, c2, c3 = c.unbind(-1)
    return c0 + x * (c1 + x * (c2 + x * c3))


def _columns(keys: Tensor, coef: Tensor) -> tuple[Tensor, ...]:
    """Lookup columns ``(start, c0, c1/w, c2/w², c3/w³)`` from power-form coefficients in
    ``y = (key - start)/w`` (``w = 0`` for an empty interval gives a constant)."""
    w = keys[..., 1:] - keys[..., :-1]
    inv = torch.where(w > 0, 1 / torch.where(w > 0, w, torch.ones_like(w)), torch.zeros_like(w))
    c0, c1, c2, c3 = coef.unbind(-1)
    cols = (keys[..., :-1], c0, c1 * inv, c2 * inv * inv, c3 * inv * inv * inv)
    return tuple(c.contiguous() for c in cols)


class ArcLengthTable(nn.Module):
    """Lookup table of arc length ``s_k = s(t_k)`` for a batch of curves.

    Args:
        curve: the [`Curve`][torcharc.Curve] (any batch shape).
        size: number of intervals per curve to start from, spread over the pieces
            (default: 8 per piece for ``"integrated"``, 200 in all for ``"chord"``, the
            three.js default). With ``tol=None`` and an explicit ``size`` the table has
            exactly that resolution.
        tol: target relative spacing error ``max |s(t(s)) - s| / L`` of
            [`t_of_s`][torcharc.ArcLengthTable.t_of_s]; knots are added (bisecting the worst
            intervals of each curve) until every curve meets it. Default ``1e-10`` (float64) /
            ``2e-7`` (float32) when ``size`` is not given (``1e-7`` / ``1e-6`` for
            ``interpolation="linear"``). Only for ``mode="integrated"``.
        mode: ``"integrated"`` (Gauss–Legendre ``s_k``) or ``"chord"`` (cumulative chord
            lengths at uniform ``t`` per piece, as game engines; biased low).
        interpolation: ``"hermite"`` (C1 ``t(s)``, default) or ``"linear"``.
        max_size: cap on intervals per curve.

    The table is an ``nn.Module`` whose tensors are buffers: ``.to()`` moves it (a table held
    by a module, as in [`ArcLengthCurve`][torcharc.ArcLengthCurve], moves with it). It
    remembers the curve it was built for and refuses to answer for another
    ([`check_for`][torcharc.ArcLengthTable.check_for]).

    Attributes:
        curve: the curve the table was built for (not a submodule).
        t: knots ``(*batch, K)``, from 0 to 1.
        s: arc length at the knots ``(*batch, K)``, from 0 to ``L``.
        speed: ``‖P'(t_k)‖`` ``(*batch, K)`` (at a joint, the speed of the piece to its right).
        length: ``L`` ``(*batch,)``.

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: unknown ``mode``/``interpolation``, ``tol`` with ``mode="chord"``.
    """

    quadrature_lo: Tensor
    quadrature_hi: Tensor
    quadrature_length: Tensor

    def __init__(self, curve, *, size: int | None = None, tol: float | None = None,
                 mode: str = "integrated", interpolation: str = "hermite",
                 max_size: int = 1 << 14) -> None:
        super().__init__()
        check_curve(curve)
        self.mode = check_choice("mode", mode, MODES)
        self.interpolation = check_choice("interpolation", interpolation, INTERPOLATIONS)
        if size is not None:
            size = check_positive_int("size", size)
        max_size = check_positive_int("max_size", max_size)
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
        edges = piece_edges(curve, split_slow=(mode == "integrated"))
        pieces = edges.shape[-1] - 1
        if size is None:
            size = 8 * pieces if mode == "integrated" else 200
        knots = piece_grid(edges, max(1, math.ceil(size / pieces)))
        if tol is not None and knots.numel():
            knots = self._refine(knots, tol, max_size)
        # The knots' s_k come from adaptive quadrature (exact to rounding whatever the table's
        # size); Newton inversion reuses it for its local integrals.
        quadrature = (adaptive_intervals(curve, edges, nodes=_QUADRATURE_NODES)
                      if mode == "integrated" else None)
        for name in ("lo", "hi", "length"):
            self.register_buffer(f"quadrature_{name}",
                                 None if quadrature is None else getattr(quadrature, name))
        self._build(knots, quadrature)

    @property
    def quadrature(self) -> Intervals | None:
        """The adaptive quadrature behind ``s_k`` (``None`` for a chord table): ``s(t)`` to
        rounding level anywhere, as Newton inversion uses it."""
        if self.quadrature_lo is None:
            return None
        return Intervals(self.quadrature_lo, self.quadrature_hi, self.quadrature_length,
                         torch.zeros_like(self.quadrature_length), _QUADRATURE_NODES)

    def check_for(self, curve) -> None:
        """Raise ValueError unless this table was built for ``curve``, as it is now.

        A table answers for the curve it measured: another curve (even one of the same
        family and shape), or this one moved to another dtype or device, gets an error
        rather than wrong distances.
        """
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
    def _interval_lengths(self, knots: Tensor) -> Tensor:
        if self.mode == "chord":
            return _chord_lengths(self.curve, knots)
        return interval_lengths(self.curve, knots[..., :-1], knots[..., 1:], _NODES)

    def _coefficients(self, t, s, v) -> tuple[Tensor, Tensor]:
        """Per-interval cubics; ``v = (v_start, v_end)``, the speeds inside each interval's ends."""
        linear = self.interpolation == "linear"
        args = (s[..., :-1], s[..., 1:], t[..., :-1], t[..., 1:], v[0], v[1])
        return _hermite_t_of_s(*args, linear), _hermite_s_of_t(*args, linear)

    def _end_speeds(self, knots: Tensor) -> tuple[Tensor, Tensor]:
        """Speeds at both ends of every interval, each seen from inside the interval.

        At a joint the speed may jump; a curve evaluated exactly at the joint gives the speed
        of the piece to its right, so each interval's right end is evaluated a few units in the
        last place to its left, where the curve is still on the interval's own piece.
        """
        lo, hi = knots[..., :-1], knots[..., 1:]
        inside = hi
        for _ in range(4):
            inside = torch.nextafter(inside, lo)
        inside = torch.maximum(inside, lo)
        v = self.curve.speed(torch.cat([knots, inside], -1))
        count = knots.shape[-1]
        return v[..., : count - 1], v[..., count:]

    def _build(self, knots: Tensor, quadrature: Intervals | None) -> None:
        t = knots.detach()
        reusable = getattr(self, "_reusable", None)
        if reusable is not None and reusable[0] is knots and not torch.is_grad_enabled():
            ends = reusable[2]
        else:
            ends = self._end_speeds(t)
        self._reusable = None
        # Speeds at the knots, each seen from the interval to its right (the last from the left).
        speed = torch.cat([ends[0], ends[1][..., -1:]], -1)
        if quadrature is not None:
            s = quadrature.s_at(self.curve, t)
            s = torch.cat([torch.zeros_like(s[..., :1]), s[..., 1:]], -1)
        else:
            s = _cumulative(self._interval_lengths(t), self.curve.dtype)
        t_coef, s_coef = self._coefficients(t, s, ends)
        # Per-interval columns (start, c0, c1/w, c2/w², c3/w³) with w the interval's width, so a
        # lookup is five small gathers, three for a linear table (each contiguous: faster than
        # one gather of packed rows) and a Horner step in the offset from the interval's start.
        keep = 3 if self.interpolation == "linear" else 5
        buffers = {
            "t": t, "s": s, "speed": speed, "length": s[..., -1],
            # (columns, *batch, K - 1): each column t_columns[i] is contiguous.
            "t_columns": torch.stack(_columns(s, t_coef)[:keep]),
            "s_columns": torch.stack(_columns(t, s_coef)[:keep]),
            "s_inner": s[..., 1:-1].detach().contiguous(),
            "t_inner": t[..., 1:-1].contiguous(),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value)

    @torch.no_grad()
    def _refine(self, knots: Tensor, tol: float, max_size: int) -> Tensor:
        """Place knots until every interval's midpoint spacing error is ``<= tol·L``.

        The first measurement predicts, per interval, how many equal parts bring its error
        under the budget (the Hermite error falls as ``h^4``); the knots are then laid out
        in one go, and any interval the prediction missed (near a cusp the error falls only
        as ``h^2``) is bisected in further rounds.
        """
        curve = self.curve
        resized = False
        self._reusable = None
        for _ in range(_MAX_ROUNDS):
            lengths = self._interval_lengths(knots)
            s = _cumulative(lengths, curve.dtype)
            v = self._end_speeds(knots)
            err = self._midpoint_error(knots, s, v)
            budget = tol * s[..., -1:].abs()
            bad = err > budget
            k = int(bad.sum(-1).max().item())
            count = knots.shape[-1] - 1
            if k == 0:
                self._reusable = (knots, lengths, v)
                break
            if count >= max_size:
                worst = (err / budget.clamp_min(torch.finfo(err.dtype).tiny)).max().item()
                warnings.warn(f"ArcLengthTable stopped at max_size={max_size} intervals with a "
                              f"spacing error {worst:.1f}x the tolerance {tol:.1e}; raise "
                              f"max_size or loosen tol", RuntimeWarning, stacklevel=3)
                break
            if not resized:
                knots = subdivide(knots, err, budget, max_size, order=4)
                resized = True
                continue
            k = min(k, count, max_size - count)
            _, pick = torch.topk(err, k, dim=-1)
            mid = 0.5 * (torch.gather(knots, -1, pick) + torch.gather(knots, -1, pick + 1))
            knots = torch.sort(torch.cat([knots, mid], -1), dim=-1).values
        return knots

    def _midpoint_error(self, t: Tensor, s: Tensor, v: Tensor) -> Tensor:
        """``|s(t̂(s_mid)) - s_mid|`` per interval: the interpolant's error where it peaks."""
        t_coef, _ = self._coefficients(t, s, v)
        t_hat = _horner(t_coef, torch.full_like(t[..., :-1], 0.5))
        exact = s[..., :-1] + interval_lengths(self.curve, t[..., :-1], t_hat, _CHECK_NODES)
        return (exact - 0.5 * (s[..., :-1] + s[..., 1:])).abs()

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
                out_batch = torch.broadcast_shapes(x.shape[:-1], batch)
            except RuntimeError as err:
                raise ValueError(f"{name} has batch shape {tuple(x.shape[:-1])}, which does not "
                                 f"broadcast with the table's {tuple(batch)}") from err
            if out_batch != batch:
                raise ValueError(f"{name} has batch shape {tuple(x.shape[:-1])}; expected "
                                 f"(N,) or {tuple(batch)} + (N,)")
        shared = x.ndim == 1
        x = x.clamp_min(0.0)
        # Shared sorted targets (the constant-speed case) guide a faster exact search.
        guide = x if shared and x.shape[-1] > 1 and bool((x[1:] >= x[:-1]).all()) else None
        return torch.minimum(x.expand(*batch, x.shape[-1]), hi.unsqueeze(-1)), guide

    def locate(self, s: Tensor) -> Tensor:
        """Index ``k`` of the interval ``[s_k, s_{k+1}]`` holding each distance.

        Args:
            s: distances ``(*batch, N)`` in ``[0, L]`` (the last interval holds ``L``).

        Returns:
            ``k`` ``(*batch, N)``, int64, in ``[0, size - 1]``; carries no gradient.
        """
        return bracket(self.s_inner, s.detach())

    def t_in_interval(self, k: Tensor, s: Tensor) -> Tensor:
        """The interpolant ``t(s)`` of interval ``k`` at distances ``s``, both ``(*batch, N)``."""
        return self._interpolate(k, s, self.t_columns)

    @staticmethod
    def _lookup(inner: Tensor, x: Tensor, cols: Tensor, guide: Tensor | None = None,
                scale: Tensor | None = None) -> Tensor:
        return ArcLengthTable._interpolate(bracket(inner, x, guide, scale), x, cols)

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
            ``t`` of shape ``(*batch, N)``; ``t = 0`` at ``s = 0`` and ``t = 1`` at ``s = L``
            exactly. For a zero-length curve ``t = u`` (every ``t`` is the same point).
        """
        L = self.length
        if normalized:
            u, guide = self._queries("u", s, torch.ones_like(L))
            x = u * L.unsqueeze(-1)
            scale = L
            if guide is not None and not bool((L > 0).all()):
                guide = None                    # u -> s needs every L > 0
        else:
            x, guide = self._queries("s", s, L)
            u = scale = None
        t = self._t_of_distance(x, guide, scale)
        positive = (L > 0).unsqueeze(-1)
        if not bool(positive.all()):
            u = x * 0 if u is None else u
            t = torch.where(positive, t, u)
        return t

    def _t_of_distance(self, x: Tensor, guide: Tensor | None = None,
                       scale: Tensor | None = None) -> Tensor:
        """``t`` at validated distances ``x`` ``(*batch, N)`` already clamped to ``[0, L]``.

        ``guide``: shared sorted targets ``(N,)`` with ``x = min(guide · scale, L)`` per row.
        """
        count = x.shape[-1]
        step = self._block(x)
        if step < count:
            xs = x.split(step, -1)
            guides = guide.split(step) if guide is not None else [None] * len(xs)
            parts = zip(xs, guides, strict=True)
            return torch.cat([self._t_of_distance(xb, gb, scale) for xb, gb in parts], -1)
        t = self._lookup(self.s_inner, x, self.t_columns, guide, scale)
        return t.masked_fill(x >= self.length.unsqueeze(-1), 1.0)

    def _block(self, x: Tensor) -> int:
        """Queries per block of a lookup of ``x`` ``(*batch, N)``: a lookup makes about a dozen
        temporaries of the size of ``x``; once each is larger than a few MB, blocks are
        faster. Blocks hold at least four queries per knot: the merge visits every knot."""
        count = x.shape[-1]
        rows = x.numel() // max(1, count)
        return max(blocks(count, rows, x.element_size()), 4 * self.t.shape[-1])

    def s_of_t(self, t) -> Tensor:
        """Arc length ``s(t)`` from the table's interpolant, shape ``(*batch, N)``."""
        x, guide = self._queries("t", t, torch.ones_like(self.length))
        return self._lookup(self.t_inner, x, self.s_columns, guide)

    def extra_repr(self) -> str:
        return (f"batch_shape={tuple(self.t.shape[:-1])}, size={self.size}, "
                f"mode={self.mode!r}, interpolation={self.interpolation!r}")
