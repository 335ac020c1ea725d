"""The abstract ``Curve``: write a family's geometry once, get every query for free."""

from __future__ import annotations

import abc
import math

import numpy as np
import torch
from torch import nn

from .._copy import deepcopy_detached
from .._math import cached, safe_norm
from .._precision import compute_dtype, guarded
from .._validation import as_float_tensor, broadcast_batch, check_device

Tensor = torch.Tensor


class Curve(nn.Module, metaclass=abc.ABCMeta):
    """Abstract base of every curve: a batch of maps ``t -> P(t)`` from ``[0, 1]`` to ``R^D``.

    A family implements [`_derivatives`][torcharc.Curve._derivatives] (position and its exact
    ``t``-derivatives) and the properties [`batch_shape`][torcharc.Curve.batch_shape],
    [`dim`][torcharc.Curve.dim], `dtype` and `device`; everything else — speed, arc length,
    inversion, sampling — is built on that by torcharc.

    **Parameter convention.** ``t`` is clamped to ``[0, 1]``: a value outside is evaluated at
    the nearest end (as ``t`` creeps past 1 by rounding in animation loops, an error would
    be a trap, and a check would cost a device sync on every call). Derivatives are taken
    with respect to this global ``t``.

    **Precision.** float16 and bfloat16 curves keep their tensors in that dtype, but are
    evaluated in float32 (each half tensor cast for the call, so gradients reach it) and
    answer in their own dtype: ``t`` is taken in float32 (a half ``t`` is widened exactly),
    and positions and derivatives are the float32 values rounded once. Inside
    ``torch.autocast`` evaluation runs with autocast disabled, in the curve's own dtype.

    It is abstract: instantiating ``Curve`` (or a subclass missing one of those) raises
    TypeError.

    Shape:
        - ``t``: ``(N,)`` shared by every curve of the batch, or ``(*batch, N)`` (any shape
          whose leading dimensions broadcast against [`batch_shape`][torcharc.Curve.batch_shape]),
          or a scalar.
        - returns: ``(*batch, N, D)`` (``(*batch, D)`` for a scalar ``t``).
    """

    def __deepcopy__(self, memo):
        # A curve made from a network's output holds a tensor with an autograd graph, which
        # torch does not deep-copy: the copy holds its values (see torcharc._copy).
        return deepcopy_detached(self, memo)

    # ------------------------------------------------------------------ what a family supplies
    @property
    @abc.abstractmethod
    def batch_shape(self) -> torch.Size:
        """Batch shape of the curves held by this module (``()`` for a single curve)."""
        ...

    @property
    @abc.abstractmethod
    def dim(self) -> int:
        """Dimension ``D`` of the space the curve lives in."""
        ...

    @property
    @abc.abstractmethod
    def dtype(self) -> torch.dtype:
        ...

    @property
    @abc.abstractmethod
    def device(self) -> torch.device:
        ...

    @property
    def closed(self) -> bool:
        """Whether ``P(1) == P(0)`` by construction (closed loops may wrap distances)."""
        return False

    @property
    def breakpoints(self) -> Tensor:
        """Piece boundaries in ``t``, from 0 to 1 inclusive, sorted.

        The curve is smooth (analytic) strictly between consecutive breakpoints and may be
        only C0/C1/C2 at them (segment joints, interior knots). Arc-length code integrates
        and interpolates piece by piece and never across a breakpoint.

        Shape: ``(K + 1,)`` shared by the batch, or ``(*batch, K + 1)`` when the pieces differ
        from curve to curve (e.g. an [`ArcLengthCurve`][torcharc.ArcLengthCurve]).
        """
        return torch.tensor([0.0, 1.0], dtype=self.dtype, device=self.device)

    @abc.abstractmethod
    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        """Return ``[P(t), P'(t), ..., P^(order)(t)]``, each of shape ``(*batch, N, D)``.

        ``t`` arrives validated and clamped, either of shape ``(N,)`` (shared) or
        ``(*batch, N)`` where ``batch`` is already broadcast with
        [`batch_shape`][torcharc.Curve.batch_shape].
        """
        ...

    # ------------------------------------------------------------------ what every curve gets
    def _prepare_t(self, t) -> tuple[Tensor, bool]:
        # Numbers and sequences are created on the curve's device; tensors must already be there.
        # A half-precision curve is evaluated in float32, at t as given (not rounded to half).
        device = None if isinstance(t, Tensor) else self.device
        t = as_float_tensor("t", t, dtype=compute_dtype(self.dtype), device=device)
        check_device("t", t, self.device)
        scalar = t.ndim == 0
        if scalar:
            t = t.reshape(1)
        elif t.ndim > 1:
            batch = broadcast_batch("the curve", self.batch_shape, "t", t.shape[:-1])
            t = t.expand(*batch, t.shape[-1])
        return t.clamp(0.0, 1.0), scalar

    def derivatives(self, t, order: int = 2) -> list[Tensor]:
        """Position and its first ``order`` derivatives with respect to ``t``, in one pass.

        Args:
            t: curve parameters in ``[0, 1]`` (clamped), see the class Shape.
            order: highest derivative wanted (``0`` position only, ``1`` adds velocity,
                ``2`` acceleration, ``3`` jerk).

        Returns:
            list of ``order + 1`` tensors of shape ``(*batch, N, D)``.

        Raises:
            TypeError: ``order`` is not an int, or ``t`` is not floating point.
            ValueError: ``order < 0``, ``t`` on another device, or a batch shape of ``t``
                that does not broadcast against [`batch_shape`][torcharc.Curve.batch_shape].
        """
        if isinstance(order, bool) or not isinstance(order, int):
            raise TypeError(f"order must be a non-negative int, got {type(order).__name__}")
        if order < 0:
            raise ValueError(f"order must be a non-negative int, got {order!r}")
        t, scalar = self._prepare_t(t)
        if guarded(self):
            from .float32 import evaluate

            out = evaluate(self, "_derivatives", t, order)
        else:
            out = self._derivatives(t, order)
        return [d.squeeze(-2) for d in out] if scalar else out

    def _derivative(self, t: Tensor, k: int) -> Tensor:
        """The ``k``-th derivative alone (same ``t`` contract as
        [`_derivatives`][torcharc.Curve._derivatives]).

        Arc-length code needs the velocity far more often than anything else; families whose
        derivatives are independent of each other override this to skip the lower orders.
        """
        return self._derivatives(t, k)[k]

    def _interval_velocity(self, lo: Tensor, hi: Tensor, y: Tensor) -> Tensor | None:
        """Velocity at ``lo + (hi - lo)·y`` of intervals that each lie on one piece, from
        the interval's own piece (``y = 1`` is the limit from inside it), or ``None``.

        From the family's `_velocity_polynomial` when it has one (piecewise polynomials:
        one polynomial per interval, then one matrix product for all nodes), else ``None``;
        callers go through ``torcharc.arclength.gauss.speed_at_intervals``, which evaluates
        the nodes one by one when this returns ``None``.

        Shapes: ``lo``, ``hi`` ``(*batch, I)`` with the curve's batch, ``y`` ``(n,)`` in
        ``[0, 1]``; returns ``(D, *batch, I, n)`` (coordinates first).
        """
        q = self._velocity_polynomial(lo, hi)
        if q is None:
            return None
        powers = torch.stack([y ** k for k in range(q.shape[-1])])
        return torch.matmul(q, powers)

    def _velocity_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        """Power-form coefficients of the velocity ``dP/dt`` on intervals that each lie on
        one piece, in the interval's own parameter ``y`` (``t = lo + (hi - lo)·y``), or
        ``None`` (the default: not a polynomial there).

        A hook for piecewise polynomials: the slow-point search then runs its Newton steps
        on polynomials instead of evaluating the curve at every step.

        Shapes: ``lo``, ``hi`` ``(*batch, I)`` with the curve's batch; returns
        ``(D, *batch, I, r)`` (coordinates first, ``r`` coefficients, lowest first).
        """
        return None

    def _row_velocity_polynomial(self, lo: Tensor, hi: Tensor, rows: Tensor) -> Tensor | None:
        """`_velocity_polynomial` of intervals ``[lo, hi]`` ``(R,)`` each on its own row
        ``rows`` ``(R,)`` of the curve's flattened batch: ``(D, R, r)``, or ``None`` (the
        default). The same values as the batched form's for those intervals (a table
        measures only its real intervals through it, not its rows' free slots)."""
        return None

    def _search_polynomial(self, lo: Tensor, hi: Tensor) -> Tensor | None:
        """`_velocity_polynomial` as the slow-point search takes it: where a family has none
        exact it may give a fit (a search needs the roots of ``P'·P''`` to a few units in the
        last place of ``t``, not speeds exact to rounding, which the tables' samples need)."""
        return self._velocity_polynomial(lo, hi)

    def _single(self, t, k: int, *, rounded: bool = True) -> Tensor:
        # rounded=False: a half-precision curve's result stays in float32 (for speed()).
        t, scalar = self._prepare_t(t)
        if guarded(self):
            from .float32 import evaluate

            out = evaluate(self, "_derivative", t, k, rounded=rounded)
        else:
            out = self._derivative(t, k)
        return out.squeeze(-2) if scalar else out

    def forward(self, t) -> Tensor:
        """Positions ``P(t)``, shape ``(*batch, N, D)``."""
        return self._single(t, 0)

    def velocity(self, t) -> Tensor:
        """``dP/dt``, shape ``(*batch, N, D)``."""
        return self._single(t, 1)

    def acceleration(self, t) -> Tensor:
        """``d²P/dt²``, shape ``(*batch, N, D)``."""
        return self.derivatives(t, 2)[2]

    def speed(self, t) -> Tensor:
        """``‖dP/dt‖``, shape ``(*batch, N)``; its gradient stays finite where it is 0."""
        # A half-precision curve's norm is taken in float32 (its squares overflow float16).
        return safe_norm(self._single(t, 1, rounded=False)).to(self.dtype)

    # ------------------------------------------------------------------ by arc length
    # Shortcuts to the library's functions, named after three.js's getLength, getPointAt and
    # getSpacedPoints. Each call measures the curve afresh (no hidden cache: the curve's
    # parameters may change between calls); to look up many times, build an ArcLengthTable
    # once and pass it as ``table=``.
    def arc_length(self, t=None, *, method="quadrature", table=None, **options) -> Tensor:
        """The total length ``L``, or ``s(t)`` at parameters ``t``:
        [`torcharc.arc_length`][torcharc.arc_length]``(self, t, ...)`` (three.js
        ``getLength()``, ``getLengths()``).

        Shape:
            - ``t``: as [`torcharc.arc_length`][torcharc.arc_length]; ``None`` for ``L``.
            - returns: ``(*batch,)`` for ``L``; ``(*batch, N)`` for ``s(t)``.
        """
        from .. import arc_length

        return arc_length(self, t, method=method, table=table, **options)

    def point_at(self, u, *, method="table", table=None, **options) -> Tensor:
        """Points at normalised arc length ``u = s/L`` in ``[0, 1]``: ``self(t(u))``, with
        ``t(u)`` from [`invert`][torcharc.invert]``(self, u, normalized=True, ...)``
        (three.js ``getPointAt(u)``).

        Shape:
            - ``u``: ``(N,)`` shared, ``(*batch, N)``, or a scalar.
            - returns: ``(*batch, N, D)`` (``(*batch, D)`` for a scalar ``u``).
        """
        from .. import invert

        t = invert(self, u, normalized=True, method=method, table=table, **options)
        scalar = not isinstance(u, (Tensor, list, tuple)) or (
            isinstance(u, Tensor) and u.ndim == 0)
        return self(t.unsqueeze(-1)).squeeze(-2) if scalar else self(t)

    def spaced_points(self, n: int, *, method="table", table=None, **options) -> Tensor:
        """``n`` points equally spaced in arc length from start to end (``u = k/(n-1)``):
        the points of [`sample_constant_speed`][torcharc.sample_constant_speed]``(self, n,
        ...)``. three.js ``getSpacedPoints(divisions)`` gives ``divisions + 1`` points.

        Shape:
            - returns: ``(*batch, n, D)``.
        """
        from .. import sample_constant_speed

        return sample_constant_speed(self, n, method=method, table=table, **options).points

    def extra_repr(self) -> str:
        return f"batch_shape={tuple(self.batch_shape)}, dim={self.dim}"


