"""Speed, accuracy and memory of arc-length inversion, per method, on batches of cubics.

For B random cubic 3D Bezier curves and N constant-speed targets ``u = k/(N-1)`` it measures,
per method: wall time, points per second, length error, spacing error
``max |s(t(s*)) - s*| / L``, ripple ``max |Δs_i / (L/(N-1)) - 1|``, and peak resident memory
(each configuration runs in a fresh process, so ``ru_maxrss`` is its own). The baseline is
plain evaluation of the same curves at ``N`` uniform ``t``, measured in the same process;
the ratio column is the cost of not lurching.

    python benchmarks/bench_arclength.py                 # B in {1, 64, 1024}, N in {1001, 100000}
    python benchmarks/bench_arclength.py --quick         # B in {1, 1024}, N = 1001
    python benchmarks/bench_arclength.py --dtype float32
    python benchmarks/bench_arclength.py --smoke         # B = 2, N = 51: the tests' check

Reference ``s(t)`` comes from adaptive Gauss–Legendre at tolerance 1e-14 (float64), whose
own accuracy the test suite checks against mpmath.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

METHODS = ("table", "table-linear-chord", "newton", "ode", "ode-per-query")
# Work above which a method is skipped (points × relative cost); keeps the full run in minutes.
BUDGET = {"table": 2e8, "table-linear-chord": 2e8, "newton": 2e7, "ode": 2e7,
          "ode-per-query": 1e5}


def _timeit(fn, repeat: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run_one(method: str, B: int, N: int, dtype_name: str, threads: int) -> dict:
    import torch

    if threads:
        torch.set_num_threads(threads)

    import torcharc
    from torcharc.diagnostics.inversions import _exact_s

    torch.manual_seed(0)
    dtype = getattr(torch, dtype_name)
    curve = torcharc.Bezier(torch.randn(B, 4, 3, dtype=dtype))
    u = torch.linspace(0, 1, N, dtype=dtype)
    repeat = 5 if B * N <= 2e6 else 2

    with torch.no_grad():
        plain = _timeit(lambda: curve(u), repeat)
        if method.startswith("table"):
            kwargs = ({"mode": "chord", "interpolation": "linear"}
                      if method == "table-linear-chord" else {})
            build = _timeit(lambda: torcharc.ArcLengthTable(curve, **kwargs), 1)
            table = torcharc.ArcLengthTable(curve, **kwargs)
            def run():
                return torcharc.sample_constant_speed(curve, N, table=table)
        elif method == "newton":
            table = torcharc.ArcLengthTable(curve, tol=1e-6)
            build = _timeit(lambda: torcharc.ArcLengthTable(curve, tol=1e-6), 1)
            def run():
                return torcharc.sample_constant_speed(curve, N, method="newton", table=table)
        else:
            build = 0.0
            grid = "shared" if method == "ode" else "per_query"
            def run():
                return torcharc.sample_constant_speed(curve, N, method="ode", grid=grid)
        base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        elapsed = _timeit(run, repeat)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base_rss
        _, t = run()
        # Errors, measured on at most 64 curves (the reference is costly).
        sub = torcharc.Bezier(curve.control_points[:64].double())
        s_ref, L_ref = _exact_s(sub, t[:64].double())
        uu = u.double()
        spacing = ((s_ref - uu * L_ref[:, None]).abs() / L_ref[:, None]).max().item()
        ds = s_ref.diff(dim=-1) / (L_ref[:, None] / (N - 1))
        ripple = (ds - 1).abs().max().item()
        L_method = (table.length[:64].double() if method.startswith("table") or
                    method == "newton" else torcharc.arc_length(sub, method="ode"))
        length_err = ((L_method - L_ref).abs() / L_ref).max().item()
    return {"method": method, "B": B, "N": N, "time_ms": elapsed * 1e3,
            "plain_ms": plain * 1e3, "build_ms": build * 1e3,
            "mpts_per_s": B * N / elapsed / 1e6, "ratio": elapsed / plain,
            "length_err": length_err, "spacing_err": spacing, "ripple": ripple,
            "peak_mb": peak / 1024}


def single_curve_latency(dtype_name: str, threads: int) -> dict:
    """One curve, 1001 points, table build included (the interactive case)."""
    import torch

    if threads:
        torch.set_num_threads(threads)

    import torcharc

    dtype = getattr(torch, dtype_name)
    torch.manual_seed(1)
    curve = torcharc.Bezier(torch.randn(4, 3, dtype=dtype))
    with torch.no_grad():
        out = {}
        for label, kwargs in (("default table", {}), ("table size=64", {"size": 64})):
            t = _timeit(lambda kw=kwargs: torcharc.sample_constant_speed(curve, 1001, **kw), 20)
            out[label] = t * 1e3
    return out


#: The near-cusp cubic of issue 16, target 4: alone it needs a deep geometric grading.
NEAR_CUSP = [[0.0, 0.0, 0.0], [1.0, 1e-3, 0.0], [-1.0, 1e-3, 0.0], [0.0, 1e-6, 0.0]]


def near_cusp_in_batch(B: int, points: int, threads: int, repeat: int = 5) -> dict:
    """``B`` random cubics (3-D, N(0, 1) control points) against the same batch with its last
    curve replaced by the near-cusp cubic: CPU time of ``sample_constant_speed(curve,
    points)`` (default table, median of ``repeat`` calls of each, taking turns), the table
    widths, and whether every
    curve's knots in the batch are its knots alone (the cost follows each curve's needs)."""
    import torch

    import torcharc

    if threads:
        torch.set_num_threads(threads)
    g = torch.Generator().manual_seed(0)
    easy = torch.randn(B, 4, 3, generator=g, dtype=torch.float64)
    hard = torch.cat([easy[:-1], torch.tensor(NEAR_CUSP, dtype=torch.float64)[None]])

    def call(control) -> float:
        start = time.process_time()
        torcharc.sample_constant_speed(torcharc.Bezier(control), points)
        return time.process_time() - start

    with torch.no_grad():
        call(easy[:8])                                       # warm-up
        # The two batches take turns, call by call: a drift of the machine's speed meets
        # both alike.
        runs = [(call(easy), call(hard)) for _ in range(repeat)]
        easy_s, hard_s = (sorted(r)[repeat // 2] for r in zip(*runs, strict=True))
        tables = [torcharc.ArcLengthTable(torcharc.Bezier(c)) for c in (easy, hard)]
        own = all(torch.equal(torch.unique_consecutive(tables[1].t[b]),
                              torch.unique_consecutive(
                                  torcharc.ArcLengthTable(torcharc.Bezier(hard[b])).t))
                  for b in range(0, B, max(1, B // 32)))
    return {"easy": easy_s, "hard": hard_s, "widths": [t.size for t in tables], "own": own}


def long_spline(segments: int, points: int, threads: int) -> dict:
    """One long cubic spline (control points a random walk), ``points`` constant-speed
    points, default table, CPU time of the call (table built inside), its spacing error
    against a composite 16-point Gauss–Legendre reference on the spline's smooth pieces
    (`_smooth_pieces`, graded towards their ends, `_composite_s`), the reference's own
    error (its difference from a coarser one), and the warnings the call gave."""
    import warnings

    import torch

    import torcharc
    if threads:
        torch.set_num_threads(threads)
    g = torch.Generator().manual_seed(0)
    ctrl = torch.randn(3 * segments + 1, 2, generator=g, dtype=torch.float64).cumsum(0)
    curve = torcharc.BezierSpline(ctrl, degree=3)
    # The first call is timed on its own (it also pays the process's first allocations of
    # this size); the figure is the median of three calls after it.
    runs = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(4):
            start = time.process_time()
            t = torcharc.sample_constant_speed(curve, points).t
            runs.append(time.process_time() - start)
    first, seconds = runs[0], sorted(runs[1:])[1]
    with torch.no_grad():
        edges = torch.as_tensor(_smooth_pieces(ctrl.numpy()))
        u = torch.linspace(0, 1, points, dtype=torch.float64)
        coarse, _ = _composite_s(curve, edges, t, 16, 24)
        s, L = _composite_s(curve, edges, t, 32, 40)
        spacing = float(((s - u * L).abs() / L).max())
        reference = float((coarse - s).abs().max() / L)
    return {"seconds": seconds, "first": first, "spacing": spacing, "reference": reference,
            "warnings": len(caught) // len(runs)}


def _smooth_pieces(ctrl):
    """Edges ``(P + 1,)`` of a cubic spline's smooth pieces, found with numpy alone: the
    joints, and in each segment the real roots in ``(0, 1)`` of ``P'·P''`` (a cubic in the
    segment's parameter: the speed's minima and maxima, where a near-cusp puts a near-kink
    that no polynomial rule integrates to rounding across)."""
    import numpy as np

    m = (ctrl.shape[0] - 1) // 3
    seg = np.stack([ctrl[0:-1:3], ctrl[1::3], ctrl[2::3], ctrl[3::3]], 1)   # (m, 4, D)
    d0, d1, d2 = seg[:, 1] - seg[:, 0], seg[:, 2] - seg[:, 1], seg[:, 3] - seg[:, 2]
    c0, c1, c2 = d0, 2 * (d1 - d0), d0 - 2 * d1 + d2          # P'/3 = c0 + c1 u + c2 u²
    dot = lambda x, y: (x * y).sum(-1)                        # noqa: E731
    # (P'/3)·(P''/3) = c0·c1 + (2 c0·c2 + c1·c1) u + 3 c1·c2 u² + 2 c2·c2 u³
    coef = np.stack([dot(c0, c1), 2 * dot(c0, c2) + dot(c1, c1), 3 * dot(c1, c2),
                     2 * dot(c2, c2)], -1)
    lead = coef[:, 3]
    cubic = np.abs(lead) > 1e-12 * np.abs(coef).max(-1).clip(1e-300)
    comp = np.zeros((m, 3, 3))
    comp[:, 1, 0] = comp[:, 2, 1] = 1.0
    safe = np.where(cubic, lead, 1.0)
    comp[:, :, 2] = -coef[:, :3] / safe[:, None]
    roots = np.linalg.eigvals(comp)
    real = cubic[:, None] & (np.abs(roots.imag) < 1e-9) & (roots.real > 1e-9) & (
        roots.real < 1 - 1e-9)
    rows, cols = np.nonzero(real)
    inner = (rows + roots.real[rows, cols]) / m
    return np.unique(np.concatenate([np.arange(m + 1) / m, inner]))


def _composite_s(curve, edges, t, parts: int, halvings: int):
    """``s(t)`` and ``L`` by a composite 16-point Gauss–Legendre rule on every smooth piece:
    ``parts`` equal parts, and parts of widths ``2^-k`` (``k = 1..halvings``) towards both
    ends, where a near-cusp's near-kink sits (the speed's complex zeros near the end, so
    equal parts converge slowly there); plus a 16-point integral from the start of the part
    holding ``t``."""
    import torch

    from torcharc.arclength.gauss import interval_lengths

    k = torch.arange(1, halvings + 1, dtype=torch.float64)
    frac = torch.unique(torch.cat([torch.arange(parts + 1, dtype=torch.float64) / parts,
                                   torch.exp2(-k), 1 - torch.exp2(-k)]))
    lo, hi = edges[:-1], edges[1:]
    grid = torch.cat([(lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * frac[:-1]).flatten(),
                      edges[-1:]])
    lengths = interval_lengths(curve, grid[:-1], grid[1:], 16)
    before = torch.cat([lengths.new_zeros(1), lengths.cumsum(0)])
    i = torch.searchsorted(grid[1:-1].contiguous(), t, right=True)
    return before[i] + interval_lengths(curve, grid[i], t, 16), before[-1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="B in {1, 1024}, N = 1001 only")
    parser.add_argument("--smoke", action="store_true", help="B = 2, N = 51 (the tests' check)")
    parser.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    parser.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS)
    parser.add_argument("--threads", type=int, default=0,
                        help="torch intra-op threads (0: torch's default)")
    parser.add_argument("--long", type=int, default=100_000, metavar="SEGMENTS",
                        help="segments of the long-spline row (0: skip it)")
    parser.add_argument("--one", nargs=3, metavar=("METHOD", "B", "N"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(args.one[0], int(args.one[1]), int(args.one[2]), args.dtype,
                                 args.threads)))
        return 0
    sizes_b = (1, 1024) if args.quick else (1, 64, 1024)
    sizes_n = (1001,) if args.quick else (1001, 100000)
    if args.smoke:
        sizes_b, sizes_n = (2,), (51,)
    header = (f"{'method':<19} {'B':>5} {'N':>7} {'time ms':>9} {'Mpts/s':>8} {'x plain':>8} "
              f"{'build ms':>9} {'len err':>9} {'spacing':>9} {'ripple':>9} {'peak MB':>8}")
    import torch

    threads = args.threads or torch.get_num_threads()
    print(f"dtype {args.dtype}; torch {torch.__version__}; {threads} thread(s); "
          f"baseline = curve(u) at N uniform t")
    print(header)
    print("-" * len(header))
    for method in args.methods:
        for B in sizes_b:
            for N in sizes_n:
                if B * N > BUDGET[method]:
                    print(f"{method:<19} {B:>5} {N:>7}   skipped (B·N over this method's budget)")
                    continue
                cmd = [sys.executable, __file__, "--dtype", args.dtype, "--threads",
                       str(args.threads), "--one", method, str(B), str(N)]
                res = subprocess.run(cmd, capture_output=True, text=True, check=False)
                if res.returncode != 0:
                    print(f"{method:<19} {B:>5} {N:>7}   failed: {res.stderr.strip()[-200:]}")
                    continue
                r = json.loads(res.stdout.strip().splitlines()[-1])
                print(f"{method:<19} {B:>5} {N:>7} {r['time_ms']:>9.2f} {r['mpts_per_s']:>8.2f} "
                      f"{r['ratio']:>8.2f} {r['build_ms']:>9.2f} {r['length_err']:>9.1e} "
                      f"{r['spacing_err']:>9.1e} {r['ripple']:>9.1e} {r['peak_mb']:>8.1f}",
                      flush=True)
    print()
    segments = 50 if args.smoke else args.long
    if segments:
        points = 101 if args.smoke else 10_001
        r = long_spline(segments, points, args.threads)
        ok = "✓" if r["seconds"] <= 2 and r["spacing"] <= 1e-10 and not r["warnings"] else "✗"
        print(f"long spline, {segments:,} cubic segments, {points:,} points, default table "
              f"(float64, cpu time, median of 3 calls after a first of {r['first']:.2f} s): "
              f"{r['seconds']:.2f} s, spacing {r['spacing']:.1e} (reference's own error "
              f"{r['reference']:.0e}), "
              f"{r['warnings']} warning(s) (target ≤ 2 s at spacing ≤ 1e-10, no warning {ok})")
    if not args.smoke:
        r = near_cusp_in_batch(1024, 1001, args.threads)
        ratio = r["hard"] / r["easy"]
        print(f"1024 random cubics, 1001 points, default table (float64, cpu time): "
              f"{1e3 * r['easy']:.0f} ms; with the near-cusp cubic as the last curve "
              f"{1e3 * r['hard']:.0f} ms (x{ratio:.2f}); table widths {r['widths'][0]} and "
              f"{r['widths'][1]} intervals; every curve's knots in the batch its own alone: "
              f"{'yes' if r['own'] else 'no'} (target: the cost of what each curve needs)")
    for label, ms in single_curve_latency(args.dtype, args.threads).items():
        print(f"one curve, 1001 constant-speed points, {label} built each call: {ms:.3f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
