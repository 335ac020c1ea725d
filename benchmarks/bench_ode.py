"""The ODE inversion against its targets, each printed beside its measurement in one run.

1. **One curve**: each of the twelve reference curves of ``benchmarks/peers.py``, 1001
   normalised targets, default tolerances, a fresh curve object per call: the default ODE
   inversion's time as a multiple of the default table's (build included) in the same
   run. Target: at most 10x on every curve.
2. **Many curves**: B random cubic 3-D Beziers (``torch.randn(B, 4, 3)``, seed 3, float64),
   1001 normalised targets shared ``(N,)`` or per curve ``(B, N)`` (each curve's shifted by
   its own offset, modulo 1), no gradients: the ODE (both layouts of the default
   ``"torcharc"`` engine) beside the table. Target: at most 10x the table at B = 1024.
3. **torchdiffeq as an engine**: ``backend="torchdiffeq"`` against the default engine at
   the same tolerance (``rtol=1e-10``) on B = 128: target at most 20x. Beside them, when
   ``torchode`` is installed (it is not a dependency: ``pip install torchode``), a peer:
   a 20-line torchode formulation ``dt/du = L/‖P'(t)‖`` with a step size per curve
   (Dopri5, ``rtol=atol=1e-12``, ``L`` by ``arc_length``'s quadrature, its time included).

Times are the best of ``--repeat`` calls (``--clock cpu``: the process's CPU time, steadier
on a shared machine). Spacing errors ``max |s(t(u)) - u L| / L`` use ``s`` from the
adaptive Gauss–Legendre quadrature (another code path, checked against mpmath by the tests).

    python benchmarks/bench_ode.py --clock cpu --threads 1     # everything (a few minutes)
    python benchmarks/bench_ode.py --quick                      # B = 128 for section 2
    python benchmarks/bench_ode.py --smoke                      # tiny: the tests' check
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

import torcharc
from torcharc import methods

sys.path.insert(0, str(Path(__file__).resolve().parent))

N = 1001
ONE_CURVE_TARGET = 10.0          # x the default table, each reference curve
MANY_TARGET = 10.0               # x the default table, B = 1024
TORCHDIFFEQ_TARGET = 20.0        # x the default engine, B = 128, equal tolerance
EQUAL_RTOL = 1e-10
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
CONFIGS = {
    "ode (default)": methods.ODE(),
    "ode per_query": methods.ODE(grid="per_query"),
}
#: per_query keeps a state per target: above this many targets in all it is skipped.
PER_QUERY_MAX = 20_000


def _best(make, u: torch.Tensor, method, repeat: int, clock) -> tuple[float, torch.Tensor]:
    """Best time of ``invert(make(), u, normalized=True, method=method)`` and its result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        curve = make()
        start = clock()
        out = torcharc.invert(curve, u, normalized=True, method=method)
        best = min(best, clock() - start)
    return best, out


def _targets(B: int, per_curve: bool) -> torch.Tensor:
    u = torch.linspace(0, 1, N, dtype=torch.float64)
    if not per_curve:
        return u
    shift = torch.linspace(0, 0.5, B, dtype=torch.float64).unsqueeze(-1)
    return torch.remainder(u + shift, 1.0)


def _spacing(curve, t: torch.Tensor, u: torch.Tensor) -> float:
    L = torcharc.arc_length(curve, method="quadrature").unsqueeze(-1)
    s = torcharc.arc_length(curve, t, method="quadrature")
    return float(((s - u * L).abs() / L).max())


def _verdict(ratio: float, target: float) -> str:
    return "met" if ratio <= target else "MISSED"


