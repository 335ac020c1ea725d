"""Method configurations: *what* to compute is the function, *how* is one of these objects.

Every public function that takes ``method=`` accepts either a short name or one of these
dataclasses; keyword options given next to a name override the defaults of that method,
and an option the method does not have is an error that lists the ones it does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ._odeint import ODEOptions


@dataclass(frozen=True)
class Quadrature:
    """Adaptive composite Gauss–Legendre (``n``/``2n`` pair, batched bisection).

    Attributes:
        tol: relative tolerance on each curve's length (default 1e-13 float64, 1e-6 float32).
        nodes: ``n``; the ``2n``-point value is returned.
        max_intervals: cap on intervals per curve (reaching it warns).
    """

    tol: float | None = None
    nodes: int = 8
    max_intervals: int = 1 << 14


@dataclass(frozen=True)
class Table:
    """The arc-length lookup table (see :class:`~torcharc.ArcLengthTable` for each option)."""

    size: int | None = None
    tol: float | None = None
    mode: str = "integrated"
    interpolation: str = "hermite"
    max_size: int = 1 << 14

    def table_kwargs(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ODE:
    """Solve with torchdiffeq: ``ds/dt = ‖P'(t)‖`` for lengths, ``dt/ds = 1/‖P'(t)‖`` to invert.

    Attributes:
        solver, rtol, atol, adjoint, solver_options: see :class:`torcharc._odeint.ODEOptions`;
            defaults ``"dopri8"`` with ``rtol`` 1e-11 (float64), ``"dopri5"`` with 1e-7
            (float32, whose state is carried in float64). Adaptive solvers use the L∞
            error norm and end each solve exactly on its last point.
        grid: inversion only. ``"per_query"`` gives every target its own state, integrated
            from the start of its piece in a pseudo-time ``τ ∈ [0, 1]`` (state size
            ``B·N``; never crosses a joint or cusp). ``"shared"`` solves one state per curve
            along the sorted union of shared targets (state size ``B``, the cheapest, but it
            steps across joints; targets between steps come from the solver's dense
            interpolant, ~1e-8 relative). ``"auto"`` picks ``"shared"`` for more than 64
            1-D targets on curves of one smooth piece, else ``"per_query"``.
        speed_floor: ``dt/ds = 1 / max(‖P'‖, speed_floor · v̄)`` with ``v̄`` the piece's mean
            speed, which keeps the right-hand side finite at cusps and zero-length pieces.
    """

    solver: str | None = None
    rtol: float | None = None
    atol: float | None = None
    adjoint: bool = False
    solver_options: dict = field(default_factory=dict)
    grid: str = "auto"
    speed_floor: float = 1e-8

    def ode_options(self) -> ODEOptions:
        return ODEOptions(self.solver, self.rtol, self.atol, self.adjoint,
                          dict(self.solver_options))


@dataclass(frozen=True)
class Newton:
    """Safeguarded Newton on ``s(t) - s* = 0`` from the table's estimate (Eberly's hybrid).

    ``s(t)`` comes from the adaptive quadrature behind the table (the lengths of the
    intervals before ``t`` plus an 8-point Gauss–Legendre integral inside its own, exact to
    rounding); a step that leaves the bracket, or meets zero speed, becomes a bisection step.

    Attributes:
        iterations: fixed number of batched iterations (quadratic convergence: the default
            table's ~1e-6 start reaches rounding level in float64 after 2).
        table: the :class:`Table` that gives the start and the bracket.
    """

    iterations: int = 2
    table: Table = field(default_factory=lambda: Table(size=None, tol=1e-6))


NAMES = {"quadrature": Quadrature, "table": Table, "ode": ODE, "newton": Newton}


def resolve(method, allowed: tuple[str, ...], options: dict):
    """Turn ``method`` (a name or a config object) plus keyword ``options`` into a config."""
    if isinstance(method, str):
        if method not in allowed:
            raise ValueError(f"unknown method {method!r}; valid methods are {list(allowed)}")
        cls = NAMES[method]
        config = cls()
    else:
        valid = tuple(NAMES[n] for n in allowed)
        if not isinstance(method, valid):
            raise TypeError(f"method must be one of {list(allowed)} or a config object of type "
                            f"{[c.__name__ for c in valid]}, got {type(method).__name__}")
        config = method
    if options:
        names = {f.name for f in dataclasses.fields(config)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise TypeError(f"unknown option(s) {unknown} for method "
                            f"{type(config).__name__.lower()!r}; valid options are {sorted(names)}")
        if isinstance(config, Newton) and isinstance(options.get("table"), dict):
            options = {**options, "table": Table(**options["table"])}
        config = dataclasses.replace(config, **options)
    return config
