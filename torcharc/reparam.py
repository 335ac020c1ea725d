"""Arc-length reparametrisation: a curve that moves at constant speed, and samples of it."""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from . import methods as M
from ._math import safe_norm
from ._precision import no_autocast
from ._validation import as_float_tensor, check_positive_int
from .curves.base import Curve
from .curves.ragged import is_ragged
from .entry import inverse, measure, prepare

Tensor = torch.Tensor

class ArcLengthCurve(Curve):
    """``Q(u) = P(t(u·L))``: the curve ``base`` reparametrised by normalised arc length.

    ``u ∈ [0, 1]`` is the fraction of the length, so ``‖dQ/du‖ = L`` everywhere (to the
    inversion method's accuracy) and [`at_distance`][torcharc.ArcLengthCurve.at_distance] takes
    absolute distances. It is itself a [`Curve`][torcharc.Curve]: it can be measured, sampled,
    framed or reparametrised again. Derivatives follow from the chain rule with the exact ``dt/du =
    L/‖P'(t)‖``.

    The table (for ``"table"`` and ``"newton"``) is built when the object is made: after the
    base curve's parameters change, make a new one (``reparametrize(curve)`` again).

    A float16 or bfloat16 base is measured and inverted in float32 (its table and length are
    float32); ``Q(u)`` and its derivatives are computed in float32 and returned in the base's
    dtype.

    Args:
        base: the curve to reparametrise.
        method: ``"table"`` (default), ``"newton"`` or ``"ode"``, or a config object.
        **options: fields of the method's config.

    Attributes:
        base: the original curve.
        length: ``L`` ``(*batch,)`` (float32 for a half-precision base).
        table: the [`ArcLengthTable`][torcharc.ArcLengthTable] used, or ``None`` for ``"ode"``.
    """

    def __init__(self, base: Curve, method="table", **options) -> None:
        super().__init__()
        prepared = prepare(base, method, M.INVERSION_METHODS, options)
        self.base = base
        self.config = prepared.config
        # What is measured and inverted: the base, or the float32 view of a half-precision base,
        # held here explicitly (referenced, not registered: the view owns no tensors), so that
        # the table built on it answers for the base.
        measured = prepared.work
        object.__setattr__(self, "_measured", measured)
        # The table is a submodule and the length a buffer, so .to() moves them with the base.
        with prepared.computing():
            self.table = self.config.table_for(measured)
            self.register_buffer("length", self.config.total_length(measured, self.table))

    # Curve protocol ---------------------------------------------------------------
    @property
    def batch_shape(self) -> torch.Size:
        return self.base.batch_shape

    @property
    def dim(self) -> int:
        return self.base.dim

    @property
    def dtype(self) -> torch.dtype:
        return self.base.dtype

    @property
    def device(self) -> torch.device:
        return self.base.device

    @property
    def closed(self) -> bool:
        return self.base.closed

    @property
    def breakpoints(self) -> Tensor:
        """The base curve's breakpoints mapped to ``u = s(t)/L``, ``(*batch, K + 1)``."""
        with no_autocast(self.device):
            b = self._measured.breakpoints
            b = b.expand(*self.batch_shape, b.shape[-1]) if b.ndim == 1 else b
            L = self.length.detach().unsqueeze(-1)
            s = (measure(self._measured, b, M.Quadrature()) if self.table is None
                 else self.table.s_of_t(b))
            u = torch.where(L > 0, s.detach() / torch.where(L > 0, L, torch.ones_like(L)), b)
            u = u.clamp(0.0, 1.0)
            u[..., 0], u[..., -1] = 0.0, 1.0
        return u.to(self.dtype)

    def parameter_at(self, u: Tensor) -> Tensor:
        """The base curve's ``t`` at fractions ``u`` ``(N,)`` or ``(*extra, *batch, N)``."""
        extra = u.ndim - 1 - len(self.batch_shape)
        if u.ndim > 1 and extra > 0:
            # Parameters batched wider than the curve: fold the extra dimensions into N.
            lead, rest = u.shape[:extra], u.shape[extra:]
            folded = u.movedim(tuple(range(extra)), tuple(range(-extra - 1, -1)))
            t = self.parameter_at(folded.reshape(*rest[:-1], -1))
            t = t.reshape(*rest[:-1], *lead, rest[-1])
            return t.movedim(tuple(range(-extra - 1, -1)), tuple(range(extra)))
        with no_autocast(self.device):
            t = inverse(self._measured, u, self.config, normalized=True, table=self.table)
        return t.to(self.dtype)

    def at_distance(self, s) -> Tensor:
        """Points at absolute distances ``s`` ``(N,)`` or ``(*batch, N)``: ``(*batch, N, D)``."""
        # The float32 t of a half-precision base is used as it is (the base evaluates in float32).
        with no_autocast(self.device):
            t = inverse(self._measured, s, self.config, table=self.table)
        return self.base(t)

    def _derivatives(self, u: Tensor, order: int) -> list[Tensor]:
        t = self.parameter_at(u)
        if order == 0:
            return [self.base(t)]
        if order > 3:
            raise ValueError(f"ArcLengthCurve provides derivatives up to order 3, got {order}")
        ders = self.base.derivatives(t, max(order, 2))
        out = [ders[0]]
        L = self.length.reshape(*self.length.shape, 1, 1)
        p1, p2 = ders[1], ders[2]
        v = safe_norm(p1).unsqueeze(-1)
        v_safe = torch.where(v > 0, v, torch.ones_like(v))
        # At a cusp (P' = 0) the unit tangent is the limit of P'/‖P'‖ from the right,
        # P''/‖P''‖ (P' ≈ P''·(t - t0)), so the reparametrised speed is L there too.
        a = safe_norm(p2).unsqueeze(-1)
        limit = torch.where(a > 0, p2 / torch.where(a > 0, a, torch.ones_like(a)),
                            torch.zeros_like(p2))
        tangent = torch.where(v > 0, p1 / v_safe, limit)
        out.append(tangent * L)                                   # dQ/du = L T
        if order == 1:
            return out
        # d²Q/du² = L² (P'' - (T·P'') T) / v²: the curvature vector times L².
        along = (tangent * p2).sum(-1, keepdim=True)
        normal_part = p2 - along * tangent
        out.append(normal_part / v_safe**2 * L**2)
        if order == 2:
            return out
        # d³Q/du³ = L³ (1/v) d/dt [w / v²] with w = P'' - (T·P'')T, dv/dt = T·P''.
        p3 = ders[3]
        dT = normal_part / v_safe
        dw = p3 - ((dT * p2).sum(-1, keepdim=True) + (tangent * p3).sum(-1, keepdim=True)) \
            * tangent - along * dT
        third = (dw / v_safe**2 - 2 * normal_part * along / v_safe**3) / v_safe
        out.append(third * L**3)
        return out


