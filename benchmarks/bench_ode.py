"""How the ODE inversion scales with the batch, against the table in the same run.

B random cubic 3-D Beziers (``torch.randn(B, 4, 3)``, seed 3, float64) and N = 1001
normalised targets, shared ``(N,)`` or per curve ``(B, N)`` (each curve's targets shifted by
its own offset, modulo 1). Per row: wall time (best of ``--repeat``), the ratio to
``invert(..., method="table")`` with its default table (build included) on the same targets in
the same process, and the spacing error ``max |s(t(u)) - u L| / L`` with ``s`` from the
adaptive Gauss–Legendre quadrature (another code path, checked against mpmath by the tests).

Rows: the ``"torcharc"`` backend (a step size per state element) with its two layouts, and
the ``"torchdiffeq"`` backend (one step size for the whole batch, which is why it is slow on
large batches: it is run only up to ``--torchdiffeq-max`` curves).

    python benchmarks/bench_ode.py                 # B = 16, 128
    python benchmarks/bench_ode.py --large         # adds B = 1024
    python benchmarks/bench_ode.py --threads 1     # one intra-op thread
    python benchmarks/bench_ode.py --smoke         # B = 2: the tests' check
"""

from __future__ import annotations

import argparse
import time

import torch

import torcharc
from torcharc import methods

N = 1001
CONFIGS = {
    "torcharc shared": methods.ODE(grid="shared"),
    "torcharc per_query": methods.ODE(grid="per_query"),
    "torchdiffeq": methods.ODE(backend="torchdiffeq"),
}
#: per_query keeps a state per target: above this many targets in all it is skipped.
PER_QUERY_MAX = 200_000


def _best(curve, u: torch.Tensor, method, repeat: int) -> tuple[float, torch.Tensor]:
    """Best wall time of ``invert(curve, u, normalized=True, method=method)`` and its result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        out = torcharc.invert(curve, u, normalized=True, method=method)
        best = min(best, time.perf_counter() - start)
    return best, out


def _targets(B: int, per_curve: bool) -> torch.Tensor:
    u = torch.linspace(0, 1, N, dtype=torch.float64)
    if not per_curve:
        return u
    shift = torch.linspace(0, 0.5, B, dtype=torch.float64).unsqueeze(-1)
    return torch.remainder(u + shift, 1.0)


def _spacing(curve, t: torch.Tensor, u: torch.Tensor) -> float:
    L = torcharc.arc_length(curve).unsqueeze(-1)
    s = torcharc.arc_length(curve, t, method="quadrature")
    return float(((s - u * L).abs() / L).max())


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--large", action="store_true", help="add B = 1024")
    parser.add_argument("--sizes", type=int, nargs="*", help="batch sizes (overrides)")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--threads", type=int, default=0, help="torch intra-op threads")
    parser.add_argument("--torchdiffeq-max", type=int, default=16,
                        help="largest batch for the torchdiffeq rows")
    parser.add_argument("--smoke", action="store_true", help="B = 2 (the tests' check)")
    args = parser.parse_args(argv)
    if args.smoke:
        args.sizes, args.torchdiffeq_max = args.sizes or [2], 2
    if args.threads:
        torch.set_num_threads(args.threads)
    sizes = args.sizes or ([16, 128, 1024] if args.large else [16, 128])
    rows = []
    print(f"{'B':>5} {'targets':>9} {'method':<20} {'time s':>8} {'x table':>8} "
          f"{'spacing':>9}")
    for B in sizes:
        curve = torcharc.Bezier(torch.randn(B, 4, 3, generator=torch.Generator().manual_seed(3),
                                            dtype=torch.float64))
        for per_curve in (False, True):
            u = _targets(B, per_curve)
            kind = "per-curve" if per_curve else "shared"
            with torch.no_grad():
                base, t = _best(curve, u, "table", args.repeat)
                rows.append({"B": B, "targets": kind, "method": "table", "time": base,
                             "ratio": 1.0, "spacing": _spacing(curve, t, u)})
                _print(rows[-1])
                for name, config in CONFIGS.items():
                    if name == "torchdiffeq" and B > args.torchdiffeq_max:
                        continue
                    if name == "torchdiffeq" and per_curve:
                        config = methods.ODE(backend="torchdiffeq", grid="per_query")
                    if config.grid == "per_query" and B * N > PER_QUERY_MAX:
                        continue
                    sec, t = _best(curve, u, config, args.repeat)
                    rows.append({"B": B, "targets": kind, "method": name, "time": sec,
                                 "ratio": sec / base, "spacing": _spacing(curve, t, u)})
                    _print(rows[-1])
    return rows


def _print(row: dict) -> None:
    print(f"{row['B']:>5} {row['targets']:>9} {row['method']:<20} {row['time']:>8.3f} "
          f"{row['ratio']:>8.2f} {row['spacing']:>9.1e}", flush=True)


if __name__ == "__main__":
    main()
