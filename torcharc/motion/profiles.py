"""Speed profiles and timelines: animation time ``τ`` to distance ``s`` along a path.

A [`SpeedProfile`][torcharc.SpeedProfile] is a batched, differentiable map ``τ -> s(τ)`` on
``[0, T]`` with
its derivative ``ds/dτ`` (the speed). Every curve of a batch may have its own parameters:
pass them as tensors of shape ``(*batch,)`` (or ``(*batch, K)`` for keyed profiles). A
[`Timeline`][torcharc.Timeline] adds the playback clock: frames at an ``fps`` and a loop mode
(``"once"``, ``"loop"``, ``"ping-pong"``). Distances then go through any inversion method
(``s -> t``) and the curve (``t -> P``); [`torcharc.animate`][torcharc.animate] does all of that in
one call.

Profiles that need to know how far to go ([`ConstantSpeed`][torcharc.ConstantSpeed],
[`FixedDuration`][torcharc.FixedDuration], [`Ease`][torcharc.Ease],
[`Trapezoid`][torcharc.Trapezoid]) take ``length``; left as ``None`` it is filled with the curve
length by [`SpeedProfile.bind`][torcharc.SpeedProfile.bind] (which
[`torcharc.animate`][torcharc.animate] calls).
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable

import torch

from .._validation import as_float_tensor, check_choice, check_finite, check_positive_int

Tensor = torch.Tensor

__all__ = [
    "LOOP_MODES",
    "Checkpoints",
    "ConstantSpeed",
    "Ease",
    "FixedDuration",
    "PiecewiseLinearSpeed",
    "SpeedFunction",
    "SpeedProfile",
    "Timeline",
    "Trapezoid",
    "wrap_distance",
]

LOOP_MODES = ("once", "loop", "ping-pong")
EASINGS = ("smoothstep", "cubic", "sine")
EASE_ENDS = ("in-out", "in", "out")


# ---------------------------------------------------------------------------- helpers
def _tensors(**values) -> tuple[dict[str, Tensor], set[str]]:
    """Convert named numbers/tensors to finite floating tensors.

    Tensors keep their dtype and device; Python numbers and sequences become float64 on the
    CPU and are reported as *weak* (their dtype follows the tensors they meet, see
    `_harmonize`). ``None`` values are skipped.
    """
    out, weak = {}, set()
    for name, value in values.items():
        if value is None:
            continue
        if not isinstance(value, Tensor):
            weak.add(name)
        tensor = as_float_tensor(name, value, dtype=None if isinstance(value, Tensor)
                                 else torch.float64)
        check_finite(name, tensor)
        out[name] = tensor
    return out, weak


def _check_positive(name: str, value: Tensor, *, allow_zero: bool = False) -> None:
    bad = (value < 0) if allow_zero else (value <= 0)
    if bool(bad.any()):
        relation = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {relation} everywhere, got min {value.min().item():g}")


def _check_keys(times: Tensor, values: Tensor, names: tuple[str, str]) -> None:
    if times.ndim < 1 or values.ndim < 1:
        raise ValueError(f"{names[0]} and {names[1]} must have shape (*batch, K) or (K,), got "
                         f"{tuple(times.shape)} and {tuple(values.shape)}")
    if times.shape[-1] != values.shape[-1]:
        raise ValueError(f"{names[0]} and {names[1]} must have the same number of keys K, got "
                         f"shapes {tuple(times.shape)} and {tuple(values.shape)}")
    if times.shape[-1] < 2:
        raise ValueError(f"{names[0]} needs at least 2 keys, got shape {tuple(times.shape)}")
    try:
        torch.broadcast_shapes(times.shape[:-1], values.shape[:-1])
    except RuntimeError as err:
        raise ValueError(f"batch shapes of {names[0]} {tuple(times.shape)} and {names[1]} "
                         f"{tuple(values.shape)} do not broadcast") from err
    if bool((torch.diff(times, dim=-1) <= 0).any()):
        raise ValueError(f"{names[0]} must be strictly increasing along the last dimension")
    if bool((times[..., 0] < 0).any()):
        raise ValueError(f"{names[0]} must start at a time >= 0")


def _search(knots: Tensor, x: Tensor) -> tuple[Tensor, Tensor]:
    """Interval index ``k`` with ``knots[k] <= x < knots[k+1]`` (clamped to ``[0, K-2]``).

    ``knots`` is ``(K,)`` or ``(*kb, K)``, ``x`` is ``(*xb, N)``; returns the index and the
    knots expanded to the common batch shape (for `_gather`).
    """
    k = knots.shape[-1]
    if knots.ndim == 1:
        idx = torch.searchsorted(knots.detach(), x.detach().contiguous(), right=True) - 1
        return idx.clamp_(0, k - 2), knots
    batch = torch.broadcast_shapes(knots.shape[:-1], x.shape[:-1])
    kx = knots.expand(*batch, k)
    xx = x.expand(*batch, x.shape[-1])
    idx = torch.searchsorted(kx.detach().contiguous(), xx.detach().contiguous(), right=True) - 1
    return idx.clamp_(0, k - 2), kx


def _gather(values: Tensor, idx: Tensor) -> Tensor:
    """``values[..., idx]`` for keyed values ``(K,)`` or ``(*vb, K)`` and indices ``(*b, N)``."""
    if values.ndim == 1:
        return values[idx]
    batch = torch.broadcast_shapes(values.shape[:-1], idx.shape[:-1])
    return values.expand(*batch, values.shape[-1]).gather(-1, idx.expand(*batch, idx.shape[-1]))


def wrap_distance(s: Tensor, length: Tensor, closed: bool) -> Tensor:
    """Distances mapped onto a curve of length ``L``: modulo ``L`` if closed, else clamped.

    Args:
        s: distances, ``(*batch, N)``.
        length: curve lengths ``L``, ``(*batch,)``.
        closed: whether the curve is a closed loop.

    Returns:
        ``(*batch, N)``: closed, ``s mod L`` taken in ``(0, L]`` for ``s > 0`` (so a
        follower that stops after whole laps reads ``L``, not 0; ``L = 0`` gives 0); open,
        ``clamp(s, 0, L)``.
    """
    length = length[..., None]
    if closed:
        positive = length > 0
        safe = torch.where(positive, length, torch.ones_like(length))
        r = torch.remainder(s, safe)
        r = torch.where((r == 0) & (s > 0), safe.expand_as(r), r)
        return torch.where(positive, r, torch.zeros_like(s))
    return torch.minimum(s.clamp(min=0.0), length)


# ---------------------------------------------------------------------------- base class
class SpeedProfile:
    """Abstract base of speed profiles: a batched map ``τ -> s`` on ``[0, T]``.

    A subclass implements `_distance` and `_speed` for ``τ`` already clamped to
    ``[0, T]`` and the property [`duration`][torcharc.SpeedProfile.duration]. Before ``τ = 0`` the
    follower waits at ``s(0)``, after ``T`` at ``s(T)`` (speed 0 outside ``[0, T]``).

    Shape:
        - ``tau``: ``(N,)`` shared, ``(*batch, N)``, or a scalar.
        - [`distance`][torcharc.SpeedProfile.distance], [`speed`][torcharc.SpeedProfile.speed]:
          ``(*batch, N)`` (``(*batch,)`` for a scalar).
        - [`duration`][torcharc.SpeedProfile.duration],
          [`total_distance`][torcharc.SpeedProfile.total_distance]: ``(*batch,)``.
    """

    _fields: tuple[str, ...] = ()
    needs_length: bool = False

    # ------------------------------------------------------------ what a profile supplies
    @property
    def duration(self) -> Tensor:
        """Duration ``T`` of the motion, ``(*batch,)``."""
        raise NotImplementedError

    def _distance(self, tau: Tensor) -> Tensor:
        raise NotImplementedError

    def _speed(self, tau: Tensor) -> Tensor:
        raise NotImplementedError

    # ------------------------------------------------------------ what every profile gets
    def _set(self, **attrs) -> None:
        """Store parameters given as ``attr=(argument name, value)`` and harmonise dtypes."""
        params, weak = _tensors(**{name: value for name, value in attrs.values()})
        names = {name: attr for attr, (name, _) in attrs.items()}
        for name, value in params.items():
            setattr(self, names[name], value)
        for attr, (_name, value) in attrs.items():
            if value is None:
                setattr(self, attr, None)
        self._weak_fields = set(getattr(self, "_weak_fields", set())) | {names[n] for n in weak}
        self._weak_fields -= {names[n] for n in params if n not in weak}
        self._harmonize()

    def _strong(self) -> list[Tensor]:
        weak = getattr(self, "_weak_fields", set())
        return [getattr(self, f) for f in self._fields
                if f not in weak and getattr(self, f, None) is not None]

    def _harmonize(self) -> None:
        """Cast every parameter to the promoted dtype and the device of the tensor ones.

        Parameters given as Python numbers are *weak*: they stay float64 on the CPU until a
        tensor parameter (or [`to`][torcharc.SpeedProfile.to], or the times a profile is evaluated
        at) fixes the dtype and device, like Python scalars in torch's own type promotion.
        """
        strong = self._strong()
        if not strong:
            return
        dtype = functools.reduce(torch.promote_types, [v.dtype for v in strong])
        devices = {v.device for v in strong}
        if len(devices) > 1:
            raise ValueError(f"profile parameters are on different devices: "
                             f"{sorted(map(str, devices))}")
        device = devices.pop()
        for name in self._fields:
            value = getattr(self, name, None)
            if value is not None:
                setattr(self, name, value.to(dtype=dtype, device=device))

    @property
    def dtype(self) -> torch.dtype:
        """dtype of the parameters (the default dtype while all are Python numbers)."""
        strong = self._strong()
        return strong[0].dtype if strong else torch.get_default_dtype()

    @property
    def device(self) -> torch.device:
        strong = self._strong()
        return strong[0].device if strong else torch.device("cpu")

    @property
    def batch_shape(self) -> torch.Size:
        """Broadcast batch shape of the parameters (``()`` for one profile)."""
        return torch.Size(self.duration.shape)

    def to(self, dtype: torch.dtype | None = None,
           device: torch.device | str | None = None) -> SpeedProfile:
        """A copy with every parameter tensor cast to ``dtype`` and moved to ``device``."""
        out = copy.copy(self)
        target = dtype or self.dtype
        for name in self._fields:
            value = getattr(self, name, None)
            if value is not None:
                setattr(out, name, value.to(dtype=target, device=device or value.device))
        out._weak_fields = set()
        out._post_to()
        return out

    def _post_to(self) -> None:
        """Hook to recompute derived tensors after [`to`][torcharc.SpeedProfile.to]."""

    def bind(self, length) -> SpeedProfile:
        """Return the profile with its ``length`` set, if it needs one and has none.

        Profiles whose total distance follows from their own keys (speed keys,
        checkpoints, a speed function) are returned unchanged.
        """
        return self

    def _prepare(self, tau) -> tuple[SpeedProfile, Tensor, bool]:
        """Validate ``tau`` and return the profile cast for it, ``tau`` and a scalar flag.

        A floating tensor ``tau`` keeps its dtype (promoted with the profile's tensor
        parameters); numbers take the profile's dtype and device.
        """
        if isinstance(tau, Tensor):
            tau = as_float_tensor("tau", tau)
        else:
            tau = as_float_tensor("tau", tau, dtype=self.dtype, device=self.device)
        if not self._strong():
            profile = self.to(tau.dtype, tau.device)
        else:
            if tau.device != self.device:
                raise ValueError(f"tau is on {tau.device} but the profile is on {self.device}; "
                                 f"move it with tau.to({str(self.device)!r})")
            dtype = torch.promote_types(tau.dtype, self.dtype)
            profile = self if dtype == self.dtype else self.to(dtype)
            tau = tau.to(dtype)
        scalar = tau.ndim == 0
        return profile, (tau.reshape(1) if scalar else tau), scalar

    def _clamped(self, tau: Tensor) -> Tensor:
        end = self.duration[..., None]
        return torch.minimum(tau.clamp(min=0.0), end)

    def distance(self, tau) -> Tensor:
        """Distance ``s(τ)`` travelled at time ``τ`` (clamped to ``[0, T]``).

        Args:
            tau: animation times, see the class Shape.

        Returns:
            ``(*batch, N)`` distances.
        """
        p, tau, scalar = self._prepare(tau)
        out = p._distance(p._clamped(tau))
        out = out.expand(torch.broadcast_shapes(out.shape, (*p.batch_shape, tau.shape[-1])))
        return out[..., 0] if scalar else out

    def speed(self, tau) -> Tensor:
        """Speed ``ds/dτ`` at time ``τ``, 0 outside ``[0, T]``, shape ``(*batch, N)``."""
        p, tau, scalar = self._prepare(tau)
        inside = (tau >= 0) & (tau <= p.duration[..., None])
        v = p._speed(p._clamped(tau))
        v = torch.where(inside, v, torch.zeros_like(v))
        v = v.expand(torch.broadcast_shapes(v.shape, (*p.batch_shape, tau.shape[-1])))
        return v[..., 0] if scalar else v

    __call__ = distance

    @property
    def total_distance(self) -> Tensor:
        """Distance travelled by the end, ``s(T)``, shape ``(*batch,)``."""
        return self.distance(self.duration[..., None])[..., 0]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(batch_shape={tuple(self.batch_shape)})"


class _LengthProfile(SpeedProfile):
    """A profile that covers a given distance ``length`` (filled in by
    [`bind`][torcharc.SpeedProfile.bind])."""

    needs_length = True
    length: Tensor | None

    def _init_length(self, length) -> None:
        self._set(length=("length", length))
        if self.length is not None:
            _check_positive("length", self.length, allow_zero=True)

    def _require_length(self) -> Tensor:
        if self.length is None:
            raise ValueError(
                f"{type(self).__name__} has no length yet: pass length= when creating it, "
                f"or call .bind(length) (torcharc.animate binds the curve length)"
            )
        return self.length

    def bind(self, length) -> SpeedProfile:
        if self.length is not None:
            return self
        out = copy.copy(self)
        out._init_length(length)
        out._post_to()
        return out


# ---------------------------------------------------------------------------- profiles
class ConstantSpeed(_LengthProfile):
    """Constant speed ``v``: ``s(τ) = v·τ`` until ``length`` is covered at ``T = length / v``.

    Args:
        speed: ``v > 0``, a number or ``(*batch,)`` tensor.
        length: distance to cover, ``(*batch,)``; ``None`` to bind the curve length later.

    Raises:
        TypeError: non-floating tensors.
        ValueError: NaN/Inf values, ``speed <= 0``, ``length < 0``.

    Example:
        >>> ConstantSpeed(2.0, length=10.0).duration
        tensor(5.)
    """

    _fields = ("v", "length")

    def __init__(self, speed, length=None) -> None:
        self._set(v=("speed", speed))
        _check_positive("speed", self.v)
        self._init_length(length)

    @property
    def duration(self) -> Tensor:
        return torch.broadcast_tensors(self._require_length() / self.v, self.v)[0]

    def _distance(self, tau: Tensor) -> Tensor:
        return self.v[..., None] * tau

    def _speed(self, tau: Tensor) -> Tensor:
        return self.v[..., None] * torch.ones_like(tau)


class FixedDuration(_LengthProfile):
    """Constant speed chosen to cover ``length`` in ``duration``: ``s(τ) = length·τ / T``.

    Args:
        duration: ``T > 0``, a number or ``(*batch,)`` tensor.
        length: distance to cover; ``None`` to bind the curve length later.

    Raises:
        TypeError: non-floating tensors.
        ValueError: NaN/Inf values, ``duration <= 0``, ``length < 0``.
    """

    _fields = ("T", "length")

    def __init__(self, duration, length=None) -> None:
        self._set(T=("duration", duration))
        _check_positive("duration", self.T)
        self._init_length(length)

    @property
    def duration(self) -> Tensor:
        return torch.broadcast_tensors(self.T, self._require_length())[0]

    def _distance(self, tau: Tensor) -> Tensor:
        return (self._require_length() / self.T)[..., None] * tau

    def _speed(self, tau: Tensor) -> Tensor:
        return (self._require_length() / self.T)[..., None] * torch.ones_like(tau)


def _easing(kind: str, x: Tensor) -> tuple[Tensor, Tensor]:
    """In-out easing ``e(x)`` on ``[0, 1]`` and its derivative ``e'(x)``."""
    if kind == "smoothstep":
        return x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x)
    if kind == "cubic":
        low = x < 0.5
        y = 1.0 - x
        return (torch.where(low, 4.0 * x**3, 1.0 - 4.0 * y**3),
                torch.where(low, 12.0 * x * x, 12.0 * y * y))
    return 0.5 * (1.0 - torch.cos(math.pi * x)), 0.5 * math.pi * torch.sin(math.pi * x)


