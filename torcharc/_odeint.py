"""Where torcharc solves ODEs: its own batched solver, and the one torchdiffeq call site.

Two backends (see [ODE][torcharc.methods.ODE]):

- ``"torcharc"``: [integrate][torcharc._odeint.integrate], an explicit Dormand–Prince 5(4)
  pair whose every state element has its own pseudo-time, step size, error test and step
  budget. The ODEs torcharc solves are independent scalar problems stacked in one tensor
  (one per piece of a curve, or per target), so nothing couples them: an element that needs
  small steps takes them alone, the others finish and wait. The cost of a batch is its
  largest step count times one evaluation of the whole state, not the product of every
  curve's difficulties.
- ``"torchdiffeq"``: [solve][torcharc._odeint.solve], one ``torchdiffeq.odeint`` (or
  ``odeint_adjoint``) call with a single step size for the whole state, every torchdiffeq
  solver available.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch

Tensor = torch.Tensor


ADAPTIVE = ("dopri8", "dopri5", "bosh3", "fehlberg2", "adaptive_heun", "tsit5")
BACKENDS = ("torcharc", "torchdiffeq")
#: The solvers of the ``"torcharc"`` backend.
OWN_SOLVERS = ("dopri5",)
#: Default step budget per solve (per state element for ``"torcharc"``, per call for
#: ``"torchdiffeq"``). Smooth pieces take 10-60 steps at the default tolerances; a start on a
#: cusp adds about 20.
MAX_STEPS = 2000


class StepBudgetError(RuntimeError):
    """An ODE solve ran out of its step budget (or its step size underflowed).

    Attributes:
        index: the first failing state element, an index into the state's shape.
    """

    def __init__(self, message: str, index: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.index = index


def curve_name(batch_index: tuple[int, ...]) -> str:
    """``"curve 3"``, ``"curve (1, 2)"`` or ``"the curve"`` (unbatched) for error messages."""
    if not batch_index:
        return "the curve"
    return f"curve {batch_index[0]}" if len(batch_index) == 1 else f"curve {batch_index}"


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
        solver: ``None`` picks the backend's default: ``"dopri5"`` for ``"torcharc"``;
            ``"dopri8"`` (float64) or ``"dopri5"`` (float32) for ``"torchdiffeq"``, which
            takes any torchdiffeq method name (``"rk4"``, ``"bosh3"``…).
        rtol, atol: tolerances (states are scaled to O(1), so both act relatively).
            ``None`` picks a default for the dtype and backend.
        adjoint: ``"torchdiffeq"`` only: use ``torchdiffeq.odeint_adjoint`` (memory O(1) in
            the number of steps) instead of backpropagating through the solver's operations.
        options: extra torchdiffeq solver options (e.g. ``{"step_size": 1e-3}``).
        backend: ``"torcharc"`` or ``"torchdiffeq"``; ``None`` picks ``"torchdiffeq"``
            when a torchdiffeq-only choice is made (another ``solver``, ``options`` or
            ``adjoint``), else ``"torcharc"``.
        max_steps: step budget of each solve (attempted steps, rejected ones included).
    """

    solver: str | None = None
    rtol: float | None = None
    atol: float | None = None
    adjoint: bool = False
    options: dict = field(default_factory=dict)
    backend: str | None = None
    max_steps: int = MAX_STEPS

    def __post_init__(self) -> None:
        if self.backend is not None and self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)} or None, got "
                             f"{self.backend!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int):
            raise TypeError(f"max_steps must be an int, got {type(self.max_steps).__name__}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.resolved_backend == "torcharc":
            if self.solver is not None and self.solver not in OWN_SOLVERS:
                raise ValueError(f"solver {self.solver!r} is not available with "
                                 f"backend='torcharc' (it has {list(OWN_SOLVERS)}); use "
                                 f"backend='torchdiffeq' for torchdiffeq's solvers")
            if self.options or self.adjoint:
                what = "solver_options" if self.options else "adjoint=True"
                raise ValueError(f"{what} applies to backend='torchdiffeq' only, got "
                                 f"backend='torcharc'")

    @property
    def resolved_backend(self) -> str:
        """The backend that runs: as given, else ``"torchdiffeq"`` for torchdiffeq-only
        choices and ``"torcharc"`` otherwise."""
        if self.backend is not None:
            return self.backend
        if self.options or self.adjoint or (self.solver is not None
                                            and self.solver not in OWN_SOLVERS):
            return "torchdiffeq"
        return "torcharc"

    def solver_for(self, dtype: torch.dtype) -> str:
        """The solver: as given, else ``"dopri5"`` for ``"torcharc"``; for
        ``"torchdiffeq"`` ``"dopri8"`` in float64 (high order pays at tight tolerances) and
        ``"dopri5"`` in float32."""
        if self.solver is not None:
            return self.solver
        if self.resolved_backend == "torcharc":
            return "dopri5"
        return "dopri8" if dtype == torch.float64 else "dopri5"

    def tolerances(self, dtype: torch.dtype) -> tuple[float, float]:
        # float32 curves are integrated in a float64 state, so a tolerance below float32's
        # 1e-6 pays: at 1e-7 dopri5 meets the 1e-5 spacing target with its dense output
        # too, and takes fewer rejected steps than at 1e-6.
        if self.rtol is not None:
            rtol = self.rtol
        else:
            rtol = 1e-11 if dtype == torch.float64 else 1e-7
        atol = self.atol if self.atol is not None else rtol * 1e-2
        return rtol, atol


class _FirstOrderOnly(torch.autograd.Function):
    """The identity whose differentiable backward (``create_graph=True``) raises: marks a
    result whose second derivatives autograd would get wrong."""

    @staticmethod
    def forward(x: Tensor, message: str) -> Tensor:
        return x.clone()

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        ctx.message = inputs[1]

    @staticmethod
    def backward(ctx, grad: Tensor):
        if torch.is_grad_enabled():
            raise RuntimeError(ctx.message)
        return grad, None


_ADJOINT_SECOND_ORDER = (
    "second derivatives (create_graph=True) through methods.ODE(adjoint=True) are not "
    "available: torchdiffeq's adjoint backward is not itself differentiable; use "
    "adjoint=False, or method='quadrature' / 'table' for lengths")


def solve(func, y0: Tensor, grid: Tensor, opts: ODEOptions, adjoint_params=(), *,
          land: bool = False) -> Tensor:
    """Integrate ``dy/dτ = func(τ, y)`` with torchdiffeq; ``y`` at ``grid``, ``(len(grid), *y0)``.

    Tolerances and solver follow ``y0``'s dtype; a float32 state is carried in float64
    (hundreds of steps of float32 rounding would otherwise add up to more than the
    tolerance) while the curve still evaluates in its own dtype.

    ``land``: adaptive solvers step onto every grid point instead of interpolating there.

    Raises:
        StepBudgetError: an adaptive solver took ``opts.max_steps`` steps.
    """
    rtol, atol = opts.tolerances(y0.dtype)
    solver = opts.solver_for(y0.dtype)
    dtype = y0.dtype
    if dtype != torch.float64:
        y0, grid = y0.double(), grid.double()
    options = dict(opts.options)
    if solver in ADAPTIVE:
        options.setdefault("norm", linf_norm)
        options.setdefault("max_num_steps", opts.max_steps)
        # Land exactly on the end of the interval. Left free, the solver may step past it
        # into a region where the curve is clamped (its speed frozen at t = 1) and return the
        # end value by dense interpolation across that kink, far less accurate than a step.
        # ``land``: on every point of the grid (where its dense interpolant is not accurate
        # enough: dopri8's is ~1e-8 relative).
        options.setdefault("step_t", grid if land else grid[-1:])
    # Imported at first use: torchdiffeq imports scipy.integrate, most of a second that
    # every `import torcharc` and command-line call would pay.
    import torchdiffeq

    try:
        if opts.adjoint:
            out = torchdiffeq.odeint_adjoint(func, y0, grid, rtol=rtol, atol=atol,
                                             method=solver, options=options,
                                             adjoint_params=tuple(adjoint_params))
            if out.requires_grad:
                out = _FirstOrderOnly.apply(out, _ADJOINT_SECOND_ORDER)
        else:
            out = torchdiffeq.odeint(func, y0, grid, rtol=rtol, atol=atol, method=solver,
                                     options=options)
    except AssertionError as err:
        if "max_num_steps" not in str(err):
            raise
        raise StepBudgetError(
            f"the torchdiffeq solve ({solver}, rtol={rtol:g}) did not finish within "
            f"max_steps={opts.max_steps} steps; raise max_steps, loosen rtol, or use "
            f"backend='torcharc' (a step size per curve) or method='newton'") from None
    return out.to(dtype)


# ------------------------------------------------------------------ the batched solver
# Dormand–Prince 5(4) (Shampine's coefficients, as in torchdiffeq), FSAL.
#: The stage times ``c_i`` of a step, as fractions of its size (the seventh is the FSAL
#: stage, the next step's first).
STAGE_TIMES = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_E = (35 / 384 - 1951 / 21600, 0.0, 500 / 1113 - 22642 / 50085, 125 / 192 - 451 / 720,
      -2187 / 6784 + 12231 / 42400, 11 / 84 - 649 / 6300, -1 / 60)
# y at the step's midpoint, for the quartic dense output.
_MID = (6025192743 / 30085553152 / 2, 0.0, 51252292925 / 65400821598 / 2,
        -2691868925 / 45128329728 / 2, 187940372067 / 1594534317056 / 2,
        -1776094331 / 19743644256 / 2, 11237099 / 235043384 / 2)
_SAFETY, _GROW, _SHRINK = 0.9, 10.0, 0.2


def _combine(y: Tensor, h: Tensor, coef: tuple[float, ...], k: list[Tensor]) -> Tensor:
    acc = None
    for c, ki in zip(coef, k, strict=False):
        if c != 0.0:
            acc = c * ki if acc is None else acc + c * ki
    return y if acc is None else y + h * acc


@dataclass
class DenseSolution:
    """The end values of [integrate][torcharc._odeint.integrate] and, if asked for, its dense
    output: a quartic per attempted step of every element (rejected steps are empty).

    Shape:
        - ``y1``: the state's shape ``(*S,)``.
        - ``lo``, ``hi``, ``coef``: ``(*S, I)`` and ``(5, *S, I)`` over ``I`` iterations.
        - ``steps``: ``(*S,)``, attempted steps per element.
    """

    y1: Tensor
    steps: Tensor
    lo: Tensor | None = None
    hi: Tensor | None = None
    coef: Tensor | None = None
    dtype: torch.dtype = torch.float64

    def __call__(self, tau: Tensor, index: Tensor) -> Tensor:
        """The solution at pseudo-times ``tau`` in ``[0, 1]`` of elements ``index``.

        ``tau`` and ``index`` have the same shape ``(*batch, N)``, where the state is
        ``(*batch, K)`` and ``index`` selects along its last axis.
        """
        if self.lo is None:
            raise ValueError("this solution was computed without dense=True")
        iters = self.lo.shape[-1]
        k = self.hi.shape[-2]
        flat_hi = self.hi.reshape(-1, iters)                      # (M, I), rows sorted
        rows = (torch.arange(flat_hi.shape[0] // k, device=tau.device)
                .reshape(*self.hi.shape[:-2], 1) * k + index).reshape(-1)
        tq = tau.reshape(-1).to(flat_hi.dtype)
        # One sorted key per (element, iteration): element e's ends lie in [e, e + 1/2]. The
        # first iteration whose end reaches tau is an accepted step containing it (a
        # rejected one has lo = hi, the end of the element's previous step). Rounding of the
        # key can pick a neighbouring step for a tau within ~1e-11 of its end, whose
        # polynomial is just as accurate there.
        base = torch.arange(flat_hi.shape[0], dtype=flat_hi.dtype, device=tau.device)
        keys = (base.unsqueeze(-1) + 0.5 * flat_hi).reshape(-1)
        found = torch.searchsorted(keys, rows.to(keys.dtype) + 0.5 * tq)
        it = (found - rows * iters).clamp(0, iters - 1)
        pos = rows * iters + it
        lo = self.lo.reshape(-1).index_select(0, pos)
        hi = self.hi.reshape(-1).index_select(0, pos)
        c = self.coef.reshape(5, -1).index_select(1, pos)
        width = hi - lo
        x = torch.where(width > 0, (tq - lo) / torch.where(width > 0, width, 1.0), 0.0)
        out = c[4]
        for j in (3, 2, 1, 0):
            out = out * x + c[j]
        return out.reshape(tau.shape).to(self.dtype)

    def ends(self) -> Tensor:
        """The solution at the end of every attempted step, ``(*S, I)`` (a rejected step's
        is its start)."""
        if self.lo is None:
            raise ValueError("this solution was computed without dense=True")
        return torch.where(self.hi > self.lo, self.coef.sum(0), self.coef[0])

    def crossing(self, value: Tensor, pos: Tensor, iterations: int = 12) -> Tensor:
        """The pseudo-time at which step ``pos`` reaches ``value``, for an increasing
        solution: a root of the step's quartic on the step, by Newton's method kept inside a
        bracket (bisection where a Newton step leaves it).

        ``pos`` indexes the flattened ``(*S, I)`` steps; ``value`` has its shape (state
        units). A value outside the step's range gives the nearer end.
        """
        if self.lo is None:
            raise ValueError("this solution was computed without dense=True")
        flat = pos.reshape(-1)
        lo = self.lo.reshape(-1).index_select(0, flat)
        hi = self.hi.reshape(-1).index_select(0, flat)
        c = self.coef.reshape(5, -1).index_select(1, flat)
        v = value.reshape(-1).to(c.dtype)
        q0, q1 = c[0], c.sum(0)
        rise = q1 - q0
        x = torch.where(rise > 0, (v - q0) / torch.where(rise > 0, rise, 1.0), 0.0)
        x = x.clamp(0.0, 1.0)
        left, right = torch.zeros_like(x), torch.ones_like(x)
        d1, d2, d3, d4 = c[1], 2 * c[2], 3 * c[3], 4 * c[4]
        for _ in range(iterations):
            f = (((c[4] * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0] - v
            df = ((d4 * x + d3) * x + d2) * x + d1
            below = f < 0
            left = torch.where(below, x, left)
            right = torch.where(below, right, x)
            step = x - f / df
            ok = (step >= left) & (step <= right)
            x = torch.where(ok, step, 0.5 * (left + right))
        tau = lo + x * (hi - lo)
        return tau.reshape(pos.shape).to(self.dtype)


def integrate(func: Callable[[Tensor, Tensor], Tensor] | None, y0: Tensor, opts: ODEOptions, *,
              dense: bool = False, label: Callable[[tuple[int, ...]], str] | None = None,
              bounds: tuple[float, float] | None = None,
              min_step: Tensor | None = None,
              floor: Tensor | Callable[..., Tensor] | None = None,
              rate: Callable[[Tensor], Tensor] | None = None,
              ) -> DenseSolution:
    """Solve ``dy/dτ = func(τ, y)`` from ``τ = 0`` to ``1`` for every element of ``y0`` at once.

    Each element has its own ``τ``, step size and error test
    ``|err| ≤ max(atol + rtol·max(|y|, |y_new|), floor)``: ``func`` receives ``τ`` of the
    state's shape and
    must treat elements independently. Runs without autograd; the callers attach gradients
    by the implicit-function theorem. A float32 state is carried in float64.

    Args:
        func: the right-hand side, ``(τ, y) -> dy/dτ``, all of the state's shape (``None``
            when ``rate`` is given).
        y0: the initial state ``(*S,)``.
        opts: tolerances and ``max_steps`` (attempted steps per element).
        dense: keep every step's quartic interpolant (``DenseSolution.__call__``).
        label: names a failing element for the error message (from its index).
        bounds: where the solution lies; a step any of whose stages leaves these bounds (by
            more than half their range) is rejected. Near a point where the right-hand side
            is singular (a start on a cusp) a too-long step can overshoot wildly in one stage
            and, once ``func`` clamps its argument, hide it from the error estimate.
        min_step: per element (state shape), a step size at or below which a step is
            accepted whatever its error estimate: where ``τ`` maps to a curve parameter
            with the resolution of its float spacing, the right-hand side is a staircase
            of rounding noise that no smaller step resolves. A step is never made smaller
            than it: once there, steps stay at ``min_step`` until the error test passes.
        floor: per element (broadcast to the state), an absolute error that is not asked
            for (``inf``: every step passes): where the state's error maps to a distance
            along the curve, the errors below the coordinates' rounding. Rounding noise in
            the right-hand side (a piece whose speed is noise) then costs a few steps, not
            the step budget. Either a tensor or ``floor(τ, h, k, dy)``, called on every
            step attempt with the step's start ``τ``, size ``h``, its seven stage
            derivatives ``k`` (stage ``i`` at ``τ + c_i h``, the last at the step's end)
            and its increment ``dy``, for a floor that depends on the step (one that
            scales with the step lets the floors of a solve add up to a fixed amount).
        rate: a right-hand side of ``τ`` alone (a quadrature, ``dy/dτ = f(τ)``), called on
            the stage times of a step all at once: ``(*S, 5) -> (*S, 5)``. Its stages do not
            wait for each other, so a step costs one evaluation, not six.

    Returns:
        A [DenseSolution][torcharc._odeint.DenseSolution]; ``y1`` is in ``y0``'s dtype.

    Raises:
        StepBudgetError: an element used ``max_steps`` steps, or its step no longer moved
            ``τ`` (the right-hand side is not resolvable there), or it became non-finite.
    """
    rtol, atol = opts.tolerances(y0.dtype)
    dtype = y0.dtype
    if rate is not None:
        return _quadrature(rate, y0, opts, dense, label, min_step, floor)
    with torch.no_grad():
        y = y0.detach().to(torch.float64)
        if isinstance(floor, Tensor):
            floor = floor.detach().to(torch.float64).expand_as(y)
        if min_step is not None:
            min_step = min_step.detach().to(torch.float64).expand_as(y)
        tau = torch.zeros_like(y)
        one = torch.ones_like(y)
        h = torch.full_like(y, 1e-2)
        steps = torch.zeros(y.shape, dtype=torch.int64, device=y.device)
        f0 = func(tau, y).to(torch.float64)
        done = torch.zeros(y.shape, dtype=torch.bool, device=y.device)
        los, his, coefs = [], [], []
        if bounds is not None:      # half the range of slack: only gross overshoots count
            lower = bounds[0] - 0.5 * (bounds[1] - bounds[0])
            upper = bounds[1] + 0.5 * (bounds[1] - bounds[0])
        while True:
            active = ~done
            if not bool(active.any()):
                break
            last = h >= 1 - tau
            h = torch.where(active, torch.where(last, 1 - tau, h), 0.0)
            k = [f0]
            inside = torch.ones_like(active)
            for i in range(1, 7):
                yi = _combine(y, h, _A[i], k)
                if bounds is not None:
                    inside = inside & (yi >= lower) & (yi <= upper)
                k.append(func(tau + STAGE_TIMES[i] * h, yi).to(torch.float64))
            y_new = _combine(y, h, _A[6], k)                  # 5th order (row 6 = weights)
            err = h * sum(e * ki for e, ki in zip(_E, k, strict=True) if e != 0.0)
            scale = atol + rtol * torch.maximum(y.abs(), y_new.abs())
            if floor is not None:
                scale = torch.maximum(scale, floor(tau, h, k, y_new - y) if callable(floor)
                                      else floor)
            ratio = (err.abs() / scale).nan_to_num(nan=torch.inf)
            finite = torch.isfinite(y_new)
            small_enough = ratio <= 1
            if min_step is not None:
                small_enough = small_enough | (h <= min_step)
            accept = active & small_enough & finite & inside
            # The last step lands exactly on 1, and so does one that rounds onto it.
            last = last | (tau + h >= 1)
            tau_new = torch.where(last, one, tau + h)
            if dense:
                los.append(tau)
                his.append(torch.where(accept, tau_new, tau))
                coefs.append(_dense_coefficients(y, y_new, h, k))
            tau = torch.where(accept, tau_new, tau)
            y = torch.where(accept, y_new, y)
            f0 = torch.where(accept, k[6], f0)
            steps = steps + active
            done = done | (accept & last)
            factor = torch.where(ratio > 0, _SAFETY * ratio.pow(-0.2), _GROW)
            factor = factor.nan_to_num(nan=_SHRINK).clamp(_SHRINK, _GROW)
            factor = torch.where(accept, factor, factor.clamp_max(1.0))
            factor = torch.where(inside, factor, _SHRINK)
            h = torch.where(finite, h * factor, h * _SHRINK)
            if min_step is not None:
                h = torch.where(finite & inside, torch.maximum(h, min_step), h)
            stuck = active & ~done & ((tau + h == tau) | (steps >= opts.max_steps))
            if bool(stuck.any()):
                _fail(stuck, steps, tau, opts, rtol, label)
    if not dense:
        return DenseSolution(y.to(dtype), steps)
    lo = torch.stack(los, -1)
    hi = torch.stack(his, -1)
    coef = torch.stack(coefs, -1)
    return DenseSolution(y.to(dtype), steps, lo, hi, coef, dtype)


def _dense_coefficients(y: Tensor, y_new: Tensor, h: Tensor, k: list[Tensor]) -> Tensor:
    """The quartic of every step, ``(5, *shape)``: Dormand–Prince's dense output (its
    midpoint value and the end derivatives), in powers of the step's fraction."""
    f0, f1 = k[0], k[6]
    y_mid = _combine(y, h, _MID, k)
    a = 2 * h * (f1 - f0) - 8 * (y_new + y) + 16 * y_mid
    b = h * (5 * f0 - 3 * f1) + 18 * y + 14 * y_new - 32 * y_mid
    c = h * (f1 - 4 * f0) - 11 * y - 5 * y_new + 16 * y_mid
    return torch.stack([y, h * f0, c, b, a])


def _quadrature(rate: Callable[[Tensor], Tensor], y0: Tensor, opts: ODEOptions, dense: bool,
                label, min_step: Tensor | None, floor) -> DenseSolution:
    """[integrate][torcharc._odeint.integrate] for a right-hand side of ``τ`` alone.

    The same steps, error test and controller, with what that allows: a step's stages in one
    call of ``rate`` (stages 5 and 6 coincide), finished elements held by a zero step
    (``τ = 1`` leaves no room) instead of masks, and the dense output made once from the
    recorded stages after the loop.
    """
    rtol, atol = opts.tolerances(y0.dtype)
    dtype = y0.dtype
    with torch.no_grad():
        y = y0.detach().to(torch.float64)
        device = y.device
        stage_times = torch.tensor(STAGE_TIMES[1:6], dtype=torch.float64, device=device)
        weights = torch.tensor(_A[6][1:6], dtype=torch.float64, device=device)
        errors = torch.tensor(_E[1:5] + (_E[5] + _E[6],), dtype=torch.float64, device=device)
        if isinstance(floor, Tensor):
            floor = floor.detach().to(torch.float64).expand_as(y)
        if min_step is not None:
            min_step = min_step.detach().to(torch.float64).expand_as(y)
        tau = torch.zeros_like(y)
        h = torch.full_like(y, 1e-2)
        steps = torch.zeros(y.shape, dtype=torch.int64, device=device)
        f0 = rate(tau.unsqueeze(-1)).squeeze(-1).to(torch.float64)
        record = []
        iteration = 0
        while True:
            alive = tau < 1
            if not bool(alive.any()):
                break
            if iteration >= opts.max_steps:
                _fail(alive, steps, tau, opts, rtol, label)
            rest = 1 - tau
            last = h >= rest
            h = torch.where(last, rest, h)                      # 0 once an element is done
            fs = rate(tau.unsqueeze(-1) + h.unsqueeze(-1) * stage_times).to(torch.float64)
            y_new = y + h * (fs @ weights + _A[6][0] * f0)
            err = h * (fs @ errors + _E[0] * f0)
            scale = atol + rtol * torch.maximum(y.abs(), y_new.abs())
            if floor is not None:
                k = [f0, *fs.unbind(-1), fs[..., 4]] if callable(floor) else None
                scale = torch.maximum(scale, floor(tau, h, k, y_new - y) if callable(floor)
                                      else floor)
            ratio = err.abs() / scale
            finite = torch.isfinite(y_new)
            small_enough = ratio <= 1
            if min_step is not None:
                small_enough = small_enough | (h <= min_step)
            accept = small_enough & finite
            tau_new = torch.where(last, 1.0, (tau + h).clamp_max(1.0))
            if dense:
                record.append((tau, torch.where(accept, tau_new, tau), y, y_new, h, f0, fs))
            tau = torch.where(accept, tau_new, tau)
            y = torch.where(accept, y_new, y)
            f0 = torch.where(accept, fs[..., 4], f0)
            steps = steps + alive
            factor = (_SAFETY * ratio.pow(-0.2)).nan_to_num(nan=_SHRINK).clamp(_SHRINK, _GROW)
            factor = torch.where(accept, factor, factor.clamp_max(1.0))
            h = h * factor
            if min_step is not None:
                h = torch.where(finite, torch.maximum(h, min_step), h)
            iteration += 1
            stuck = (tau + h == tau) & (tau < 1)
            if bool(stuck.any()):
                _fail(stuck, steps, tau, opts, rtol, label)
    if not dense:
        return DenseSolution(y.to(dtype), steps)
    lo, hi, ys, ys_new, hs, f0s, fss = (torch.stack(z, -1) for z in zip(*record, strict=True))
    k = [f0s, *fss.unbind(-2), fss[..., 4, :]]
    coef = _dense_coefficients(ys, ys_new, hs, k)
    return DenseSolution(y.to(dtype), steps, lo, hi, coef, dtype)


def _fail(stuck: Tensor, steps: Tensor, tau: Tensor, opts: ODEOptions, rtol: float,
          label) -> None:
    idx = tuple(int(i) for i in torch.nonzero(stuck)[0])
    where = label(idx) if label is not None else f"state element {idx}"
    count = int(stuck.sum())
    reason = (f"used its step budget max_steps={opts.max_steps}"
              if int(steps[idx]) >= opts.max_steps
              else "could not make progress (its step size underflowed)")
    raise StepBudgetError(
        f"the ODE solve for {where} {reason} at pseudo-time {float(tau[idx]):.3g} of 1 "
        f"({count} element(s) failed); raise max_steps, loosen rtol (now {rtol:g}), or use "
        f"method='newton' or method='table'", idx)
