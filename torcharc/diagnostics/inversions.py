"""Per-curve comparison of inversion methods, for studies of ODE against table inversion."""

from __future__ import annotations

import time

import torch

from .._ode_pieces import ode_segment_solution, rounding
from .._validation import check_positive_int
from ..arclength.pieces import piece_edges
from ..arclength.quadrature import adaptive_intervals
from ..entry import invert
from ..methods import ODE, Table, resolve

Tensor = torch.Tensor

INVERSION_METHODS = ("table", "ode", "newton")


def _exact_s(curve, t: Tensor) -> tuple[Tensor, Tensor]:
    """``s(t)`` and ``L`` by adaptive quadrature at rounding-level tolerance (the reference)."""
    iv = adaptive_intervals(curve, piece_edges(curve))
    return iv.s_at(curve, t), iv.length.sum(-1)


def ode_steps(curve, config: ODE | None = None) -> dict:
    """The default (``"torcharc"``, shared) ODE inversion's solve of the curve's pieces: its
    accepted step sizes in ``t`` and its counters.

    Returns:
        dict with ``"lo"``, ``"hi"`` (``(*batch, P, I)``: each step's span in ``t``, empty
            for a rejected one), ``"accepted"``, ``"rejected"`` and ``"speed_evaluations"``
            (``(*batch,)``: over the curve's pieces; every step attempt evaluates the speed at
            five stage times of each piece, plus one at the start).
    """
    config = ODE() if config is None else config
    edges = piece_edges(curve)
    lo, width = edges[..., :-1], edges.diff(dim=-1)
    with torch.no_grad():
        sol, _ = ode_segment_solution(curve, lo, width, config.ode_options(),
                                      rounded=rounding(curve, edges), dense=True)
    taken = sol.hi > sol.lo
    accepted = taken.sum(-1)
    iterations = sol.lo.shape[-1]
    return {"lo": lo.unsqueeze(-1) + sol.lo.to(lo.dtype) * width.unsqueeze(-1),
            "hi": lo.unsqueeze(-1) + sol.hi.to(lo.dtype) * width.unsqueeze(-1),
            "accepted": accepted.sum(-1), "rejected": (sol.steps - accepted).sum(-1),
            "speed_evaluations": torch.full_like(accepted.sum(-1), (1 + 5 * iterations)
                                                 * lo.shape[-1])}


def _cost(curve, config) -> dict[str, Tensor]:
    """Cost counters of a resolved config on ``curve``, per curve ``(*batch,)``."""
    batch = curve.batch_shape
    if isinstance(config, Table):
        size = config.build(curve).size
        return {"table_intervals": torch.full(batch, size, dtype=torch.int64)}
    if isinstance(config, ODE) and config.ode_options().resolved_backend == "torcharc" \
            and config.grid in ("auto", "shared"):
        steps = ode_steps(curve, config)
        return {k: steps[k] for k in ("accepted", "rejected", "speed_evaluations")}
    return {}


@torch.no_grad()
def compare_inversions(curve, n: int = 1001, methods=("table", "ode"), **options) -> dict:
    """How far inversion methods diverge from each other and from the exact ``s(t)``, per
    curve, what each costs and how long it takes.

    Every method inverts the same ``n`` uniform fractions ``u``; the reference ``s(t)`` is
    adaptive quadrature at rounding-level tolerance.

    Args:
        curve: a [`Curve`][torcharc.Curve].
        n: number of targets ``u = k/(n-1)``.
        methods: names (or config objects) to compare; per-method options may be passed as
            ``options[name] = {...}``.

    Returns:
        dict with, per method name: ``"t"`` (``(*batch, n)``), ``"error"`` (the error along
            the curve ``(s(t(u)) - u·L) / L``, ``(*batch, n)``), ``"spacing_error"`` (its
            largest magnitude per curve, ``(*batch,)``), ``"time"`` (wall seconds of the
            inversion, a float) and ``"cost"`` (counters per curve ``(*batch,)``: the table's
            ``"table_intervals"``; the default ODE's steps ``"accepted"`` and ``"rejected"`` and
            its ``"speed_evaluations"``; none for other methods); ``"u"`` (``(n,)``); and
            ``"divergence"`` ((a, b) -> ``max |t_a - t_b|`` per curve, ``(*batch,)``).

    Shape:
        ``t``, ``error``: ``(*batch, n)``; ``spacing_error``, ``divergence`` and the
        counters: ``(*batch,)``.
    """
    n = check_positive_int("n", n, minimum=2)
    u = torch.linspace(0.0, 1.0, n, dtype=curve.dtype, device=curve.device)
    ts, times, costs = {}, {}, {}
    for m in methods:
        name = m if isinstance(m, str) else type(m).__name__.lower()
        config = resolve(m, INVERSION_METHODS, dict(options.get(name, {})))
        start = time.perf_counter()
        ts[name] = invert(curve, u, method=config, normalized=True)
        times[name] = time.perf_counter() - start
        costs[name] = _cost(curve, config)
    errors, worst = {}, {}
    for name, t in ts.items():
        s, L = _exact_s(curve, t)
        scale = torch.where(L > 0, L, torch.ones_like(L)).unsqueeze(-1)
        errors[name] = (s - u * L.unsqueeze(-1)) / scale
        worst[name] = errors[name].abs().amax(-1)
    names = list(ts)
    divergence = {(a, b): (ts[a] - ts[b]).abs().amax(-1)
                  for i, a in enumerate(names) for b in names[i + 1:]}
    return {"t": ts, "u": u, "error": errors, "spacing_error": worst, "time": times,
            "cost": costs, "divergence": divergence}
