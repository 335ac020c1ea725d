"""Losses for learning with curves: constant speed, length, and a parametrisation-free distance.

Each function returns one value per curve, shape ``(*batch,)``, differentiable with respect
to everything the curves are made of; reduce it (``.mean()``, ``.sum()``) as the training
loop needs. Formulas use the symbols of the conventions page: ``t`` the curve parameter,
``v(t) = ‖P'(t)‖`` the speed, ``L = ∫_0^1 v(t) dt`` the length, ``u = s/L``. A float16 or
bfloat16 curve is measured in float32 (autocast disabled inside) and its loss returned in
its own dtype.
"""

from __future__ import annotations

import math

import torch

from . import methods as M
from ._validation import as_float_tensor, broadcast_shapes, check_device, check_positive_int
from .arclength.gauss import gauss_legendre
from .arclength.pieces import curve_breakpoints
from .entry import inverse, measure, prepare

Tensor = torch.Tensor

__all__ = ["arc_length_distance", "constant_speed_loss", "length_loss"]


def _safe_divide(num: Tensor, den: Tensor) -> Tensor:
    """``num / den`` where ``den > 0``, else 0; the gradient stays finite where ``den = 0``."""
    positive = den > 0
    return torch.where(positive, num / torch.where(positive, den, torch.ones_like(den)),
                       torch.zeros_like(num))


def _safe_sqrt(x: Tensor) -> Tensor:
    """``√x`` with gradient 0 (not infinity) at ``x = 0``."""
    positive = x > 0
    return torch.where(positive, torch.sqrt(torch.where(positive, x, torch.ones_like(x))),
                       torch.zeros_like(x))


def constant_speed_loss(curve, *, nodes: int = 8, intervals: int = 4,
                        normalized: bool = True) -> Tensor:
    """How far a curve is from moving at constant speed in its own parameter ``t``.

    With ``v(t) = ‖P'(t)‖`` and ``L = ∫_0^1 v(t) dt`` (the mean speed over ``t ∈ [0, 1]``):

        R = ∫_0^1 (v(t) - L)² dt / L²        (normalized=True, default)
        R = ∫_0^1 (v(t) - L)² dt             (normalized=False)

    the variance of the speed about its mean, relative to the squared mean when
    ``normalized``. ``R = 0`` exactly when ``t`` is already proportional to arc length
    (``t = u``), so as a regulariser it pulls a learned curve's own parameter towards its
    arc-length parametrisation without moving its path; normalised, it does not depend on
    the curve's size. Both integrals use one composite Gauss–Legendre rule (``intervals``
    equal sub-intervals in every piece between [`breakpoints`][torcharc.Curve.breakpoints],
    ``nodes`` points each), so ``R >= 0`` also numerically; a zero-length curve gives 0.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        nodes: Gauss–Legendre points per sub-interval.
        intervals: sub-intervals per piece of the curve.
        normalized: divide by ``L²`` (scale-free) or not (units of length²).

    Returns:
        ``R`` per curve.

    Raises:
        TypeError: ``curve`` is not a Curve; ``nodes`` or ``intervals`` not an int.
        ValueError: ``nodes`` or ``intervals`` < 1.

    Shape:
        - returns: ``(*batch,)``.

    Example:
        >>> import torch, torcharc
        >>> line = torcharc.Bezier(torch.tensor([[0., 0.], [1., 0.], [2., 0.]]))
        >>> float(torcharc.losses.constant_speed_loss(line)) < 1e-12
        True
    """
    p = prepare(curve)
    nodes = check_positive_int("nodes", nodes)
    intervals = check_positive_int("intervals", intervals)
    with p.computing():
        return p.answer(_constant_speed_loss(p.work, nodes, intervals, normalized))