def one_curve(names: list[str] | None, repeat: int, clock) -> list[dict]:
    import peers

    print(f"\n1. one curve, {N} targets: default ODE / default table (target <= "
          f"{ONE_CURVE_TARGET:g}x)")
    print(f"{'curve':<42} {'table ms':>9} {'ode ms':>9} {'x table':>8} {'target':>7} "
          f"{'spacing':>9}")
    rows = []
    u = torch.linspace(0, 1, N, dtype=torch.float64)
    for case in peers.cases():
        if names and not any(case.name.startswith(n) for n in names):
            continue
        with torch.no_grad():
            base, _ = _best(case.make, u, "table", repeat, clock)
            sec, t = _best(case.make, u, "ode", repeat, clock)
        ratio = sec / base
        row = {"curve": case.name, "table": base, "ode": sec, "ratio": ratio,
               "spacing": _spacing(case.make(), t, u)}
        rows.append(row)
        print(f"{case.name[:42]:<42} {base * 1e3:>9.1f} {sec * 1e3:>9.1f} {ratio:>8.2f} "
              f"{_verdict(ratio, ONE_CURVE_TARGET):>7} {row['spacing']:>9.1e}", flush=True)
    return rows


def _cubics(B: int):
    data = torch.randn(B, 4, 3, generator=torch.Generator().manual_seed(3),
                       dtype=torch.float64)
    return lambda: torcharc.Bezier(data)


def many_curves(sizes: list[int], repeat: int, clock) -> list[dict]:
    print(f"\n2. many curves, {N} targets each: ODE / default table (target <= "
          f"{MANY_TARGET:g}x at B = 1024)")
    print(f"{'B':>5} {'targets':>9} {'method':<16} {'time s':>8} {'x table':>8} "
          f"{'target':>7} {'spacing':>9}")
    rows = []
    for B in sizes:
        make = _cubics(B)
        for per_curve in (False, True):
            u = _targets(B, per_curve)
            kind = "per-curve" if per_curve else "shared"
            with torch.no_grad():
                base, t = _best(make, u, "table", repeat, clock)
                rows.append({"B": B, "targets": kind, "method": "table", "time": base,
                             "ratio": 1.0, "spacing": _spacing(make(), t, u)})
                _print_many(rows[-1], None)
                for name, config in CONFIGS.items():
                    if config.grid == "per_query" and B * N > PER_QUERY_MAX:
                        continue
                    sec, t = _best(make, u, config, repeat, clock)
                    rows.append({"B": B, "targets": kind, "method": name, "time": sec,
                                 "ratio": sec / base, "spacing": _spacing(make(), t, u)})
                    _print_many(rows[-1], MANY_TARGET if B == 1024 and name == "ode (default)"
                                else None)
    return rows


def _print_many(row: dict, target: float | None) -> None:
    verdict = _verdict(row["ratio"], target) if target else ""
    print(f"{row['B']:>5} {row['targets']:>9} {row['method']:<16} {row['time']:>8.3f} "
          f"{row['ratio']:>8.2f} {verdict:>7} {row['spacing']:>9.1e}", flush=True)


def engines(B: int, repeat: int, clock) -> list[dict]:
    print(f"\n3. engines at equal tolerance (rtol={EQUAL_RTOL:g}), B = {B}, {N} shared "
          f"targets: x the default engine (target <= {TORCHDIFFEQ_TARGET:g}x)")
    print(f"{'engine':<28} {'time s':>8} {'x default':>9} {'target':>7} {'spacing':>9}")
    make = _cubics(B)
    u = _targets(B, False)
    rows = []
    configs = {"torcharc (default)": methods.ODE(rtol=EQUAL_RTOL),
               "torchdiffeq dopri8": methods.ODE(backend="torchdiffeq", rtol=EQUAL_RTOL),
               "torchdiffeq dopri5": methods.ODE(backend="torchdiffeq", solver="dopri5",
                                                 rtol=EQUAL_RTOL)}
    base = None
    for name, config in configs.items():
        with torch.no_grad():
            sec, t = _best(make, u, config, repeat, clock)
        base = sec if base is None else base
        ratio = sec / base
        rows.append({"engine": name, "time": sec, "ratio": ratio,
                     "spacing": _spacing(make(), t, u)})
        verdict = _verdict(ratio, TORCHDIFFEQ_TARGET) if name != "torcharc (default)" else ""
        print(f"{name:<28} {sec:>8.3f} {ratio:>9.2f} {verdict:>7} {rows[-1]['spacing']:>9.1e}",
              flush=True)
    peer = torchode_peer(B, repeat, clock, rows[0]["time"])
    if peer is not None:
        rows.append(peer)
    return rows