class Ease(_LengthProfile):
    """Eased motion over ``duration``: ``s(τ) = length · e(τ / T)``.

    The in-out easings ``e`` are smoothstep ``3x² - 2x³``, cubic (``4x³`` then
    ``1 - 4(1-x)³``) and sine ``(1 - cos πx)/2``. ``ease="in"`` uses the first half of the
    curve rescaled, ``e_in(x) = 2e(x/2)`` (accelerate from rest, arrive at full speed), and
    ``"out"`` the second half, ``e_out(x) = 2e((1+x)/2) - 1``; for cubic and sine these are
    the usual ``x³``, ``1 - (1-x)³``, ``1 - cos(πx/2)``, ``sin(πx/2)``.

    Args:
        duration: ``T > 0``, a number or ``(*batch,)`` tensor.
        length: distance to cover; ``None`` to bind the curve length later.
        kind: ``"smoothstep"``, ``"cubic"`` or ``"sine"``.
        ease: ``"in-out"``, ``"in"`` or ``"out"``.

    Raises:
        TypeError: non-floating tensors, a non-string ``kind``/``ease``.
        ValueError: NaN/Inf values, ``duration <= 0``, ``length < 0``, an unknown ``kind``
            or ``ease``.
    """

    _fields = ("T", "length")

    def __init__(self, duration, length=None, *, kind: str = "smoothstep",
                 ease: str = "in-out") -> None:
        self.kind = check_choice("kind", kind, EASINGS)
        self.ease = check_choice("ease", ease, EASE_ENDS)
        self._set(T=("duration", duration))
        _check_positive("duration", self.T)
        self._init_length(length)

    @property
    def duration(self) -> Tensor:
        return torch.broadcast_tensors(self.T, self._require_length())[0]

    def _unit(self, x: Tensor) -> tuple[Tensor, Tensor]:
        if self.ease == "in-out":
            return _easing(self.kind, x)
        if self.kind == "sine":            # exact zeros at the ends: no 1 - cos cancellation
            h = 0.5 * math.pi
            if self.ease == "in":
                return 1.0 - torch.cos(h * x), h * torch.sin(h * x)
            return torch.sin(h * x), h * torch.cos(h * x)
        y = x if self.ease == "in" else 1.0 - x
        if self.kind == "cubic":           # e_in = x³
            e, de = y**3, 3.0 * y * y
        else:                              # smoothstep: e_in = 2·e(x/2) = x²(3 - x)/2
            e, de = 0.5 * y * y * (3.0 - y), 1.5 * y * (2.0 - y)
        return (e, de) if self.ease == "in" else (1.0 - e, de)

    def _distance(self, tau: Tensor) -> Tensor:
        e, _ = self._unit(tau / self.T[..., None])
        return self._require_length()[..., None] * e

    def _speed(self, tau: Tensor) -> Tensor:
        _, de = self._unit(tau / self.T[..., None])
        return (self._require_length() / self.T)[..., None] * de