def _constant_speed_loss(curve, nodes: int, intervals: int, normalized: bool) -> Tensor:
    edges = curve_breakpoints(curve).detach()                        # (*batch, K + 1)
    x, w = gauss_legendre(nodes, curve.dtype, curve.device)
    frac = torch.arange(intervals + 1, dtype=curve.dtype, device=curve.device) / intervals
    lo, hi = edges[..., :-1], edges[..., 1:]
    sub = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * frac          # (*batch, K, I + 1)
    a, h = sub[..., :-1], sub[..., 1:] - sub[..., :-1]               # (*batch, K, I)
    t = (a.unsqueeze(-1) + h.unsqueeze(-1) * x).flatten(-3)          # (*batch, K·I·n)
    weights = (h.unsqueeze(-1) * w).flatten(-3)                      # sums to 1 per curve
    v = curve.speed(t)                                               # (*batch, M)
    L = (weights * v).sum(-1)
    variance = (weights * (v - L.unsqueeze(-1)) ** 2).sum(-1)
    return _safe_divide(variance, L * L) if normalized else variance


def length_loss(curve, target=None, *, relative: bool = False, method="quadrature",
                **options) -> Tensor:
    """A length penalty (no ``target``) or a target-length loss.

    With ``L`` the length of each curve:

        ℓ = L                        (target=None: a penalty, e.g. λ·ℓ for short paths)
        ℓ = (L - L*)²                (target L*)
        ℓ = ((L - L*) / L*)²         (target L*, relative=True)

    Args:
        curve: a [`Curve`][torcharc.Curve].
        target: the wanted length ``L*``: a number, or a tensor that broadcasts against the
            curve's batch shape (one target per curve). Positive when ``relative``.
        relative: measure the error relative to the target (scale-free).
        method, **options: how ``L`` is measured, as [`torcharc.arc_length`][torcharc.arc_length]
            (``"quadrature"`` by default; ``method="table", size=64`` is cheaper in a
            training loop, to the table's accuracy).

    Returns:
        ``ℓ`` per curve.

    Raises:
        TypeError: ``curve`` is not a Curve; ``target`` not a floating tensor or number.
        ValueError: ``target`` whose shape does not broadcast against the batch, or on
            another device; a number ``target <= 0`` with ``relative=True``, or ``< 0``.

    Shape:
        - ``target``: scalar or broadcastable to ``(*batch,)``.
        - returns: ``(*batch,)``.

    Example:
        >>> import torch, torcharc
        >>> seg = torcharc.Bezier(torch.tensor([[0., 0.], [3., 4.]]))
        >>> torcharc.losses.length_loss(seg, 4.0)
        tensor(1.)
    """
    p = prepare(curve, method, M.LENGTH_METHODS, options)
    with p.computing():
        return p.answer(_length_loss(p.work, target, relative, p.config))


def _length_loss(curve, target, relative: bool, config: M.Method) -> Tensor:
    length = measure(curve, None, config)
    if target is None:
        return length
    if isinstance(target, (int, float)) and not isinstance(target, bool):
        if not math.isfinite(target) or target < 0 or (relative and target == 0):
            need = "> 0 with relative=True" if relative else ">= 0"
            raise ValueError(f"target must be a finite length {need}, got {target!r}")
    target = as_float_tensor("target", target, dtype=curve.dtype,
                             device=None if isinstance(target, Tensor) else curve.device)
    check_device("target", target, curve.device)
    try:
        broadcast_shapes(target.shape, length.shape)
    except RuntimeError as err:
        raise ValueError(f"target must be a scalar or broadcast against the batch shape "
                         f"{tuple(length.shape)}, got shape {tuple(target.shape)}") from err
    error = length - target
    if relative:
        error = error / target
    return error * error


