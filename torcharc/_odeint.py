"""One place where torcharc calls torchdiffeq, so every ODE gets the same options."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torchdiffeq

Tensor = torch.Tensor


ADAPTIVE = ("dopri8", "dopri5", "bosh3", "fehlberg2", "adaptive_heun", "tsit5")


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
        solver: a torchdiffeq method name (``"dopri8"``, ``"dopri5"``, ``"bosh3"``, ``"rk4"``…);
            ``None`` picks ``"dopri8"`` for float64 and ``"dopri5"`` for float32.
        rtol, atol: tolerances passed to ``torchdiffeq.odeint`` (states are scaled to O(1),
            so both act relatively). ``None`` picks a default for the dtype.
        adjoint: use ``torchdiffeq.odeint_adjoint`` (memory O(1) in the number of steps)
            instead of backpropagating through the solver's operations.
        options: extra solver options (e.g. ``{"step_size": 1e-3}`` for fixed-step solvers).
    """

    solver: str | None = None
    rtol: float | None = None
    atol: float | None = None
    adjoint: bool = False
    options: dict = field(default_factory=dict)

    def solver_for(self, dtype: torch.dtype) -> str:
        """The solver: as given, else ``"dopri8"`` in float64 (high order pays at tight
        tolerances) and ``"dopri5"`` in float32."""
        if self.solver is not None:
            return self.solver
        return "dopri8" if dtype == torch.float64 else "dopri5"

    def tolerances(self, dtype: torch.dtype) -> tuple[float, float]:
        # float32 curves are integrated in a float64 state, so a tolerance below float32's
        # 1e-6 pays: at 1e-7 dopri5 meets the 1e-5 spacing target with its dense output
        # too, and takes fewer rejected steps than at 1e-6.
        rtol = self.rtol if self.rtol is not None else (1e-11 if dtype == torch.float64 else 1e-7)
        atol = self.atol if self.atol is not None else rtol * 1e-2
        return rtol, atol


def solve(func, y0: Tensor, grid: Tensor, opts: ODEOptions, adjoint_params=()) -> Tensor:
    """Integrate ``dy/dτ = func(τ, y)`` and return ``y`` at ``grid``, shape ``(len(grid), *y0)``.

    Tolerances and solver follow ``y0``'s dtype; a float32 state is carried in float64
    (hundreds of steps of float32 rounding would otherwise add up to more than the
    tolerance) while the curve still evaluates in its own dtype.
    """
    rtol, atol = opts.tolerances(y0.dtype)
    solver = opts.solver_for(y0.dtype)
    dtype = y0.dtype
    if dtype != torch.float64:
        y0, grid = y0.double(), grid.double()
    options = dict(opts.options)
    if solver in ADAPTIVE:
        options.setdefault("norm", linf_norm)
        # Land exactly on the end of the interval. Left free, the solver may step past it
        # into a region where the curve is clamped (its speed frozen at t = 1) and return the
        # end value by dense interpolation across that kink, far less accurate than a step.
        options.setdefault("step_t", grid[-1:])
    if opts.adjoint:
        out = torchdiffeq.odeint_adjoint(func, y0, grid, rtol=rtol, atol=atol, method=solver,
                                         options=options, adjoint_params=tuple(adjoint_params))
    else:
        out = torchdiffeq.odeint(func, y0, grid, rtol=rtol, atol=atol, method=solver,
                                 options=options)
    return out.to(dtype)
