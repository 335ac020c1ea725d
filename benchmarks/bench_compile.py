"""torch.compile against eager for the table path: build, lookup, evaluation, and all three.

For a batch of B cubic Bezier splines (4 segments, 3D) it times, per stage, eager mode and
the same function under ``torch.compile`` (inductor; C++ on CPU, Triton on CUDA), after a
warm-up call whose duration is reported as the compile time. Every stage's compiled result
is checked against eager (max absolute difference). Stages:

- ``build``: ``ArcLengthTable(curve, size=K)`` from raw control points (``s_k``, ``L``);
- ``lookup``: ``table.t_of_s(u, normalized=True)`` for N fractions per curve;
- ``evaluate``: ``curve(t)`` at those N parameters;
- ``path``: the three together, as in a training step.

    python benchmarks/bench_compile.py                  # B in {16, 256}, N = 1024
    python benchmarks/bench_compile.py --quick          # B = 16, N = 256
    python benchmarks/bench_compile.py --batch 1024 --points 4096 --device cuda
    python benchmarks/bench_compile.py --smoke          # tiny, backend "eager": the tests' check

A cold inductor cache makes the first compile slow (tens of seconds on a small CPU); the
timings themselves do not include it.
"""

from __future__ import annotations

import argparse
import time

import torch

import torcharc

SEGMENTS = 4


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _best(fn, repeat: int, device: torch.device) -> float:
    best = float("inf")
    for _ in range(repeat):
        _sync(device)
        start = time.perf_counter()
        fn()
        _sync(device)
        best = min(best, time.perf_counter() - start)
    return best


def _max_diff(a, b) -> float:
    if isinstance(a, torch.Tensor):
        return float((a - b).abs().max())
    return max(_max_diff(x, y) for x, y in zip(a, b, strict=True))


def stages(size: int):
    """The four functions, each of plain tensors (so the compiled graphs see only tensors)."""

    def build(control):
        table = torcharc.ArcLengthTable(torcharc.BezierSpline(control), size=size)
        return table.s, table.length

    def make_lookup(table):
        def lookup(u):
            return table.t_of_s(u, normalized=True)
        return lookup

    def make_evaluate(curve):
        def evaluate(t):
            return curve(t)
        return evaluate

    def path(control, u):
        curve = torcharc.BezierSpline(control)
        table = torcharc.ArcLengthTable(curve, size=size)
        return curve(table.t_of_s(u, normalized=True))

    return build, make_lookup, make_evaluate, path


def run(batch: int, points: int, size: int, dtype, device, repeat: int,
        backend: str = "inductor") -> list[dict]:
    torch.manual_seed(0)
    control = torch.randn(batch, 3 * SEGMENTS + 1, 3, dtype=dtype, device=device)
    u = torch.rand(batch, points, dtype=dtype, device=device).sort(-1).values
    build, make_lookup, make_evaluate, path = stages(size)
    curve = torcharc.BezierSpline(control)
    table = torcharc.ArcLengthTable(curve, size=size)
    t = table.t_of_s(u, normalized=True)
    cases = [("build", build, (control,)), ("lookup", make_lookup(table), (u,)),
             ("evaluate", make_evaluate(curve), (t,)), ("path", path, (control, u))]
    rows = []
    with torch.no_grad():
        for name, fn, args in cases:
            compiled = torch.compile(fn, backend=backend)
            _sync(device)
            start = time.perf_counter()
            got = compiled(*args)
            _sync(device)
            compile_s = time.perf_counter() - start
            want = fn(*args)
            eager = _best(lambda fn=fn, args=args: fn(*args), repeat, device)
            fast = _best(lambda c=compiled, args=args: c(*args), repeat, device)
            rows.append({"stage": name, "B": batch, "N": points, "eager_ms": 1e3 * eager,
                         "compiled_ms": 1e3 * fast, "ratio": eager / fast,
                         "compile_s": compile_s, "diff": _max_diff(got, want)})
    return rows


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, nargs="+", default=[16, 256])
    p.add_argument("--points", type=int, default=1024, help="lookups per curve (N)")
    p.add_argument("--size", type=int, default=64, help="table intervals per curve (K)")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--repeat", type=int, default=20)
    p.add_argument("--threads", type=int, default=0, help="torch.set_num_threads (0: default)")
    p.add_argument("--quick", action="store_true", help="B = 16, N = 256, 5 repeats")
    p.add_argument("--backend", default="inductor", help="torch.compile backend")
    p.add_argument("--smoke", action="store_true",
                   help="B = 2, N = 16, 1 repeat, backend 'eager' (the tests' check)")
    args = p.parse_args(argv)
    if args.quick:
        args.batch, args.points, args.repeat = [16], 256, 5
    if args.smoke:
        args.batch, args.points, args.repeat, args.backend = [2], 16, 1, "eager"
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    dtype = getattr(torch, args.dtype)
    rows = []
    for batch in args.batch:
        rows += run(batch, args.points, args.size, dtype, device, args.repeat, args.backend)
    print(f"torch {torch.__version__}, {device}, {args.dtype}, table size K = {args.size}, "
          f"{torch.get_num_threads()} CPU threads; best of {args.repeat}")
    head = (f"{'stage':<9}{'B':>6}{'N':>7}{'eager ms':>11}{'compiled ms':>13}"
            f"{'eager/compiled':>16}{'compile s':>11}{'max |diff|':>12}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['stage']:<9}{r['B']:>6}{r['N']:>7}{r['eager_ms']:>11.3f}"
              f"{r['compiled_ms']:>13.3f}{r['ratio']:>16.2f}{r['compile_s']:>11.1f}"
              f"{r['diff']:>12.1e}")
    return rows


if __name__ == "__main__":
    main()