class Trapezoid(_LengthProfile):
    """Trapezoidal speed: accelerate at ``a`` to ``v``, cruise, decelerate at ``a`` to rest.

    Give exactly two of ``a_max``, ``v_max`` and ``duration``; the third follows in closed
    form (per curve). With ramp time ``t_a = v/a`` the profile covers ``L = v·(T - t_a)``:

    - ``a_max, v_max`` (fit the time): ``T = L/v + v/a``; if ``L < v²/a`` the top speed is
      never reached and the profile is triangular with peak ``sqrt(a·L)``, ``T = 2·sqrt(L/a)``.
    - ``a_max, duration`` (fit the top speed): ``v = (aT - sqrt(a²T² - 4aL)) / 2``; needs
      ``a·T² >= 4L`` (equality is the triangular profile).
    - ``v_max, duration`` (fit the acceleration): ``t_a = T - L/v``, ``a = v/t_a``; needs
      ``L < v·T``. If ``L < v·T/2`` the cruise speed cannot be reached within ``T``: the
      profile is triangular with peak ``2L/T`` and ``a = 4L/T²``.

    Args:
        length: distance to cover; ``None`` to bind the curve length later.
        a_max, v_max, duration: positive numbers or ``(*batch,)`` tensors (two of them).

    Raises:
        TypeError: non-floating tensors.
        ValueError: not exactly two of the three given, NaN/Inf or non-positive values,
            a duration too short for the distance at the given ``a_max`` or ``v_max``.

    Attributes (after the length is known):
        acceleration, peak_speed, ramp_time: ``(*batch,)`` tensors of the fitted profile.
    """

    _fields = ("a_max", "v_max", "T", "length")

    def __init__(self, length=None, *, a_max=None, v_max=None, duration=None) -> None:
        given = [n for n, v in (("a_max", a_max), ("v_max", v_max), ("duration", duration))
                 if v is not None]
        if len(given) != 2:
            raise ValueError(f"Trapezoid needs exactly two of a_max, v_max, duration; got "
                             f"{given or 'none'}")
        self._set(a_max=("a_max", a_max), v_max=("v_max", v_max), T=("duration", duration))
        for name, attr in (("a_max", "a_max"), ("v_max", "v_max"), ("duration", "T")):
            if getattr(self, attr) is not None:
                _check_positive(name, getattr(self, attr))
        self._init_length(length)
        self._post_to()

    def _post_to(self) -> None:
        self._fit() if self.length is not None else None

    def _fit(self) -> None:
        L = self.length
        if self.T is None:                                  # a_max, v_max: fit the time
            a, v = torch.broadcast_tensors(self.a_max, self.v_max)
            L = L.expand(torch.broadcast_shapes(L.shape, a.shape))
            a, v = a.expand_as(L), v.expand_as(L)
            triangular = L < v * v / a
            peak = torch.where(triangular, torch.sqrt(a * L), v)
            ta = peak / a
            T = torch.where(triangular, 2.0 * ta, L / v + ta)
        elif self.v_max is None:                            # a_max, duration: fit the speed
            a, T = torch.broadcast_tensors(self.a_max, self.T)
            L = L.expand(torch.broadcast_shapes(L.shape, a.shape))
            a, T = a.expand_as(L), T.expand_as(L)
            disc = a * a * T * T - 4.0 * a * L
            tol = 64 * torch.finfo(L.dtype).eps * (a * a * T * T)
            if bool((disc < -tol).any()):
                worst = (4.0 * L / (a * T * T)).max().item()
                raise ValueError(
                    f"duration is too short: covering length L at a_max needs "
                    f"a_max·duration² >= 4·L, but 4L/(a_max·T²) reaches {worst:.6g} > 1; "
                    f"lengthen duration or raise a_max"
                )
            peak = 0.5 * (a * T - torch.sqrt(disc.clamp(min=0.0)))
            ta = peak / a
        else:                                               # v_max, duration: fit the accel.
            v, T = torch.broadcast_tensors(self.v_max, self.T)
            L = L.expand(torch.broadcast_shapes(L.shape, v.shape))
            v, T = v.expand_as(L), T.expand_as(L)
            if bool((L >= v * T).any()):
                worst = (L / (v * T)).max().item()
                raise ValueError(
                    f"duration is too short: length L needs L < v_max·duration to be covered "
                    f"with finite acceleration, but L/(v_max·T) reaches {worst:.6g}; "
                    f"lengthen duration or raise v_max"
                )
            triangular = L < 0.5 * v * T
            peak = torch.where(triangular, 2.0 * L / T, v)
            ta = torch.where(triangular, 0.5 * T, T - L / v)
            safe_ta = torch.where(ta > 0, ta, torch.ones_like(ta))
            a = torch.where(ta > 0, peak / safe_ta, torch.zeros_like(ta))
        self.acceleration, self.peak_speed, self.ramp_time, self._T = a, peak, ta, T
        self._L = L

    @property
    def duration(self) -> Tensor:
        self._require_length()
        return self._T

    def _distance(self, tau: Tensor) -> Tensor:
        self._require_length()
        a, v = self.acceleration[..., None], self.peak_speed[..., None]
        ta = self.ramp_time[..., None]
        T, L = self._T[..., None], self._L[..., None]
        rise = 0.5 * a * tau * tau
        cruise = 0.5 * a * ta * ta + v * (tau - ta)
        fall = L - 0.5 * a * (T - tau) ** 2
        return torch.where(tau <= ta, rise, torch.where(tau >= T - ta, fall, cruise))

    def _speed(self, tau: Tensor) -> Tensor:
        self._require_length()
        a, v = self.acceleration[..., None], self.peak_speed[..., None]
        ta = self.ramp_time[..., None]
        T = self._T[..., None]
        return torch.where(tau <= ta, a * tau,
                           torch.where(tau >= T - ta, a * (T - tau), v.expand_as(tau)))


