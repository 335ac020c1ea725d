"""One place where torcharc calls torchdiffeq, so every ODE gets the same options."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torchdiffeq

Tensor = torch.Tensor


def linf_norm(x: Tensor) -> Tensor:
    """Max norm for step-size control: every curve of a batch meets the tolerance.

    torchdiffeq's default RMS norm averages over the state, so with B curves one of them can
    miss the tolerance by ``sqrt(B)``; the maximum does not let any of them off.
    """
    return x.abs().max()


@dataclass
class ODEOptions:
    """How the ODE methods solve.

    Attributes:
        solver: a torchdiffeq method name (``"dopri5"``, ``"dopri8"``, ``"bosh3"``, ``"rk4"``…).
        rtol, atol: tolerances passed to ``torchdiffeq.odeint`` (states are scaled to O(1),
            so both act relatively). ``None`` picks a default for the dtype.
        adjoint: use ``torchdiffeq.odeint_adjoint`` (memory O(1) in the number of steps)
            instead of backpropagating through the solver's operations.
        options: extra solver options (e.g. ``{"step_size": 1e-3}`` for fixed-step solvers).
    """

    solver: str = "dopri5"
    rtol: float | None = None
    atol: float | None = None
    adjoint: bool = False
    options: dict = field(default_factory=dict)

    def tolerances(self, dtype: torch.dtype) -> tuple[float, float]:
        rtol = self.rtol if self.rtol is not None else (1e-11 if dtype == torch.float64 else 1e-6)
        atol = self.atol if self.atol is not None else rtol * 1e-2
        return rtol, atol


def solve(func, y0: Tensor, grid: Tensor, opts: ODEOptions, adjoint_params=()) -> Tensor:
    """Integrate ``dy/dτ = func(τ, y)`` and return ``y`` at ``grid``, shape ``(len(grid), *y0)``."""
    rtol, atol = opts.tolerances(y0.dtype)
    options = dict(opts.options)
    fixed = opts.solver in ("euler", "midpoint", "rk4", "explicit_adams", "implicit_adams")
    if not fixed:
        options.setdefault("norm", linf_norm)
    if opts.adjoint:
        return torchdiffeq.odeint_adjoint(func, y0, grid, rtol=rtol, atol=atol,
                                          method=opts.solver, options=options,
                                          adjoint_params=tuple(adjoint_params))
    return torchdiffeq.odeint(func, y0, grid, rtol=rtol, atol=atol, method=opts.solver,
                              options=options)