def reparametrize(curve: Curve, method="table", **options) -> ArcLengthCurve:
    """Reparametrise ``curve`` by normalised arc length ``u = s/L`` (constant speed ``L``).

    Args:
        curve: any [`Curve`][torcharc.Curve].
        method: ``"table"`` (default), ``"newton"``, ``"ode"`` or a config object.
        **options: fields of the method's config (e.g. ``tol=1e-12``).

    Returns:
        an [`ArcLengthCurve`][torcharc.ArcLengthCurve].

    Example:
        >>> import torch, torcharc
        >>> q = torcharc.reparametrize(torcharc.Bezier(torch.tensor([[0., 0], [0, 1], [3, 1]])))
        >>> q.speed(torch.linspace(0, 1, 5)).std() < 1e-4 * q.length
        tensor(True)
    """
    return ArcLengthCurve(curve, method, **options)


class ConstantSpeedSamples(NamedTuple):
    """Points equally spaced in arc length and the curve parameters they came from.

    Attributes:
        points: ``(*batch, n, D)``.
        t: ``(*batch, n)``.
    """

    points: Tensor
    t: Tensor


class PackedSamples(NamedTuple):
    """Points equally spaced in arc length, a different count per curve, stored packed.

    What ``sample_constant_speed(ragged_batch, spacing=...)`` returns: curve ``b`` owns rows
    ``offsets[b]:offsets[b + 1]``.

    Attributes:
        points: ``(Σ n_b, D)``.
        t: ``(Σ n_b,)``.
        offsets: ``(B + 1,)`` int64.
    """

    points: Tensor
    t: Tensor
    offsets: Tensor

    def split(self) -> list[tuple[Tensor, Tensor]]:
        """``[(points_b, t_b)]``, one pair per curve."""
        counts = self.offsets.diff().tolist()
        return list(zip(self.points.split(counts), self.t.split(counts), strict=True))