class ControlPointCurve(Curve):
    """A curve defined by a tensor of control data ``(*batch, n, D)`` stored on the module.

    The tensor is a learnable ``nn.Parameter`` when ``learnable=True`` and a buffer otherwise;
    either way ``.to(device, dtype)`` moves it and gradients flow to it when it requires them.

    A constructor returns an instance of its family, always. Curves of one family whose
    control data differ in size form a *ragged batch*, made by a classmethod of the families
    that list their per-curve arguments in ``RAGGED`` (``(name, row ndim)`` pairs): a list of
    per-curve tensors through [`ragged`][torcharc.ControlPointCurve.ragged], or packed rows
    with offsets through [`from_packed`][torcharc.ControlPointCurve.from_packed]. Either
    returns a [`RaggedCurve`][torcharc.RaggedCurve] of batch shape ``(B,)``; the plain
    constructor given a list of tensors raises TypeError pointing to them.
    """

    RAGGED: tuple[tuple[str, int], ...] = ()

    @classmethod
    def ragged(cls, *args, **kwargs):
        """A ragged batch of ``B`` curves of this family, one per tensor of the per-curve lists.

        Takes the constructor's arguments, with each per-curve argument (the control points,
        and e.g. Hermite's ``tangents`` or a B-spline's ``knots`` and ``weights``) given as a
        list of ``B`` tensors of different sizes; the other arguments are shared by the batch
        (``closed`` may also be a list of ``B`` bools).

        Returns:
            a [`RaggedCurve`][torcharc.RaggedCurve] of batch shape ``(B,)``.

        Raises:
            TypeError: the family takes no ragged batches, or a per-curve argument is not a
                list of tensors.

        Example:
            >>> import torch, torcharc
            >>> batch = torcharc.BezierSpline.ragged(
            ...     [torch.rand(4, 2), torch.rand(7, 2)], degree=3)
            >>> batch.batch_shape, isinstance(batch, torcharc.RaggedCurve)
            (torch.Size([2]), True)
        """
        from .ragged import RaggedCurve

        return RaggedCurve.from_call(cls, args, kwargs)

    @classmethod
    def from_packed(cls, values, offsets, **options):
        """A ragged batch of ``B`` curves from packed rows and offsets.

        Args:
            values: every curve's control rows one after another, ``(Σ n_b, D)``.
            offsets: ``(B + 1,)`` integer tensor, curve ``b`` owning rows
                ``offsets[b]:offsets[b + 1]``.
            **options: the family's other arguments, shared by the batch; a further
                per-curve argument (e.g. Hermite's ``tangents``) as ``(values, offsets)``.

        Returns:
            a [`RaggedCurve`][torcharc.RaggedCurve] of batch shape ``(B,)``.
        """
        from .ragged import RaggedCurve

        return RaggedCurve.from_packed(cls, values, offsets, **options)

    @classmethod
    def _one_batch(cls, name: str, value):
        """``value`` unless it is a list of per-curve tensors (a ragged batch), which the
        constructor does not take: that is an error that points to ``ragged``."""
        if (isinstance(value, (list, tuple)) and value
                and all(isinstance(v, (Tensor, np.ndarray)) for v in value)):
            raise TypeError(
                f"{name} of {cls.__name__}(...) must be one tensor (*batch, n, D), got a list "
                f"of {len(value)} per-curve tensors; a batch of curves of different sizes is "
                f"made by {cls.__name__}.ragged([...], ...) (or {cls.__name__}.from_packed), "
                f"which returns a torcharc.RaggedCurve")
        return value

    def _store(self, name: str, value: Tensor, learnable: bool) -> None:
        if learnable:
            self.register_parameter(name, nn.Parameter(value))
        else:
            self.register_buffer(name, value)

    @property
    def _reference(self) -> Tensor:
        """The tensor that defines batch shape, dimension, dtype and device."""
        return self.control_points

    @property
    def batch_shape(self) -> torch.Size:
        return self._reference.shape[:-2]

    @property
    def dim(self) -> int:
        return self._reference.shape[-1]

    @property
    def dtype(self) -> torch.dtype:
        return self._reference.dtype

    @property
    def device(self) -> torch.device:
        return self._reference.device


