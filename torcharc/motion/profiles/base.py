"""The abstract speed profile: a batched, differentiable map ``τ -> s`` on ``[0, T]``."""

from __future__ import annotations

import abc
import copy
import functools
from typing import ClassVar

import torch
from torch import nn

from ..._validation import as_float_tensor, broadcast_shapes, check_finite

Tensor = torch.Tensor

__all__ = ["DurationProfile", "LengthProfile", "SpeedProfile", "check_positive", "prepare"]


def check_positive(name: str, value: Tensor, *, allow_zero: bool = False) -> None:
    """Raise ``ValueError`` naming ``name`` unless every entry is ``> 0`` (``>= 0``)."""
    bad = (value < 0) if allow_zero else (value <= 0)
    if bool(bad.any()):
        relation = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {relation} everywhere, got min {value.min().item():g}")


def prepare(profile: SpeedProfile, tau) -> tuple[SpeedProfile, Tensor, bool]:
    """Validate animation times ``tau`` for ``profile``.

    A floating tensor keeps its dtype and must be on the profile's device (results promote
    its dtype with the profile's); numbers and sequences take the profile's dtype and device.
    A profile made only of numbers has no dtype of its own: it is evaluated as a copy in the
    dtype and device of ``tau``.

    Returns:
        profile: the profile to evaluate.
        tau: ``tau`` as ``(N,)`` or ``(*batch, N)``.
        scalar: whether ``tau`` was a scalar.
    """
    if isinstance(tau, Tensor):
        tau = as_float_tensor("tau", tau)
        if not profile.dtype_free and tau.device != profile.device:
            raise ValueError(f"tau is on {tau.device} but the profile is on {profile.device}; "
                             f"move it with tau.to({str(profile.device)!r})")
    else:
        tau = as_float_tensor("tau", tau, dtype=profile.dtype, device=profile.device)
    if profile.dtype_free:
        profile = profile._copy().to(dtype=tau.dtype, device=tau.device)
    scalar = tau.ndim == 0
    return profile, (tau.reshape(1) if scalar else tau), scalar