class PiecewiseLinearSpeed(SpeedProfile):
    """Speed keys ``(τ_k, v_k)`` joined linearly; distance is their exact integral.

    On ``[τ_k, τ_{k+1}]`` with ``h = τ_{k+1} - τ_k`` and ``x = τ - τ_k``::

        s(τ) = S_k + v_k·x + (v_{k+1} - v_k)·x² / (2h),   S_k = Σ_{j<k} h_j (v_j + v_{j+1}) / 2.

    Before ``τ_0`` the follower waits at ``s = 0``; ``T = τ_{K-1}``; the total distance is
    the area under the keys (clamped or wrapped onto the curve by the animation).

    Args:
        times: key times, strictly increasing, ``>= 0``, ``(K,)`` or ``(*batch, K)``.
        speeds: key speeds ``>= 0``, same ``K``.

    Raises:
        TypeError: non-floating tensors.
        ValueError: fewer than 2 keys, mismatched ``K``, non-increasing or negative times,
            negative speeds, NaN/Inf values.
    """

    _fields = ("times", "speeds")

    def __init__(self, times, speeds) -> None:
        self._set(times=("times", times), speeds=("speeds", speeds))
        _check_keys(self.times, self.speeds, ("times", "speeds"))
        _check_positive("speeds", self.speeds, allow_zero=True)

    @property
    def batch_shape(self) -> torch.Size:
        return torch.broadcast_shapes(self.times.shape[:-1], self.speeds.shape[:-1])

    @property
    def duration(self) -> Tensor:
        return self.times[..., -1].expand(self.batch_shape)

    def _cumulative(self) -> Tensor:
        h = torch.diff(self.times, dim=-1)
        area = 0.5 * h * (self.speeds[..., 1:] + self.speeds[..., :-1])
        return torch.cat([torch.zeros_like(area[..., :1]), area.cumsum(-1)], dim=-1)

    def _local(self, tau: Tensor):
        idx, _ = _search(self.times, tau)
        t0 = _gather(self.times, idx)
        h = _gather(self.times, idx + 1) - t0
        v0 = _gather(self.speeds, idx)
        slope = (_gather(self.speeds, idx + 1) - v0) / h
        x = (tau - t0).clamp(min=0.0)
        return idx, x, v0, slope

    def _distance(self, tau: Tensor) -> Tensor:
        idx, x, v0, slope = self._local(tau)
        return _gather(self._cumulative(), idx) + v0 * x + 0.5 * slope * x * x

    def _speed(self, tau: Tensor) -> Tensor:
        idx, x, v0, slope = self._local(tau)
        before = tau < _gather(self.times, torch.zeros_like(idx))
        v = v0 + slope * x
        return torch.where(before, torch.zeros_like(v), v)