TORCHODE_RTOL = 1e-12


def torchode_invert(curve, u: torch.Tensor) -> torch.Tensor:
    """``t(u)`` of a batch ``(B,)`` by torchode: ``dt/du = L / ‖P'(t)‖`` from ``t(0) = 0``,
    read at the shared targets ``u`` ``(N,)``; every curve has its own step size."""
    import torchode as to

    L = torcharc.arc_length(curve)                                   # (B,)

    def rate(tau, t):                                                # (B,), (B, 1)
        v = curve.velocity(t).norm(dim=-1)                           # (B, 1)
        return L.unsqueeze(-1) / v.clamp_min(torch.finfo(v.dtype).tiny)

    term = to.ODETerm(rate)
    method = to.Dopri5(term=term)
    control = to.IntegralController(atol=TORCHODE_RTOL, rtol=TORCHODE_RTOL, term=term)
    solver = to.AutoDiffAdjoint(method, control, max_steps=100_000)
    B = curve.batch_shape[0]
    problem = to.InitialValueProblem(y0=torch.zeros(B, 1, dtype=u.dtype),
                                     t_eval=u.expand(B, -1).contiguous())
    sol = solver.solve(problem)
    return sol.ys[..., 0].clamp(0.0, 1.0)                            # (B, N)


def torchode_peer(B: int, repeat: int, clock, base: float | None) -> dict | None:
    """The torchode formulation on the B random cubics, or ``None`` (with a note) when
    torchode is not installed."""
    try:
        import torchode  # noqa: F401
    except ImportError:
        print("torchode (peer)               skipped: torchode is not installed "
              "(pip install torchode)")
        return None
    make = _cubics(B)
    u = _targets(B, False)
    best, t = float("inf"), None
    for _ in range(repeat):
        curve = make()
        start = clock()
        with torch.no_grad():
            t = torchode_invert(curve, u)
        best = min(best, clock() - start)
    row = {"engine": "torchode dopri5 (peer)", "time": best,
           "ratio": best / base if base else float("nan"), "spacing": _spacing(make(), t, u)}
    print(f"{row['engine']:<28} {best:>8.3f} {row['ratio']:>9.2f} {'':>7} "
          f"{row['spacing']:>9.1e}   (dt/du, rtol {TORCHODE_RTOL:g}, a step size per curve)",
          flush=True)
    return row


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", help="batch sizes of section 2")
    parser.add_argument("--curves", nargs="*", help="reference curves of section 1 (prefixes)")
    parser.add_argument("--engines-batch", type=int, default=128, help="B of section 3")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="torch intra-op threads")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
    parser.add_argument("--quick", action="store_true", help="B = 128 for section 2")
    parser.add_argument("--smoke", action="store_true", help="tiny (the tests' check)")
    args = parser.parse_args(argv)
    if args.smoke:
        args.sizes, args.curves = args.sizes or [2], args.curves or ["cubic", "cusp"]
        args.engines_batch, args.repeat = 2, 1
    if args.threads:
        torch.set_num_threads(args.threads)
    sizes = args.sizes or ([128] if args.quick else [16, 128, 1024])
    clock = CLOCKS[args.clock]
    print(f"clock: {args.clock}; threads: {torch.get_num_threads()}")
    warm = _cubics(2)                   # first calls pay one-time set-up: not measured
    for method in ("table", "ode", methods.ODE(backend="torchdiffeq")):
        with torch.no_grad():
            torcharc.invert(warm(), _targets(2, False), normalized=True, method=method)
    return {"one_curve": one_curve(args.curves, args.repeat, clock),
            "many": many_curves(sizes, args.repeat, clock),
            "engines": engines(args.engines_batch, args.repeat, clock)}


if __name__ == "__main__":
    main()