class SpeedProfile(nn.Module, abc.ABC):
    """Abstract base of speed profiles: a batched map ``τ -> s`` on ``[0, T]``.

    A profile is a ``torch.nn.Module`` whose parameters are buffers, so
    ``.to()``, ``.double()``, ``state_dict()`` and ``load_state_dict()`` work as for any
    module (and ``.to()`` moves it in place). Parameters given as tensors keep their dtype
    and device (promoted to a common dtype), and numbers, sequences and NumPy arrays take
    them; results
    promote that dtype with the dtype of ``tau``. A profile given only numbers holds them
    exactly (float64) and has no dtype of its own
    ([`dtype_free`][torcharc.SpeedProfile.dtype_free]): it evaluates in the dtype and device
    of ``tau`` (the default dtype for numbers) until one is chosen, by
    [`bind`][torcharc.SpeedProfile.bind] with a tensor length, or by ``.to()``,
    ``.float()``, ``.double()``... (a move to a device alone gives it the default dtype).

    A subclass implements [`duration`][torcharc.SpeedProfile.duration] and the distance and
    speed for ``τ`` already clamped to ``[0, T]``. Before ``τ = 0`` the follower waits at
    ``s(0)``, after ``T`` at ``s(T)`` (speed 0 outside ``[0, T]``). Calling the profile is
    [`distance`][torcharc.SpeedProfile.distance].

    Shape:
        - ``tau``: ``(N,)`` shared, ``(*batch, N)``, or a scalar.
        - [`distance`][torcharc.SpeedProfile.distance],
          [`speed`][torcharc.SpeedProfile.speed]: ``(*batch, N)`` (``(*batch,)`` for a
          scalar).
        - [`duration`][torcharc.SpeedProfile.duration],
          [`total_distance`][torcharc.SpeedProfile.total_distance]: ``(*batch,)``.
    """

    needs_length: ClassVar[bool] = False

    def __init__(self) -> None:
        super().__init__()
        self._dtype_free = True

    # ------------------------------------------------------------ what a profile supplies
    @property
    @abc.abstractmethod
    def duration(self) -> Tensor:
        """Duration ``T`` of the motion, ``(*batch,)``."""

    @abc.abstractmethod
    def _distance(self, tau: Tensor) -> Tensor:
        """``s(τ)`` for validated ``τ`` ``(*batch, N)`` clamped to ``[0, T]``."""

    @abc.abstractmethod
    def _speed(self, tau: Tensor) -> Tensor:
        """``ds/dτ`` for validated ``τ`` ``(*batch, N)`` clamped to ``[0, T]``."""

    # ------------------------------------------------------------ parameters as buffers
    def _register(self, **params) -> None:
        """Store parameters ``attr=(argument name, value)`` as buffers of one dtype and device.

        ``None`` values register an empty buffer. Tensors are promoted to a common dtype with
        each other and with the buffers already set, and fix the profile's dtype; numbers,
        sequences and NumPy arrays take it, or are held in float64 on the CPU while the
        profile is [`dtype_free`][torcharc.SpeedProfile.dtype_free].

        Raises:
            TypeError: a value that is not floating point.
            ValueError: NaN/Inf values, tensors on different devices.
        """
        tensors = {attr: as_float_tensor(name, value) for attr, (name, value) in params.items()
                   if isinstance(value, Tensor)}
        present = [] if self.dtype_free else [b for b in self._buffers.values() if b is not None]
        like = [*tensors.values(), *present]
        if like:
            dtype = functools.reduce(torch.promote_types, [t.dtype for t in like])
            devices = {t.device for t in like}
            if len(devices) > 1:
                raise ValueError(f"profile parameters are on different devices: "
                                 f"{sorted(map(str, devices))}; move them to one device")
            device = devices.pop()
            if self.dtype_free or any(b.dtype != dtype for b in present):
                self.to(dtype=dtype, device=device)         # numbers held so far, in float64
        else:
            dtype, device = (torch.float64, torch.device("cpu")) if self.dtype_free else (
                self.dtype, self.device)
        for attr, (name, value) in params.items():
            if value is None:
                self.register_buffer(attr, None)
                continue
            tensor = tensors[attr] if attr in tensors else as_float_tensor(name, value,
                                                                           dtype=dtype)
            tensor = tensor.to(dtype=dtype, device=device)
            check_finite(name, tensor)
            self.register_buffer(attr, tensor)

    def _apply(self, fn, recurse: bool = True):
        """Every conversion (``.to()``, ``.double()``, ``.cuda()``...) goes through here: the
        first one gives a [`dtype_free`][torcharc.SpeedProfile.dtype_free] profile its dtype."""
        if self._dtype_free:
            self._dtype_free = False
            keeps_dtype = all(fn(torch.zeros((), dtype=d)).dtype == d
                              for d in (torch.float32, torch.float64))
            if keeps_dtype:                                 # a move to a device alone
                super()._apply(lambda t: t.to(torch.get_default_dtype()), recurse)
        return super()._apply(fn, recurse)

    def _copy(self) -> SpeedProfile:
        """A new profile sharing this one's tensors but not its buffer table, so that
        ``.to()`` or a new buffer on the copy leaves ``self`` as it is."""
        out = copy.copy(self)
        out._buffers = dict(self._buffers)
        out._non_persistent_buffers_set = set(self._non_persistent_buffers_set)
        return out

    def _first_buffer(self) -> Tensor:
        return next(b for b in self._buffers.values() if b is not None)

    @property
    def dtype_free(self) -> bool:
        """Whether the profile was given only numbers and no dtype has been chosen yet: its
        parameters are held in float64 and it evaluates in the dtype of its times."""
        return self._dtype_free

    @property
    def dtype(self) -> torch.dtype:
        """dtype of the parameters (the default dtype while the profile is
        [`dtype_free`][torcharc.SpeedProfile.dtype_free])."""
        return torch.get_default_dtype() if self.dtype_free else self._first_buffer().dtype

    @property
    def device(self) -> torch.device:
        """Device of the parameters."""
        return self._first_buffer().device

    @property
    def batch_shape(self) -> torch.Size:
        """Broadcast batch shape of the parameters (``()`` for one profile)."""
        return torch.Size(self.duration.shape)

    def bind(self, length) -> SpeedProfile:
        """The profile for a path of length ``length``; ``self`` is never modified.

        A tensor ``length`` gives the profile its dtype and device (a copy is cast when they
        differ; [`animate`][torcharc.animate] passes the curve length). Profiles that cover a
        given distance ([`ConstantSpeed`][torcharc.ConstantSpeed],
        [`FixedDuration`][torcharc.FixedDuration], [`Ease`][torcharc.Ease],
        [`Trapezoid`][torcharc.Trapezoid]) take ``length`` as that distance when they have
        none; the others' total distance follows from their own keys or function.

        Args:
            length: ``(*batch,)`` tensor or a number, ``>= 0``.

        Returns:
            ``self`` when nothing changes, else a new profile.

        Raises:
            TypeError: a non-floating ``length``.
        """
        if isinstance(length, Tensor):
            length = as_float_tensor("length", length)
            if self.dtype_free or (length.dtype, length.device) != (self.dtype, self.device):
                return self._copy().to(dtype=length.dtype, device=length.device)
        return self

    # ------------------------------------------------------------ what every profile gets
    def _clamped(self, tau: Tensor) -> Tensor:
        return torch.minimum(tau.clamp(min=0.0), self.duration[..., None])

    def distance(self, tau) -> Tensor:
        """Distance ``s(τ)`` travelled at time ``τ`` (clamped to ``[0, T]``).

        Args:
            tau: animation times, see the class Shape.

        Returns:
            ``(*batch, N)`` distances (``(*batch,)`` for a scalar ``tau``).

        Raises:
            TypeError: a non-floating ``tau``.
            ValueError: ``tau`` on another device, or a profile without its length.
        """
        p, tau, scalar = prepare(self, tau)
        out = p._distance(p._clamped(tau))
        out = out.expand(broadcast_shapes(out.shape, (*p.batch_shape, tau.shape[-1])))
        return out[..., 0] if scalar else out

    def speed(self, tau) -> Tensor:
        """Speed ``ds/dτ`` at time ``τ``, 0 outside ``[0, T]``, shape ``(*batch, N)``."""
        p, tau, scalar = prepare(self, tau)
        inside = (tau >= 0) & (tau <= p.duration[..., None])
        v = p._speed(p._clamped(tau))
        v = torch.where(inside, v, torch.zeros_like(v))
        v = v.expand(broadcast_shapes(v.shape, (*p.batch_shape, tau.shape[-1])))
        return v[..., 0] if scalar else v

    def forward(self, tau) -> Tensor:
        """[`distance`][torcharc.SpeedProfile.distance]: ``profile(tau)`` is ``s(τ)``."""
        return self.distance(tau)

    @property
    def total_distance(self) -> Tensor:
        """Distance travelled by the end, ``s(T)``, shape ``(*batch,)``."""
        return self.distance(self.duration[..., None])[..., 0]

    def extra_repr(self) -> str:
        try:
            return f"batch_shape={tuple(self.batch_shape)}"
        except ValueError:                                  # a length profile not bound yet
            return "length=None"