def _pchip_slopes(x: Tensor, y: Tensor, rest: bool) -> Tensor:
    """Monotone (Fritsch-Carlson / Fritsch-Butland) slopes, as SciPy's ``PchipInterpolator``."""
    h = torch.diff(x, dim=-1)
    delta = torch.diff(y, dim=-1) / h
    batch = torch.broadcast_shapes(h.shape[:-1], delta.shape[:-1])
    h, delta = h.expand(*batch, h.shape[-1]), delta.expand(*batch, delta.shape[-1])
    if h.shape[-1] == 1:
        m = torch.cat([delta, delta], dim=-1)
    else:
        d0, d1 = delta[..., :-1], delta[..., 1:]
        h0, h1 = h[..., :-1], h[..., 1:]
        w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
        same = (d0 * d1) > 0
        one = torch.ones_like(d0)
        inner = (w1 + w2) / (w1 / torch.where(same, d0, one) + w2 / torch.where(same, d1, one))
        inner = torch.where(same, inner, torch.zeros_like(inner))

        def edge(ha, hb, da, db):
            d = ((2.0 * ha + hb) * da - ha * db) / (ha + hb)
            d = torch.where(torch.sign(d) != torch.sign(da), torch.zeros_like(d), d)
            clip = (torch.sign(da) != torch.sign(db)) & (d.abs() > 3.0 * da.abs())
            return torch.where(clip, 3.0 * da, d)

        first = edge(h[..., 0], h[..., 1], delta[..., 0], delta[..., 1])
        last = edge(h[..., -1], h[..., -2], delta[..., -1], delta[..., -2])
        m = torch.cat([first[..., None], inner, last[..., None]], dim=-1)
    if rest:
        m = torch.cat([torch.zeros_like(m[..., :1]), m[..., 1:-1], torch.zeros_like(m[..., :1])],
                      dim=-1)
    return m


