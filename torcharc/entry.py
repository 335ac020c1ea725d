"""``arc_length`` and ``invert``, and the one preparation step of every public entry point.

This module sits above the method configs (``torcharc.methods``) and everything they use:
an entry point checks what it is given here, once, and then trusts it all the way down.
``prepare`` is that step: the curve check, the precision boundary (a
float16/bfloat16 curve is computed on its explicit float32 view, with autocast off, and the
answer is rounded to its dtype), the method config, and a prebuilt table's check. The entry
points of the layers above (``reparametrize``, ``sample_constant_speed``, ``animate``, the
losses and diagnostics) prepare once and then call ``measure`` and
``inverse`` (the queries and the empty batch, then the config's own
work), never the public functions again.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from . import methods as M
from ._precision import cast, guarded, is_half, no_autocast
from ._queries import check_curve, expand_shared, is_empty, queries
from .curves.base import Curve
from .curves.float32 import float32_view
from .curves.measuring import measuring

Tensor = torch.Tensor


@dataclass(frozen=True)
class Prepared:
    """What ``prepare`` hands to the work behind an entry point.

    Attributes:
        curve: the caller's curve.
        work: the curve the computation runs on: ``curve`` itself, or for a half-precision
            curve (or inside ``torch.autocast``) its float32 view (the view of ``table``
            when one was given, so the table answers for it).
        config: the resolved method config, or ``None`` when no method was asked for.
        table: the caller's prebuilt table (checked later, by the config), or ``None``.
    """

    curve: Curve
    work: Curve
    config: M.Method | None
    table: object = None

    @property
    def guarded(self) -> bool:
        """Whether the work runs behind the precision boundary."""
        return self.work is not self.curve or guarded(self.curve)

    def computing(self):
        """The context the work runs in: autocast off behind the precision boundary; else
        the curve's derived data made once for the whole call (see `measuring`: a call
        evaluates its curve many times)."""
        if self.guarded:
            return no_autocast(self.curve.device)
        return measuring(self.curve)

    def answer(self, value):
        """``value``'s floating tensors in the caller's dtype (a no-op for other curves)."""
        return cast(value, self.curve.dtype) if self.guarded else value


def prepare(curve, method=None, allowed: tuple[str, ...] = (), options: dict | None = None,
            table=None) -> Prepared:
    """The one preparation step of a public entry point.

    Checks ``curve`` (a [`Curve`][torcharc.Curve] whose tensors are not under ``vmap``),
    crosses the precision boundary, and resolves ``method`` plus keyword ``options`` into a
    config of one of the ``allowed`` methods (``method=None``: no config).

    Raises:
        TypeError: ``curve`` is not a Curve, a config of a method not allowed, an unknown
            option.
        ValueError: an unknown method name, a bad option value, table options next to a
            prebuilt ``table``, a ``table`` built on a half-precision curve itself in
            half precision.
    """
    check_curve(curve)
    work = curve
    if guarded(curve):               # float16/bfloat16, or autocast: computed in float32
        built_on = getattr(table, "curve", None)
        if built_on is curve and is_half(curve.dtype):
            raise ValueError(
                f"table= was built on the {curve.dtype} curve itself; the arc length of a half "
                f"precision curve is computed in float32, so reuse the table of its float32 "
                f"view (e.g. reparametrize(curve).table, whose table answers for the curve)")
        work = float32_view(curve, reuse=built_on)
    config = None if method is None else M.resolve(method, allowed, dict(options or {}), table)
    return Prepared(curve, work, config, table)


def measure(curve: Curve, t, config: M.Method, table=None) -> Tensor:
    """``L`` (``t=None``) or ``s(t)`` of a prepared curve by ``config``: the queries and the
    empty batch, then ``Method.arc_length``."""
    if t is None:
        if any(d == 0 for d in curve.batch_shape):
            config.table_for(curve, table)               # options are still checked
            return torch.zeros(curve.batch_shape, dtype=curve.dtype, device=curve.device)
        return config.arc_length(curve, None, table=table)
    t, _, scalar = queries("t", t, curve)
    if is_empty(curve, t):
        config.table_for(curve, table)
        return torch.zeros(*curve.batch_shape, t.shape[-1], dtype=curve.dtype,
                           device=curve.device)
    out = config.arc_length(curve, expand_shared(t.clamp(0.0, 1.0), curve), table=table)
    return out.squeeze(-1) if scalar else out


def inverse(curve: Curve, s, config: M.Method, *, normalized: bool = False, wrap: bool = False,
            table=None) -> Tensor:
    """``t`` at distances (or fractions) ``s`` of a prepared curve by ``config``: the queries
    and the empty batch, then ``Method.invert``."""
    x, shared, scalar = queries("u" if normalized else "s", s, curve)
    if is_empty(curve, x):
        config.table_for(curve, table)
        return torch.zeros(*curve.batch_shape, x.shape[-1], dtype=curve.dtype,
                           device=curve.device)
    t = config.invert(curve, x, shared=shared, normalized=normalized, wrap=wrap, table=table)
    return t.squeeze(-1) if scalar else t


def arc_length(curve, t=None, *, method="quadrature", table=None, **options) -> Tensor:
    """Arc length ``s(t) = ∫_0^t ‖P'(u)‖ du``, or the total length ``L = s(1)``.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        t: parameters ``(N,)`` (shared) or ``(*batch, N)``, or ``None`` for ``L``.
        method: ``"quadrature"`` (adaptive Gauss–Legendre, default), ``"ode"`` (solve
            ``ds/dt = ‖P'‖``; by default with torcharc's own batched Dormand–Prince, in which
            every piece of every curve has its own step size, ``backend="torchdiffeq"`` for
            torchdiffeq's solvers), ``"table"`` (an
            [`ArcLengthTable`][torcharc.ArcLengthTable]; ``s(t)`` from its interpolant), or a
            config object from [`torcharc.methods`][torcharc.methods].
        table: a prebuilt table for ``method="table"`` (else one is built from ``options``).
        **options: fields of the method's config (e.g. ``tol=1e-10``, ``rtol=1e-8``).

    Returns:
        ``L`` of shape ``(*batch,)`` when ``t`` is None, else ``s`` of shape ``(*batch, N)``.
            Gradients reach ``t`` and the curve's parameters (through the quadrature, the
            table's knots, or for ``"ode"`` the quadrature too on the torcharc backend).

    A float16 or bfloat16 curve is measured in float32, with the float32 defaults (autocast
    disabled inside), and the result is rounded to its dtype.

    Raises:
        TypeError: ``curve`` is not a Curve, an unknown option.
        ValueError: an unknown method, ``t`` of a shape that does not fit the batch.

    Shape:
        - ``t``: ``(N,)``, ``(*batch, N)`` or a scalar (then ``s`` is ``(*batch,)``).
        - returns: ``(*batch,)`` or ``(*batch, N)``.

    Example:
        >>> import math, torch, torcharc
        >>> L = torcharc.arc_length(torcharc.Circle(torch.tensor(2.0, dtype=torch.float64)))
        >>> abs(float(L) - 4 * math.pi) < 1e-12
        True
    """
    p = prepare(curve, method, M.LENGTH_METHODS, options, table)
    with p.computing():
        return p.answer(measure(p.work, t, p.config, table))


def invert(curve, s, *, method="table", normalized: bool = False, table=None,
           wrap: bool = False, **options) -> Tensor:
    """Curve parameters ``t`` with ``s(t) = s``: the inverse of the arc-length function.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        s: target distances ``(N,)`` shared by the batch or ``(*batch, N)``, or a scalar;
            with ``normalized=True`` fractions ``u = s / L`` of each curve's length.
        method: ``"table"`` (binary search + interpolation in an
            [`ArcLengthTable`][torcharc.ArcLengthTable], default), ``"ode"`` (solve
            ``dt/ds = 1/‖P'(t)‖``; by default with torcharc's own batched Dormand–Prince, in
            which every target or piece has its own step size, ``backend="torchdiffeq"`` for
            torchdiffeq's solvers), ``"newton"`` (safeguarded Newton from the table's
            estimate), or a config object from [`torcharc.methods`][torcharc.methods].
        normalized: interpret ``s`` as ``u ∈ [0, 1]``.
        table: a prebuilt table of this very curve, reused by ``"table"`` and ``"newton"``
            (build it once per batch of curves and keep it while their parameters are
            unchanged).
        wrap: for closed curves, take distances modulo ``L`` (loops); otherwise distances
            are clamped to ``[0, L]``.
        **options: fields of the method's config (e.g. ``max_iterations=8``, ``rtol=1e-9``,
            ``size=512``).

    Returns:
        ``t`` of shape ``(*batch, N)`` (``(*batch,)`` for a scalar ``s``), in ``[0, 1]``;
            ``t = 0`` at ``s = 0`` and ``t = 1`` at ``s = L``. For a zero-length curve
            ``t = u``. Gradients reach ``s`` and the curve's parameters without
            differentiating the search or the solver: ``"ode"`` (every backend) and
            ``"newton"`` attach them by the implicit-function theorem
            (``∂t/∂s = 1/‖P'(t)‖``, ``∂t/∂θ = -(∂s/∂θ)/‖P'(t)‖``, with ``s(t; θ)`` from the
            differentiable quadrature), ``"table"`` through the table's own ``t(s)``,
            differentiable in its knots' ``s_k`` and speeds.

    A float16 or bfloat16 curve is inverted in float32, with the float32 defaults (autocast
    disabled inside), and ``t`` is rounded to its dtype.

    Raises:
        TypeError: ``curve`` is not a Curve, ``s`` not floating, an unknown option.
        ValueError: an unknown method, ``s`` of a shape that does not fit the batch, a
            ``table`` built for another curve, ``table`` with ``"ode"``, or table options
            (``size=``, ``tol=``…) next to a prebuilt ``table``.

    Shape:
        - ``s``: ``(N,)``, ``(*batch, N)`` or a scalar.
        - returns: ``(*batch, N)`` (``(*batch,)`` for a scalar ``s``).
    """
    p = prepare(curve, method, M.INVERSION_METHODS, options, table)
    with p.computing():
        return p.answer(inverse(p.work, s, p.config, normalized=normalized, wrap=wrap,
                                table=table))