class LengthProfile(SpeedProfile):
    """Abstract base of the profiles that cover a distance ``length``, given or bound later.

    ``length`` is ``(*batch,)`` or a number ``>= 0``; left as ``None``,
    [`bind`][torcharc.SpeedProfile.bind] sets it (to the curve length in
    [`animate`][torcharc.animate]).
    """

    needs_length: ClassVar[bool] = True

    def _check_length(self) -> None:
        """Raise ``ValueError`` if ``self.length`` cannot be covered (after it is set)."""
        check_positive("length", self.length, allow_zero=True)

    def _require_length(self) -> Tensor:
        if self.length is None:
            raise ValueError(
                f"{type(self).__name__} has no length yet: pass length= when creating it, "
                f"or call .bind(length) (torcharc.animate binds the curve length)"
            )
        return self.length

    def bind(self, length) -> SpeedProfile:
        out = super().bind(length)
        if out.length is not None or length is None:
            return out
        out = self._copy() if out is self else out
        out._register(length=("length", length))
        out._check_length()
        return out


class DurationProfile(LengthProfile):
    """Abstract base of the profiles that cover ``length`` in ``duration`` along a unit curve:
    ``s(τ) = length · e(τ / T)`` with ``e(0) = 0``, ``e(1) = 1``.

    A subclass gives ``e`` and ``e'`` on ``[0, 1]``.
    """

    def __init__(self, duration, length) -> None:
        super().__init__()
        self._register(T=("duration", duration), length=("length", length))
        check_positive("duration", self.T)
        if self.length is not None:
            self._check_length()

    @abc.abstractmethod
    def _unit(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``e(x)`` and ``e'(x)`` for ``x = τ / T`` in ``[0, 1]``."""

    @property
    def duration(self) -> Tensor:
        return torch.broadcast_tensors(self.T, self._require_length())[0]

    def _distance(self, tau: Tensor) -> Tensor:
        e, _ = self._unit(tau / self.T[..., None])
        return self._require_length()[..., None] * e

    def _speed(self, tau: Tensor) -> Tensor:
        _, de = self._unit(tau / self.T[..., None])
        return (self._require_length() / self.T)[..., None] * de