def sample_constant_speed(curve: Curve, n: int | None = None, *, spacing=None,
                          method="table", table=None,
                          **options) -> ConstantSpeedSamples | PackedSamples:
    """Points equally spaced in arc length: what a constant-speed animation shows.

    Exactly one of:

    - ``n``: that many points per curve from start to end, at ``u = k/(n-1)``;
    - ``spacing``: a distance (number or ``(*batch,)``); points at ``s = 0, spacing,
      2·spacing, …`` up to the longest curve's end. Each curve gets the same count
      ``floor(max L / spacing) + 1``; points past a shorter curve's end repeat its end
      point (their ``t`` is 1). A ragged batch (curves of different sizes, see
      [`ControlPointCurve.from_packed`][torcharc.ControlPointCurve.from_packed]) gets
      ``floor(L_b / spacing) + 1`` points per curve instead, packed
      ([`PackedSamples`][torcharc.PackedSamples]).

    A float16 or bfloat16 curve is sampled in float32 (autocast disabled inside) and its
    points and ``t`` are returned in its dtype.

    Args:
        curve: any [`Curve`][torcharc.Curve].
        method, table, **options: as [`invert`][torcharc.invert].

    Returns:
        [`ConstantSpeedSamples`][torcharc.ConstantSpeedSamples] ``(points, t)``, or
            [`PackedSamples`][torcharc.PackedSamples] for ``spacing=`` on a ragged batch.

    Raises:
        ValueError: both or neither of ``n`` and ``spacing``; ``n < 2``; ``spacing <= 0``;
            a ``spacing`` that would need more than ``MAX_SPACING_POINTS`` points per curve.
    """
    p = prepare(curve, method, M.INVERSION_METHODS, options, table)
    if (n is None) == (spacing is None):
        raise ValueError("give exactly one of n (a point count) and spacing (a distance)")
    with p.computing():
        return p.answer(_sample(p.work, n, spacing, p.config, table=table,
                                packed=is_ragged(curve)))


def _sample(curve: Curve, n, spacing, config: M.Method, *, table,
            packed: bool) -> ConstantSpeedSamples | PackedSamples:
    """The body of `sample_constant_speed` on a prepared curve; ``packed``: the curve is a
    ragged batch (whose ``spacing=`` samples are packed), decided on the caller's curve, not
    its float32 view."""
    if n is not None:
        n = check_positive_int("n", n, minimum=2)
        u = torch.linspace(0.0, 1.0, n, dtype=curve.dtype, device=curve.device)
        t = inverse(curve, u, config, normalized=True, table=table)
    else:
        step = as_float_tensor("spacing", spacing, dtype=curve.dtype, device=curve.device)
        if not bool((step > 0).all()) or not bool(torch.isfinite(step).all()):
            raise ValueError(f"spacing must be positive and finite, got {spacing!r}")
        table = config.table_for(curve, table)
        L = config.total_length(curve, table)
        step = step.expand(curve.batch_shape) if step.ndim else step
        count = _spacing_count(L, step)
        k = torch.arange(count, dtype=curve.dtype, device=curve.device)
        s = k * step.unsqueeze(-1) if step.ndim else k * step
        t = inverse(curve, s, config, table=table)
        if packed:
            return _packed(curve(t), t, L, step)
    return ConstantSpeedSamples(curve(t), t)


def _packed(points: Tensor, t: Tensor, L: Tensor, step: Tensor) -> PackedSamples:
    """Keep each curve's ``floor(L_b / step) + 1`` leading samples, packed."""
    counts = torch.floor(L.detach() / step).to(torch.int64) + 1                     # (B,)
    keep = torch.arange(t.shape[-1], device=t.device) < counts.unsqueeze(-1)        # (B, N)
    offsets = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
    return PackedSamples(points[keep], t[keep], offsets)


# The most points a spacing= request may ask for per curve (8e7 float64 targets are ~0.6 GB,
# and every method makes several temporaries of that size).
MAX_SPACING_POINTS = 10_000_000


def _spacing_count(L: Tensor, step: Tensor) -> int:
    """Points per curve for ``spacing=step``: ``floor(max L / step) + 1``, bounded."""
    ratio = (L.detach() / step).max() if L.numel() else L.new_zeros(())
    count = float(torch.floor(ratio).item()) + 1 if math.isfinite(float(ratio)) else math.inf
    if count > MAX_SPACING_POINTS:
        raise ValueError(f"spacing={float(step.min()):g} would need {count:.3g} points per "
                         f"curve (longest length {float(L.detach().max()):g}), more than the "
                         f"limit of {MAX_SPACING_POINTS:,}; use a larger spacing")
    return int(count)