def arc_length_distance(curve_a, curve_b, n: int = 64, *, squared: bool = True,
                        method="table", **options) -> Tensor:
    """Distance between two batches of curves compared at equal fractions of their lengths.

    With ``Q_A(u) = P_A(t_A(u))`` the point where curve ``A`` has covered the fraction ``u``
    of its length (``s_A(t_A(u)) = u·L_A``), and the same for ``B``:

        D²(A, B) = ∫_0^1 ‖Q_A(u) - Q_B(u)‖² du,      D = √D²

    integrated by the trapezoidal rule on ``n`` equally spaced ``u`` (end points included).
    ``D`` depends only on the two *paths* and their directions, not on how fast each curve's
    own parameter ``t`` runs along them: a model that traces the right path at a different
    pace is not penalised, unlike the mean squared distance at equal ``t``. ``D = 0`` iff
    the paths coincide (up to the sampling). Curves are compared from ``t = 0`` onwards:
    a reversed path, or a closed loop started elsewhere, counts as different.

    Args:
        curve_a, curve_b: [`Curve`][torcharc.Curve] s of the same ``dim``, dtype and device,
            whose batch shapes broadcast.
        n: number of fractions ``u_k = k/(n-1)`` (``>= 2``).
        squared: return ``D²`` (default: smooth everywhere, the usual loss) or ``D``
            (gradient taken as 0 where ``D = 0``).
        method, **options: how each curve is inverted, as [`torcharc.invert`][torcharc.invert]
            (default ``"table"``; e.g. ``size=64`` for a fixed, cheap table).

    Returns:
        ``D²`` (or ``D``) per pair of curves.

    Raises:
        TypeError: an argument that is not a Curve; curves of different dtypes.
        ValueError: different ``dim`` or device, batch shapes that do not broadcast,
            ``n < 2``.

    Shape:
        - returns: ``broadcast(batch_a, batch_b)``.

    Example:
        >>> import torch, torcharc
        >>> even = torcharc.Bezier(torch.tensor([[0., 0.], [2., 0.]]))    # x = 2t
        >>> eager = torcharc.Bezier(torch.tensor([[0., 0.], [.5, 0.], [2., 0.]]))  # x = t + t²
        >>> float(torcharc.losses.arc_length_distance(even, eager)) < 1e-10
        True
    """
    a = prepare(curve_a, method, M.INVERSION_METHODS, options)
    b = prepare(curve_b)
    n = check_positive_int("n", n, minimum=2)
    if curve_a.dim != curve_b.dim:
        raise ValueError(f"curve_a and curve_b must live in the same space, got dim "
                         f"{curve_a.dim} and {curve_b.dim}")
    if curve_a.dtype != curve_b.dtype:
        raise TypeError(f"curve_a and curve_b must have the same dtype, got {curve_a.dtype} "
                        f"and {curve_b.dtype}; convert one with .to(dtype)")
    if curve_a.device != curve_b.device:
        raise ValueError(f"curve_a is on {curve_a.device} but curve_b is on "
                         f"{curve_b.device}; move one with .to(device)")
    try:
        broadcast_shapes(curve_a.batch_shape, curve_b.batch_shape)
    except RuntimeError as err:
        raise ValueError(f"batch shapes do not broadcast: curve_a has batch shape "
                         f"{tuple(curve_a.batch_shape)} and curve_b "
                         f"{tuple(curve_b.batch_shape)}") from err
    with a.computing():
        return a.answer(_arc_length_distance(a.work, b.work, n, squared, a.config))


def _arc_length_distance(curve_a, curve_b, n: int, squared: bool, config: M.Method) -> Tensor:
    u = torch.linspace(0.0, 1.0, n, dtype=curve_a.dtype, device=curve_a.device)
    points = []
    for curve in (curve_a, curve_b):
        t = inverse(curve, u, config, normalized=True)
        points.append(curve(t))                                      # (*batch, n, D)
    gap = points[0] - points[1]
    sq = (gap * gap).sum(-1)                                         # (*batch, n)
    w = torch.full((n,), 1.0 / (n - 1), dtype=u.dtype, device=u.device)
    w[0] = w[-1] = 0.5 / (n - 1)
    d2 = (sq * w).sum(-1)
    return d2 if squared else _safe_sqrt(d2)

