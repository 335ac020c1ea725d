"""Method configurations: *what* to compute is the function, *how* is one of these objects.

Every public function that takes ``method=`` accepts either a short name (a key of
[`NAMES`][torcharc.methods.NAMES]) or one of these configs; keyword options given next to a
name override that method's defaults. A config checks its fields when it is made and does its
own work: it measures lengths ([`Method.arc_length`][torcharc.methods.Method.arc_length]),
inverts them ([`Method.invert`][torcharc.methods.Method.invert]) and provides the table it
inverts with ([`Method.table_for`][torcharc.methods.Method.table_for]). An option the
method does not have, or one that does not apply to the call, is an error, never ignored.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from dataclasses import dataclass, field
from typing import ClassVar

import torch

from ._odeint import ADAPTIVE, BACKENDS, MAX_STEPS, ODEOptions
from ._queries import expand_shared
from ._validation import check_choice, check_positive_int
from .arclength import interpolant
from .arclength.ode import ode_arc_length
from .arclength.pieces import piece_edges
from .arclength.quadrature import adaptive_intervals
from .arclength.ragged import RaggedArcLengthTable
from .arclength.table import (
    INTERPOLATIONS,
    MODES,
    ArcLengthTable,
    check_nodes,
    default_interpolation,
)
from .curves.ragged import is_ragged, over_buckets
from .inverse.newton import newton_invert, newton_measure
from .inverse.ode import GRIDS, ode_invert
from .inverse.targets import distances, zero_length

Tensor = torch.Tensor

#: The table types a method accepts as ``table=``.
TABLES = (ArcLengthTable, RaggedArcLengthTable)

FIXED_STEP_SOLVERS = ("euler", "midpoint", "rk4", "explicit_adams", "implicit_adams",
                      "fixed_adams", "heun3")


def _positive_number(name: str, value, *, optional: bool = True) -> None:
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number{' or None' * optional}, "
                         f"got {value!r}")


class Method(abc.ABC):
    """Abstract base of the method configs (frozen dataclasses, validated when made)."""

    name: ClassVar[str]
    uses_table: ClassVar[bool] = False

    def __post_init__(self) -> None:
        self._validate()

    @abc.abstractmethod
    def _validate(self) -> None:
        """Raise TypeError/ValueError for a field of the wrong kind or value."""

    # ------------------------------------------------------------------ what a method does
    def arc_length(self, curve, t: Tensor | None = None, *, table=None) -> Tensor:
        """``L`` ``(*batch,)`` for ``t=None``, else ``s(t)`` ``(*batch, N)`` at validated,
        clamped ``t`` ``(*batch, N)``."""
        raise TypeError(f"method {self.name!r} does not measure arc length; use one of "
                        f"{[n for n, c in NAMES.items() if c.arc_length is not Method.arc_length]}")

    def invert(self, curve, x: Tensor, *, shared: bool, normalized: bool, wrap: bool,
               table=None) -> Tensor:
        """``t`` ``(*batch, N)`` at validated targets ``x`` (``(N,)`` when ``shared``)."""
        raise TypeError(f"method {self.name!r} does not invert arc length; use one of "
                        f"{[n for n, c in NAMES.items() if c.invert is not Method.invert]}")

    def table_for(self, curve, table=None) -> ArcLengthTable | None:
        """The table this method inverts ``curve`` with: ``table`` checked against the curve,
        or a new one; ``None`` for methods that use no table (``table`` must then be None)."""
        if table is not None:
            raise ValueError(f"table= applies to the methods that use a table "
                             f"{[n for n, c in NAMES.items() if c.uses_table]}; method "
                             f"{self.name!r} does not use one")
        return None

    def total_length(self, curve, table=None) -> Tensor:
        """``L`` ``(*batch,)`` as this method's inversion measures it; ``table`` is what
        [`table_for`][torcharc.methods.Method.table_for] returned."""
        return table.length if table is not None else self.arc_length(curve)


def _per_bucket_length(method: Method, curve, t: Tensor | None) -> Tensor:
    """``method.arc_length`` bucket by bucket of a ragged batch."""
    return curve.map(lambda c, tk: method.arc_length(c, tk), t, shared=t is None,
                     dim=-1 if t is None else -2)


def _per_bucket_inversion(method: Method, curve, x: Tensor, shared: bool, normalized: bool,
                          wrap: bool, table) -> Tensor:
    """``method.invert`` bucket by bucket of a ragged batch (each with its part of the
    ragged table, when the method uses one)."""
    if table is not None:
        buckets = [(rows, (sub, part)) for (rows, sub), part in
                   zip(table.bucket_curves(), table.parts, strict=True)]
    else:
        buckets = [(rows, (sub, None)) for rows, sub in curve.buckets()]
    parts = over_buckets(buckets, lambda item, xk: method.invert(
        item[0], xk, shared=shared, normalized=normalized, wrap=wrap, table=item[1]), x,
        shared=shared)
    return (table if table is not None else curve).combine(parts, -2)


def check_table(table, curve) -> ArcLengthTable | RaggedArcLengthTable:
    """``table`` if it is a table ([`ArcLengthTable`][torcharc.ArcLengthTable], or
    [`RaggedArcLengthTable`][torcharc.RaggedArcLengthTable] for a ragged batch) built for
    ``curve`` as it is now (its ``check_for``), else TypeError/ValueError."""
    if not isinstance(table, TABLES):
        raise TypeError(f"table must be an ArcLengthTable (a RaggedArcLengthTable for a ragged "
                        f"batch), got {type(table).__name__}")
    table.check_for(curve)
    return table


@dataclass(frozen=True)
class Quadrature(Method):
    """Adaptive composite Gauss–Legendre (``n``/``2n`` pair, batched bisection).

    Attributes:
        tol: relative tolerance on each curve's length (default 1e-13 float64, 1e-6 float32).
        nodes: ``n``; the ``2n``-point value is returned.
        max_intervals: cap on intervals per curve (reaching it warns); default
            ``16384 + 64·pieces``, growing with the curve's number of pieces so that a long
            spline meets ``tol`` as a short one does.
    """

    name: ClassVar[str] = "quadrature"
    tol: float | None = None
    nodes: int = 8
    max_intervals: int | None = None

    def _validate(self) -> None:
        _positive_number("tol", self.tol)
        check_positive_int("nodes", self.nodes)
        if self.max_intervals is not None:
            check_positive_int("max_intervals", self.max_intervals)

    def arc_length(self, curve, t=None, *, table=None) -> Tensor:
        self.table_for(curve, table)
        if is_ragged(curve):
            return _per_bucket_length(self, curve, t)
        iv = adaptive_intervals(curve, piece_edges(curve), tol=self.tol, nodes=self.nodes,
                                max_intervals=self.max_intervals)
        return iv.length.sum(-1) if t is None else iv.s_at(curve, t)


@dataclass(frozen=True)
class Table(Method):
    """The arc-length lookup table (see [`ArcLengthTable`][torcharc.ArcLengthTable] for each
    option).

    Attributes:
        size: intervals per curve to start from; with ``tol=None``, exactly that many
            (a fixed-size table: a fixed cost per build, no host reads, one graph under
            ``torch.compile``: the training path).
        tol: target relative spacing error.
        mode: ``"integrated"`` or ``"chord"``.
        interpolation: ``"gauss"`` (an integrated ``s(t)`` per interval, inverted by
            Newton), ``"hermite"`` or ``"linear"``; default ``None``: ``"gauss"`` for a
            table sized by ``tol`` (the default table), ``"hermite"`` for a fixed-size or
            chord table.
        max_size: cap on intervals per curve; default ``None``: ``16384 + 64·pieces``.
        nodes: Gauss–Legendre nodes per interval of a ``"gauss"`` table, 8, 12 or 16;
            default ``None``: for a table built to answer at most 64 targets per curve
            (``invert``, ``sample_constant_speed``) 16 in float64 and 12 in float32 (fewer,
            longer intervals: a cheaper build where the build is most of the call), else
            12 and 8.
    """

    name: ClassVar[str] = "table"
    uses_table: ClassVar[bool] = True
    size: int | None = None
    tol: float | None = None
    mode: str = "integrated"
    interpolation: str | None = None
    max_size: int | None = None
    nodes: int | None = None

    def _validate(self) -> None:
        if self.size is not None:
            check_positive_int("size", self.size)
        _positive_number("tol", self.tol)
        check_choice("mode", self.mode, MODES)
        if self.interpolation is not None:
            check_choice("interpolation", self.interpolation, INTERPOLATIONS)
        if self.max_size is not None:
            check_positive_int("max_size", self.max_size)
        if self.tol is not None and self.mode == "chord":
            raise ValueError("tol applies to mode='integrated' only; a chord table is sized by "
                             "size=")
        if self.nodes is not None:
            check_nodes(self.nodes, self._interpolation(), torch.float64)

    def _interpolation(self) -> str:
        return (default_interpolation(self.mode, self.size, self.tol)
                if self.interpolation is None else self.interpolation)

    def build(self, curve, queries: int | None = None) -> ArcLengthTable | RaggedArcLengthTable:
        """A new table of ``curve`` with these options: an
        [`ArcLengthTable`][torcharc.ArcLengthTable], or for a ragged batch a
        [`RaggedArcLengthTable`][torcharc.RaggedArcLengthTable]. ``queries``: how many targets
        per curve the call answers, if known (it picks a ``"gauss"`` table's ``nodes``)."""
        kind = RaggedArcLengthTable if is_ragged(curve) else ArcLengthTable
        options = dataclasses.asdict(self)
        if self.nodes is None and queries is not None and self._interpolation() == "gauss":
            # (Every curve of a ragged batch answers as many: each its own table's count.)
            options["nodes"] = interpolant.nodes_for(curve.dtype, queries)
        return kind(curve, **options)

    def table_for(self, curve, table=None, queries: int | None = None
                  ) -> ArcLengthTable | RaggedArcLengthTable:
        return self.build(curve, queries) if table is None else check_table(table, curve)

    def arc_length(self, curve, t=None, *, table=None) -> Tensor:
        table = self.table_for(curve, table)
        return table.length if t is None else table.s_of_t(t)

    def invert(self, curve, x, *, shared, normalized, wrap, table=None) -> Tensor:
        table = self.table_for(curve, table, queries=x.shape[-1])
        if wrap and is_ragged(curve):
            # A ragged batch may mix closed and open curves (its buckets never do): wrap
            # bucket by bucket.
            return _per_bucket_inversion(self, curve, x, shared, normalized, wrap, table)
        if shared and not (wrap and curve.closed):
            # Shared targets keep their (N,) form, which lets the table merge sorted,
            # evenly spaced ones instead of searching for each.
            return table.t_of_s(x, normalized=normalized)
        x = expand_shared(x, curve)
        L = table.length.unsqueeze(-1)
        t = table.t_of_s(distances(x, L, normalized, wrap and curve.closed))
        return zero_length(t, x, L, normalized)


@dataclass(frozen=True)
class ODE(Method):
    """Solve ODEs: ``ds/dt = ‖P'(t)‖`` for lengths (and, inverted, to invert) or ``dt/ds =
    1/‖P'(t)‖`` per target (``grid="per_query"``).

    At its defaults an inversion promises a spacing error at most 1e-8·L (float64) and
    1e-5·L (float32): ``max |s(t(u)) - u·L|`` against the exact ``s(t)`` (in float32 on
    curves that rounding leaves whole: length at least 1/100 of the coordinates' size, speed
    at most 100·L).

    Gradients of an inversion come from the implicit-function theorem
    (``∂t/∂s = 1/‖P'(t)‖``, ``∂t/∂θ = -(∂s/∂θ)/‖P'(t)‖`` with ``s(t; θ)`` from the
    differentiable quadrature), attached after a solve that keeps no graph, on every
    backend: exact at joints and kinks, memory of one quadrature (``adjoint`` does not
    change them).

    Attributes:
        backend: ``"torcharc"``: a batched Dormand–Prince 5(4) in which every state element
            (a piece of a curve, or a target) has its own step size, error test and step
            budget, so a batch costs its hardest curve's step count, not the union of every
            curve's hard spots; lengths get the quadrature's gradient, no graph is kept.
            ``"torchdiffeq"``: one ``torchdiffeq.odeint`` call, one step size for the whole
            state, any torchdiffeq solver; length gradients through the solver (memory
            grows with steps and state) or its adjoint. ``None`` (default): ``"torchdiffeq"``
            if ``solver`` (other than ``"dopri5"``), ``solver_options`` or ``adjoint`` is
            given, else ``"torcharc"``.
        solver: ``"dopri5"`` (``"torcharc"``), or a torchdiffeq method name, default
            ``"dopri8"`` (float64) or ``"dopri5"`` (float32, whose state is carried in
            float64). torchdiffeq's adaptive solvers use the L∞ error norm and end each
            solve exactly on its last point.
        rtol: relative tolerance (default 1e-11 float64, 1e-7 float32).
        atol: absolute tolerance (default ``rtol / 100``).
        adjoint: ``"torchdiffeq"`` lengths: backpropagate with ``torchdiffeq.odeint_adjoint``
            (memory O(1) in the steps; use it for lengths of large batches with many
            queries, where plain backprop through the solver takes gigabytes).
        solver_options: extra torchdiffeq solver options (e.g. ``{"step_size": 1e-3}``).
        max_steps: step budget of each solve, rejected steps included (per state element
            for ``"torcharc"``, per call for ``"torchdiffeq"``); a solve that reaches it, or
            whose step size underflows, raises ``StepBudgetError`` (a ``RuntimeError``
            naming the curve and piece) instead of running on.
        grid: inversion only. ``"per_query"`` gives every target its own state, integrated
            from an end of its piece in a pseudo-time ``w ∈ [0, 1]`` with ``s ∝ w²`` (state
            size ``B·N``; never crosses a joint or cusp). ``"shared"``: with ``"torcharc"``,
            one solve of ``ds/dt`` per smooth piece, every target, shared ``(N,)`` or per
            curve, found on its dense output (state ``B·P``, whatever ``N``); with
            ``"torchdiffeq"`` two calls: every piece stacked in one solve, read at 16 spans
            per piece (steps landing on them), then each target solved from the slower end
            of its span. ``"auto"``: ``"shared"`` with ``"torcharc"``; with
            ``"torchdiffeq"`` ``"shared"`` for more than 64 targets, else ``"per_query"``.
        speed_floor: inversion only, where ``dt/ds`` is solved (``grid="per_query"`` and
            the torchdiffeq backend): ``dt/ds = 1 / max(‖P'‖, speed_floor · v̄)`` with
            ``v̄`` the piece's mean speed, which keeps the right-hand side finite at cusps
            and zero-length pieces; on the torcharc backend the floor is at least
            ``res/width`` (the curve's resolution over the piece's width: speeds below it
            are rounding noise).
    """

    name: ClassVar[str] = "ode"
    solver: str | None = None
    rtol: float | None = None
    atol: float | None = None
    adjoint: bool = False
    solver_options: dict = field(default_factory=dict)
    grid: str = "auto"
    speed_floor: float = 1e-8
    backend: str | None = None
    max_steps: int = MAX_STEPS

    def _validate(self) -> None:
        if self.solver is not None:
            check_choice("solver", self.solver, ADAPTIVE + FIXED_STEP_SOLVERS)
        _positive_number("rtol", self.rtol)
        _positive_number("atol", self.atol)
        if not isinstance(self.adjoint, bool):
            raise TypeError(f"adjoint must be a bool, got {type(self.adjoint).__name__}")
        if not isinstance(self.solver_options, dict):
            raise TypeError(f"solver_options must be a dict, got "
                            f"{type(self.solver_options).__name__}")
        check_choice("grid", self.grid, GRIDS)
        _positive_number("speed_floor", self.speed_floor, optional=False)
        if self.backend is not None:
            check_choice("backend", self.backend, BACKENDS)
        check_positive_int("max_steps", self.max_steps)
        self.ode_options()                  # checks that the options fit the backend

    def ode_options(self) -> ODEOptions:
        return ODEOptions(self.solver, self.rtol, self.atol, self.adjoint,
                          dict(self.solver_options), self.backend, self.max_steps)

    def arc_length(self, curve, t=None, *, table=None) -> Tensor:
        self.table_for(curve, table)
        inversion_only = [f.name for f in dataclasses.fields(self) if f.name in
                          ("grid", "speed_floor") and getattr(self, f.name) != f.default]
        if inversion_only:
            raise ValueError(f"option(s) {inversion_only} apply to inversion only, not to "
                             f"arc_length")
        if is_ragged(curve):
            return _per_bucket_length(self, curve, t)
        return ode_arc_length(curve, piece_edges(curve), t, self.ode_options())

    def total_length(self, curve, table=None) -> Tensor:
        # Lengths that size or drive an ODE inversion (point counts, profiles) come from the
        # quadrature, exact to rounding and differentiable; the solves measure their own.
        return Quadrature().arc_length(curve)

    def invert(self, curve, x, *, shared, normalized, wrap, table=None) -> Tensor:
        self.table_for(curve, table)
        if is_ragged(curve):
            return _per_bucket_inversion(self, curve, x, shared, normalized, wrap, None)
        return ode_invert(curve, x, shared, normalized, wrap, self)


@dataclass(frozen=True)
class Newton(Method):
    """Safeguarded Newton on ``s(t) - s* = 0`` from the table's estimate (Eberly's hybrid).

    ``s(t)`` comes from the adaptive quadrature behind the table (the lengths of the
    intervals before ``t`` plus an 8-point Gauss–Legendre integral inside its own, exact to
    rounding); a step that leaves the bracket, or meets zero speed, becomes a bisection step.
    Each query iterates until it converges and is then frozen; the batch iterates while any
    query has not (on the columns of those that have not). A query has converged when its
    residual ``|s(t) - s*|`` is within ``tol·L``, when the Newton step just taken is
    predicted (from ``½|d‖P'‖/dt|·Δt²``) to have brought it within ``tol·L / 16``, or when
    its step or bracket is down to a few units in the last place. From the default table's
    start that is 2 iterations for almost every query in float64.

    Attributes:
        tol: relative residual ``|s(t) - s*| / L`` to reach (default ``1e-15`` float64,
            about rounding level, ``1e-7`` float32).
        max_iterations: bound on the batched iterations; a query still unconverged after it
            keeps its last iterate, which lies inside its bracket (each step keeps or shrinks
            it; bisection halves it).
        table: the [`Table`][torcharc.methods.Table] that gives the start and the bracket
            (a dict of its fields is accepted).
    """

    name: ClassVar[str] = "newton"
    uses_table: ClassVar[bool] = True
    tol: float | None = None
    max_iterations: int = 50
    table: Table = field(default_factory=lambda: Table(size=None, tol=1e-6))

    def __post_init__(self) -> None:
        if isinstance(self.table, dict):
            object.__setattr__(self, "table", Table(**self.table))
        super().__post_init__()

    def _validate(self) -> None:
        _positive_number("tol", self.tol)
        check_positive_int("max_iterations", self.max_iterations)
        if not isinstance(self.table, Table):
            raise TypeError(f"table must be a methods.Table or a dict of its fields, got "
                            f"{type(self.table).__name__}")

    def table_for(self, curve, table=None) -> ArcLengthTable | RaggedArcLengthTable:
        return self.table.build(curve) if table is None else check_table(table, curve)

    def invert(self, curve, x, *, shared, normalized, wrap, table=None) -> Tensor:
        table = self.table_for(curve, table)
        if is_ragged(curve):
            return _per_bucket_inversion(self, curve, x, shared, normalized, wrap, table)
        x = expand_shared(x, curve)
        measure = newton_measure(curve, table)
        L = measure[0].length.sum(-1).unsqueeze(-1)
        t = newton_invert(curve, distances(x, L, normalized, wrap and curve.closed), table,
                          self.tol, self.max_iterations, measure)
        return zero_length(t, x, L, normalized)


NAMES: dict[str, type[Method]] = {"quadrature": Quadrature, "table": Table, "ode": ODE,
                                  "newton": Newton}
"""The registry: each method's short name and its config class."""

LENGTH_METHODS = ("quadrature", "ode", "table")
INVERSION_METHODS = ("table", "ode", "newton")


def resolve(method, allowed: tuple[str, ...], options: dict, table=None) -> Method:
    """Turn ``method`` (a name or a config object) plus keyword ``options`` into a config.

    ``table`` is the caller's prebuilt table, if any: options that configure a table to
    build (``size=``, ``tol=``…) conflict with it.

    Raises:
        ValueError: an unknown name, a bad option value, table options next to ``table``.
        TypeError: a config of a method not in ``allowed``, or an unknown option.
    """
    if isinstance(method, str):
        if method not in allowed:
            raise ValueError(f"unknown method {method!r}; valid methods are {list(allowed)}")
        config = NAMES[method]()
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
            raise TypeError(f"unknown option(s) {unknown} for method {config.name!r}; valid "
                            f"options are {sorted(names)}")
        config = dataclasses.replace(config, **options)
        if table is not None and config.uses_table:
            # A Table's fields configure the table; a Newton's table=.
            table_fields = ({f.name for f in dataclasses.fields(Table)}
                            if isinstance(config, Table) else {"table"})
            conflicting = sorted(set(options) & table_fields)
            if conflicting:
                raise ValueError(f"option(s) {conflicting} configure a table to build, but a "
                                 f"prebuilt table= was given; drop one of them")
    return config