@cached(maxsize=32)
def _chebyshev_fit(r: int, dtype: torch.dtype, device: torch.device,
                   grad: bool) -> tuple[Tensor, Tensor]:
    """The ``r`` Chebyshev points of ``(0, 1)`` and the transposed inverse of their
    Vandermonde matrix ``(r, r)`` (built in float64; cached per autograd mode: one made
    without gradients may be an inference tensor)."""
    j = torch.arange(r, dtype=torch.float64)
    y = 0.5 - 0.5 * torch.cos((2 * j + 1) * math.pi / (2 * r))
    inverse = torch.linalg.inv(y.unsqueeze(-1) ** torch.arange(r, dtype=torch.float64))
    return y.to(dtype=dtype, device=device), inverse.T.contiguous().to(dtype=dtype,
                                                                      device=device)


def fitted_max_degree(dtype: torch.dtype) -> int:
    """Highest degree of a polynomial piece whose velocity `fitted_velocity_polynomial` may
    stand for in ``dtype``: its power form in an interval's own parameter holds the velocity
    to ~1e-12 of it at degree 8 in float64, but float32's digits go from degree 4 (a float32
    B-spline's length was off by 2e-7 at degree 4, 2e-6 at 5, 6e-5 at 7, measured): there
    degree 3 at most, and higher degrees are evaluated in their own basis."""
    return 8 if dtype == torch.float64 else 3


def fitted_velocity_polynomial(curve: Curve, lo: Tensor, hi: Tensor, r: int) -> Tensor:
    """Power-form coefficients ``(D, *batch, I, r)`` of the velocity on intervals
    ``[lo, hi]`` ``(*batch, I)`` that each lie on one polynomial piece of ``curve`` whose
    velocity has degree below ``r``, in the interval's own parameter ``y``: from ``r``
    samples at interior Chebyshev points (one evaluation of the velocity for every
    interval) and a Vandermonde solve, exact up to rounding times the points' small
    Lebesgue constant. For piecewise polynomials without a power form of their own."""
    y, inverse_t = _chebyshev_fit(r, lo.dtype, lo.device, torch.is_grad_enabled())
    t = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * y                  # (*batch, I, r)
    lead, count = t.shape[:-2], t.shape[-2]
    v = curve.velocity(t.reshape(*lead, count * r))
    v = v.reshape(*v.shape[:-2], count, r, v.shape[-1]).movedim(-1, 0)  # (D, *batch, I, r)
    return torch.matmul(v, inverse_t)