class Checkpoints(SpeedProfile):
    """Reach distance ``s_k`` at time ``τ_k`` ("be at s = 40 at τ = 12"), monotonically.

    Between checkpoints ``s(τ)`` is the monotone piecewise-cubic Hermite interpolant
    (PCHIP: Fritsch-Carlson slopes, the same as SciPy's ``PchipInterpolator``), so the
    follower never moves backwards and never overshoots a checkpoint; the speed is
    continuous. ``ends="rest"`` sets the speed to 0 at the first and last checkpoint
    (start and stop at rest). Before ``τ_0`` the follower waits at ``s_0``; ``T = τ_{K-1}``.

    Args:
        times: strictly increasing times ``>= 0``, ``(K,)`` or ``(*batch, K)``.
        distances: non-decreasing distances ``>= 0``, same ``K``.
        ends: ``"pchip"`` (SciPy's one-sided end slopes) or ``"rest"``.

    Raises:
        TypeError: non-floating tensors.
        ValueError: fewer than 2 keys, mismatched ``K``, non-increasing times, decreasing or
            negative distances, NaN/Inf values, an unknown ``ends``.
    """

    _fields = ("times", "distances")

    def __init__(self, times, distances, *, ends: str = "pchip") -> None:
        self.ends = check_choice("ends", ends, ("pchip", "rest"))
        self._set(times=("times", times), distances=("distances", distances))
        _check_keys(self.times, self.distances, ("times", "distances"))
        if bool((torch.diff(self.distances, dim=-1) < 0).any()):
            raise ValueError("distances must be non-decreasing (a follower cannot move back "
                             "along the path); use ping-pong playback to reverse")
        _check_positive("distances", self.distances, allow_zero=True)

    @property
    def batch_shape(self) -> torch.Size:
        return torch.broadcast_shapes(self.times.shape[:-1], self.distances.shape[:-1])

    @property
    def duration(self) -> Tensor:
        return self.times[..., -1].expand(self.batch_shape)

    def _local(self, tau: Tensor):
        slopes = _pchip_slopes(self.times, self.distances, self.ends == "rest")
        idx, _ = _search(self.times, tau)
        x0 = _gather(self.times, idx)
        h = _gather(self.times, idx + 1) - x0
        u = ((tau - x0) / h).clamp(0.0, 1.0)
        return (u, h, _gather(self.distances, idx), _gather(self.distances, idx + 1),
                _gather(slopes, idx), _gather(slopes, idx + 1))

    def _distance(self, tau: Tensor) -> Tensor:
        u, h, y0, y1, m0, m1 = self._local(tau)
        u2, u3 = u * u, u * u * u
        return ((2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * m0
                + (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * h * m1)

    def _speed(self, tau: Tensor) -> Tensor:
        u, h, y0, y1, m0, m1 = self._local(tau)
        u2 = u * u
        v = ((6 * u2 - 6 * u) * (y0 - y1) / h + (3 * u2 - 4 * u + 1) * m0 + (3 * u2 - 2 * u) * m1)
        before = tau < _gather(self.times, torch.zeros_like(u, dtype=torch.long))
        return torch.where(before, torch.zeros_like(v), v)


class SpeedFunction(SpeedProfile):
    """A user speed function ``v(τ)`` integrated to ``s(τ) = ∫_0^τ v``.

    With ``antiderivative=S`` the distance is exact, ``s(τ) = S(τ) - S(0)``; otherwise it is
    integrated with ``torchdiffeq.odeint`` (adaptive, to ``rtol``/``atol``) at exactly the
    requested times, gradients flowing through the solver. Speeds should be ``>= 0`` for a
    monotone path position (negative speeds move the follower back).

    Args:
        fn: ``v(τ)``: takes times ``(M,)`` and returns speeds ``(*batch, M)`` (or ``(M,)``).
        duration: ``T > 0``, a number or ``(*batch,)`` tensor.
        antiderivative: optional ``S(τ)`` with the same signature, ``S' = v``.
        method: a ``torchdiffeq`` solver name (default ``"dopri5"``).
        rtol, atol: solver tolerances.

    Raises:
        TypeError: ``fn`` or ``antiderivative`` not callable, non-floating tensors.
        ValueError: ``duration <= 0`` or NaN/Inf, an ``fn`` whose output shape does not end
            in the number of times it was given.
    """

    _fields = ("T",)

    def __init__(self, fn: Callable[[Tensor], Tensor], duration, *,
                 antiderivative: Callable[[Tensor], Tensor] | None = None,
                 method: str = "dopri5", rtol: float = 1e-7, atol: float = 1e-9) -> None:
        if not callable(fn):
            raise TypeError(f"fn must be callable, got {type(fn).__name__}")
        if antiderivative is not None and not callable(antiderivative):
            raise TypeError(f"antiderivative must be callable, got "
                            f"{type(antiderivative).__name__}")
        self.fn, self.antiderivative = fn, antiderivative
        self.method, self.rtol, self.atol = method, float(rtol), float(atol)
        self._set(T=("duration", duration))
        _check_positive("duration", self.T)
        probe = self._call(fn, "fn", torch.zeros(1, dtype=self.dtype, device=self.device))
        self._batch = torch.broadcast_shapes(probe.shape[:-1], self.T.shape)

    @staticmethod
    def _call(fn, name: str, tau: Tensor) -> Tensor:
        out = fn(tau)
        if not isinstance(out, Tensor) or out.ndim < 1 or out.shape[-1] != tau.shape[-1]:
            shape = tuple(out.shape) if isinstance(out, Tensor) else type(out).__name__
            raise ValueError(f"{name} must return a tensor of shape (*batch, M) for times of "
                             f"shape (M,) = {tuple(tau.shape)}, got {shape}")
        return out.to(tau.dtype)

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size(self._batch)

    @property
    def duration(self) -> Tensor:
        return self.T.expand(self.batch_shape)

    def _on_sorted(self, tau: Tensor, kind: str):
        """Evaluate on the sorted unique values of ``tau`` (plus 0), then gather back."""
        batch = torch.broadcast_shapes(self.batch_shape, tau.shape[:-1])
        tau = tau.expand(*batch, tau.shape[-1])
        zero = torch.zeros(1, dtype=tau.dtype, device=tau.device)
        grid, inverse = torch.unique(torch.cat([zero, tau.detach().reshape(-1)]),
                                     sorted=True, return_inverse=True)
        inverse = inverse[1:].reshape(tau.shape)
        if kind == "speed":
            values = self._call(self.fn, "fn", grid)
        elif self.antiderivative is not None:
            values = self._call(self.antiderivative, "antiderivative", grid)
            values = values - values[..., :1]
        else:
            values = self._integrate(grid)
        values = values.expand(*batch, grid.shape[0])
        return values.gather(-1, inverse)

    def _integrate(self, grid: Tensor) -> Tensor:
        from torchdiffeq import odeint

        y0 = torch.zeros(self.batch_shape, dtype=grid.dtype, device=grid.device)
        if grid.shape[0] == 1:
            return y0[..., None]

        def rhs(tau, _state):
            v = self._call(self.fn, "fn", tau.reshape(1))[..., 0]
            return v.expand(self.batch_shape)

        sol = odeint(rhs, y0, grid, method=self.method, rtol=self.rtol, atol=self.atol)
        return sol.movedim(0, -1)

    def _distance(self, tau: Tensor) -> Tensor:
        return self._on_sorted(tau, "distance")

    def _speed(self, tau: Tensor) -> Tensor:
        return self._on_sorted(tau, "speed")


# ---------------------------------------------------------------------------- timeline
class Timeline:
    """A playback clock around a profile: frames at ``fps`` and a loop mode.

    - ``"once"``: play ``[0, T]`` and hold the end.
    - ``"loop"``: restart at ``τ mod T`` (period ``T``);
      [`unwrapped_distance`][torcharc.Timeline.unwrapped_distance] keeps counting laps,
      ``k·s(T) + s(τ mod T)``, for marker crossings.
    - ``"ping-pong"``: forward then backward, period ``2T``; the speed changes sign.

    Args:
        profile: the [`SpeedProfile`][torcharc.SpeedProfile] to play.
        mode: one of ``"once"``, ``"loop"``, ``"ping-pong"``.
        fps: frames per second, ``> 0``.

    Raises:
        TypeError: ``profile`` not a [`SpeedProfile`][torcharc.SpeedProfile], a non-string mode,
            non-real fps.
        ValueError: an unknown mode, ``fps <= 0``.

    Shape:
        - ``tau``: ``(N,)`` or ``(*batch, N)``; outputs ``(*batch, N)``.
    """

    def __init__(self, profile: SpeedProfile, *, mode: str = "once", fps: float = 30.0) -> None:
        if not isinstance(profile, SpeedProfile):
            raise TypeError(f"profile must be a SpeedProfile, got {type(profile).__name__}")
        self.profile = profile
        self.mode = check_choice("mode", mode, LOOP_MODES)
        if isinstance(fps, bool) or not isinstance(fps, (int, float)):
            raise TypeError(f"fps must be a real number, got {type(fps).__name__}")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a finite number > 0, got {fps}")
        self.fps = float(fps)

    @property
    def period(self) -> Tensor:
        """Length of one playback cycle, ``(*batch,)``: ``T`` (once, loop) or ``2T``."""
        T = self.profile.duration
        return 2.0 * T if self.mode == "ping-pong" else T

    def frame_count(self) -> int:
        """Frames in one cycle of the longest curve: ``once`` includes both ends
        (``ceil(T·fps) + 1``); ``loop`` and ``ping-pong`` leave out the frame that repeats
        the first (``ceil(period·fps)``)."""
        longest = float(self.period.detach().max()) if self.period.numel() else 0.0
        frames = math.ceil(longest * self.fps - 1e-9)
        return frames + 1 if self.mode == "once" else max(frames, 1)

    def frame_times(self, num_frames: int | None = None) -> Tensor:
        """Times ``τ_k = k / fps`` of ``num_frames`` frames (default
        [`frame_count`][torcharc.Timeline.frame_count])."""
        n = self.frame_count() if num_frames is None else check_positive_int("num_frames",
                                                                              num_frames)
        p = self.profile
        return torch.arange(n, dtype=p.dtype, device=p.device) / self.fps

    def _cycle(self, tau) -> tuple[Tensor, Tensor, Tensor, SpeedProfile]:
        p, tau, _ = self.profile._prepare(tau)
        T = p.duration[..., None]
        if self.mode == "once":
            return tau, torch.zeros_like(tau + T), torch.ones_like(tau + T), p
        period = 2.0 * T if self.mode == "ping-pong" else T
        safe = torch.where(period > 0, period, torch.ones_like(period))
        laps = torch.floor(tau / safe).detach()
        r = tau - laps * safe
        if self.mode == "loop":
            return r, laps, torch.ones_like(r), p
        back = r > T
        sign = torch.where(back, -1.0, 1.0).to(r.dtype)
        return torch.where(back, 2.0 * T - r, r), laps, sign, p

    def local_time(self, tau) -> Tensor:
        """Profile time after the loop mode, in ``[0, T]``, ``(*batch, N)``."""
        return self._cycle(tau)[0]

    def distance(self, tau) -> Tensor:
        """Distance along the path at playback time ``τ``, ``(*batch, N)``."""
        local, _, _, p = self._cycle(tau)
        return p.distance(local)

    def speed(self, tau) -> Tensor:
        """Signed speed ``ds/dτ`` (negative on the way back in ping-pong), ``(*batch, N)``."""
        local, _, sign, p = self._cycle(tau)
        return sign * p.speed(local)

    def unwrapped_distance(self, tau) -> Tensor:
        """Distance counting completed loops, ``laps·s(T) + s(local τ)`` (``"loop"`` mode);
        equal to [`distance`][torcharc.Timeline.distance] otherwise. Feed it to marker crossing
        queries."""
        local, laps, _, p = self._cycle(tau)
        s = p.distance(local)
        if self.mode != "loop":
            return s
        return s + laps * p.total_distance[..., None]
