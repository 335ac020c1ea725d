"""A user speed function ``v(τ)``, integrated to distance through torcharc's ODE method."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch
from torch import nn

from ... import methods
from ..._odeint import solve
from ..._validation import broadcast_shapes
from .base import SpeedProfile, check_positive

Tensor = torch.Tensor

__all__ = ["SpeedFunction"]

# Options of methods.ODE that configure inversion, not the integral of a speed.
_INVERSION_ONLY = ("grid", "speed_floor")


def _ode_config(method, options: dict) -> methods.ODE:
    """The validated [`ODE`][torcharc.methods.ODE] config from ``method=`` and options."""
    if isinstance(method, str) and method not in methods.NAMES:
        try:
            methods.ODE(solver=method)
        except (TypeError, ValueError):
            pass
        else:
            raise ValueError(f"method={method!r} is a torchdiffeq solver; SpeedFunction takes "
                             f"method='ode' (or a torcharc.methods.ODE) and the solver as "
                             f"solver={method!r}")
    config = methods.resolve(method, ("ode",), options)
    fields = {f.name: f for f in dataclasses.fields(config)}
    set_here = [name for name in _INVERSION_ONLY if getattr(config, name) != fields[name].default]
    if set_here:
        raise ValueError(f"option(s) {set_here} of method 'ode' apply to inversion only, not "
                         f"to integrating a SpeedFunction")
    if config.backend == "torcharc":
        raise ValueError("backend='torcharc' does not apply to SpeedFunction: that solver keeps "
                         "no graph, and the tensors fn depends on are unknown to torcharc, so "
                         "no gradient could be attached afterwards; use backend='torchdiffeq' "
                         "(the default here)")
    return config


class SpeedFunction(SpeedProfile):
    """A user speed function ``v(τ)`` integrated to ``s(τ) = ∫_0^τ v``.

    With ``antiderivative=S`` the distance is exact, ``s(τ) = S(τ) - S(0)``; otherwise
    ``ds/dτ = v(τ)`` is solved from ``s(0) = 0`` by the [`ODE`][torcharc.methods.ODE] method
    on its ``"torchdiffeq"`` backend (adaptive, with the defaults, error norm and step budget
    of torcharc's other torchdiffeq solves) at exactly the requested times, gradients
    flowing through the solver (or its adjoint) to whatever ``fn`` depends on. Speeds should
    be ``>= 0`` for a monotone path position (negative speeds move the follower back).

    ``fn`` and ``antiderivative`` are held as given, not as submodules: ``.to()`` and
    ``state_dict()`` cover the profile's own tensor (``T``), and ``fn``'s output is cast to
    the dtype of the times.

    Args:
        fn: ``v(τ)``: takes times ``(M,)`` and returns speeds ``(*batch, M)`` (or ``(M,)``).
        duration: ``T > 0``, a number or ``(*batch,)`` tensor (the buffer ``T``).
        antiderivative: optional ``S(τ)`` with the same signature, ``S' = v``.
        method: ``"ode"`` or a [`methods.ODE`][torcharc.methods.ODE] config: solver,
            tolerances, adjoint, solver options and ``max_steps`` (``grid`` and
            ``speed_floor`` configure inversion, and ``backend="torcharc"`` keeps no graph:
            they do not apply).
        **options: fields of the ODE config given next to ``method="ode"``, e.g.
            ``rtol=1e-10, atol=1e-12`` or ``solver="dopri5"``.

    Raises:
        TypeError: ``fn`` or ``antiderivative`` not callable, non-floating tensors, a method
            that is not the ODE method, an option the ODE config does not have.
        ValueError: ``duration <= 0`` or NaN/Inf, an ``fn`` whose output shape does not end
            in the number of times it was given, a bad option value, an inversion-only
            option, ``backend="torcharc"``, a method or options given with
            ``antiderivative`` (the distance is then exact), ``adjoint=True`` with an ``fn``
            that is not an ``nn.Module``.

    Shape:
        - ``fn(τ)``: ``(M,)`` to ``(*batch, M)``; ``duration``: ``(*batch,)`` or a number.

    Example:
        >>> p = SpeedFunction(lambda tau: 1.0 + tau, torch.tensor(2.0, dtype=torch.float64))
        >>> p.distance(torch.tensor([1.0, 2.0], dtype=torch.float64))
        tensor([1.5000, 4.0000], dtype=torch.float64)
    """

    def __init__(self, fn: Callable[[Tensor], Tensor], duration, *,
                 antiderivative: Callable[[Tensor], Tensor] | None = None,
                 method: str | methods.ODE = "ode", **options) -> None:
        super().__init__()
        if not callable(fn):
            raise TypeError(f"fn must be callable, got {type(fn).__name__}")
        if antiderivative is not None and not callable(antiderivative):
            raise TypeError(f"antiderivative must be callable, got "
                            f"{type(antiderivative).__name__}")
        if antiderivative is not None and (options or not isinstance(method, str)
                                           or method != "ode"):
            given = sorted(options) if options else ["method"]
            raise ValueError(f"{given} do not apply with antiderivative=: the distance is "
                             f"then exact, S(τ) - S(0), and no ODE is solved")
        self.method = _ode_config(method, options)
        if self.method.adjoint and not isinstance(fn, nn.Module):
            raise ValueError(f"adjoint=True needs fn to be an nn.Module (the adjoint method "
                             f"differentiates with respect to its parameters only), got "
                             f"{type(fn).__name__}")
        self._callables = (fn, antiderivative)        # a tuple: not registered as submodules
        self._register(T=("duration", duration))
        check_positive("duration", self.T)
        probe = self._call(fn, "fn", torch.zeros(1, dtype=self.dtype, device=self.device))
        self._batch = broadcast_shapes(probe.shape[:-1], self.T.shape)

    @property
    def fn(self) -> Callable[[Tensor], Tensor]:
        """The speed function ``v(τ)``."""
        return self._callables[0]

    @property
    def antiderivative(self) -> Callable[[Tensor], Tensor] | None:
        """The antiderivative ``S(τ)``, or ``None``."""
        return self._callables[1]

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

    def _on_sorted(self, tau: Tensor, kind: str) -> Tensor:
        """Evaluate on the sorted unique values of ``tau`` (plus 0), then gather back."""
        batch = broadcast_shapes(self.batch_shape, tau.shape[:-1])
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
        """``s`` at the sorted times ``grid`` ``(M,)``, ``(*batch, M)``.

        Every time ``τ_j`` has its own state, ``s_j(σ) = ∫_0^{σ τ_j} v``, solved over a
        pseudo-time ``σ`` from 0 to 1 (``ds_j/dσ = τ_j·v(σ τ_j)``, so ``fn`` sees times of
        shape ``(M,)`` as always): each answer is the end of a step, not a value read from
        the solver's dense output between steps (~1e-6 off at the default tolerances).
        """
        dtype = grid.dtype
        y0 = torch.zeros((*self.batch_shape, grid.shape[0]), dtype=dtype, device=grid.device)

        def rhs(sigma: Tensor, _s: Tensor) -> Tensor:
            v = self._call(self.fn, "fn", sigma.to(dtype) * grid)
            return (grid * v).to(sigma.dtype).expand(y0.shape)

        pseudo_time = torch.tensor([0.0, 1.0], dtype=dtype, device=grid.device)
        options = dataclasses.replace(self.method.ode_options(), backend="torchdiffeq")
        params = tuple(self.fn.parameters()) if options.adjoint else ()
        return solve(rhs, y0, pseudo_time, options, adjoint_params=params)[-1]

    def _distance(self, tau: Tensor) -> Tensor:
        return self._on_sorted(tau, "distance")

    def _speed(self, tau: Tensor) -> Tensor:
        return self._on_sorted(tau, "speed")
