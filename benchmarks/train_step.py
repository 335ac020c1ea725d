"""One Adam step with constant-speed points against the same step at uniform t.

An MLP maps B fixed latent codes to the control points of B cubic 8-segment 2-D splines
(``BezierSpline(c, degree=3)``, ``c`` of shape ``(B, 25, 2)``); the loss is the mean squared
distance of N points per curve to fixed targets. One step is ``zero_grad``, forward,
``backward``, ``Adam.step``. The points are taken either at uniform ``t``
(``curve(torch.linspace(0, 1, N))``, the baseline) or at constant speed,
``torcharc.sample_constant_speed(curve, N, method=...)``, with the table rebuilt every step
(the control points change every step) by:

- ``Table(size=64)``: ``methods.Table(size=64)``, a fixed-size table;
- ``chord/linear 256``: ``methods.Table(mode="chord", interpolation="linear", size=256)``,
  the engines' table with 256 chords (the default table's target: no slower than it);
- ``default table``: ``method="table"`` (adaptive, to the default tolerance);
- ``Newton``: ``method="newton"``.

Every variant trains its own copy of one model; all run in one process on one thread
(``torch.set_num_threads(1)``), interleaved (each repeat runs every variant once, so drifts
of the machine hit them alike); a figure is the median over ``--repeat`` steps after
``--warmup`` steps, in wall time or, with ``--clock cpu``, the process's CPU time (the
steadier figure on a machine shared with other work). Printed per row (dtype, B, N):

- the uniform-t step in ms and each method's step as a multiple of it, beside the target
  (≤ 2× for float32 and ≤ 3× for float64, at B = 1024);
- for the two tables, the shares of the step (by manual timing of one instrumented step,
  median of ``--repeat``): building the table, lookup + evaluation of the points, backward,
  and the rest (MLP forward, loss, Adam);
- the accuracy of each method's points at the end of the run: the spacing error
  ``max_k |s(t_k) - u_k L| / L`` per curve (median and worst over the batch), with ``s`` and
  ``L`` from ``torcharc.arc_length(..., method="quadrature")`` in float64 (adaptive
  Gauss–Legendre at its rounding-level default), itself checked against an mpmath reference
  (``benchmarks/_reference.py``: 30 digits on each polynomial piece) on ``--check`` curves.

Then, for the ``Table(size=64)`` and default-table steps under ``torch.compile``: the graphs
and graph breaks that ``torch._dynamo.explain`` finds (target: one graph, no break) and the
recompiles over ``--compile-steps`` training steps (counted by a backend that only counts).

    python benchmarks/train_step.py                     # the five rows of the issue
    python benchmarks/train_step.py --quick             # 2 warm-up + 3 timed steps per variant
    python benchmarks/train_step.py --rows float32,1024,64 float64,1024,64
    python benchmarks/train_step.py --rows float64,1024,64 --profile "default table"
    python benchmarks/train_step.py --smoke             # tiny sizes: the test suite's check
    python benchmarks/train_step.py --quick --write-docs    # also update docs/performance.md
"""

from __future__ import annotations

import argparse
import copy
import logging
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import torch

import torcharc
from torcharc import methods

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _docs  # noqa: E402
import _reference  # noqa: E402

SEGMENTS = 8
CONTROL = 3 * SEGMENTS + 1                       # 25 control points per curve
LATENT = 16
HIDDEN = 128
ROWS = [("float32", 64, 64), ("float32", 1024, 64), ("float32", 1024, 1001),
        ("float64", 1024, 64), ("float64", 1024, 1001)]
SMOKE_ROWS = [("float32", 4, 16), ("float64", 4, 16)]
#: target step time as a multiple of the uniform-t step, at B = 1024
TARGET = {"float32": 2.0, "float64": 3.0}
TARGET_BATCH = 1024
VARIANTS = {
    "uniform t": None,
    "Table(size=64)": methods.Table(size=64),
    "chord/linear 256": methods.Table(mode="chord", interpolation="linear", size=256),
    "default table": methods.Table(),
    "Newton": methods.Newton(),
}
TABLES = ("Table(size=64)", "default table")
#: the clock of the timings (``--clock``): wall time, or this process's CPU time
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
_clock = CLOCKS["wall"]


# ---------------------------------------------------------------------------- the model
def make_problem(B: int, N: int, dtype: torch.dtype, seed: int = 0):
    """Latent codes, an MLP emitting ``(B, 25, 2)`` control points, and target points."""
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(B, LATENT, generator=g, dtype=dtype)
    torch.manual_seed(seed)
    mlp = torch.nn.Sequential(torch.nn.Linear(LATENT, HIDDEN), torch.nn.Tanh(),
                              torch.nn.Linear(HIDDEN, 2 * CONTROL)).to(dtype)
    goal = torch.randn(B, CONTROL, 2, generator=g, dtype=dtype).cumsum(-2) * 0.3
    u = torch.linspace(0, 1, N, dtype=dtype)
    with torch.no_grad():
        target = torcharc.BezierSpline(goal, degree=3)(u)                     # (B, N, 2)
    return z, mlp, target


def control_points(mlp, z: torch.Tensor) -> torch.Tensor:
    return mlp(z).view(z.shape[0], CONTROL, 2)


def points(curve, N: int, config) -> torch.Tensor:
    """``(B, N, 2)``: at uniform t (``config is None``) or at constant speed."""
    if config is None:
        return curve(torch.linspace(0, 1, N, dtype=curve.dtype))
    return torcharc.sample_constant_speed(curve, N, method=config).points


class Trainer:
    """One variant: its own copy of the model and its own Adam."""

    def __init__(self, z, mlp, target, config) -> None:
        self.z, self.target, self.config = z, target, config
        self.mlp = copy.deepcopy(mlp)
        self.opt = torch.optim.Adam(self.mlp.parameters(), lr=1e-3)

    def step(self) -> float:
        """One full training step; its wall time in seconds."""
        start = _clock()
        self.opt.zero_grad(set_to_none=True)
        curve = torcharc.BezierSpline(control_points(self.mlp, self.z), degree=3)
        pts = points(curve, self.target.shape[-2], self.config)
        loss = (pts - self.target).square().sum(-1).mean()
        loss.backward()
        self.opt.step()
        return _clock() - start

    def instrumented_step(self) -> dict[str, float]:
        """The same step, timed part by part (seconds)."""
        parts = {}
        start = _clock()
        self.opt.zero_grad(set_to_none=True)
        curve = torcharc.BezierSpline(control_points(self.mlp, self.z), degree=3)
        t0 = _clock()
        table = self.config.table_for(curve)
        t1 = _clock()
        u = torch.linspace(0, 1, self.target.shape[-2], dtype=curve.dtype)
        t = torcharc.invert(curve, u, normalized=True, method=self.config, table=table)
        pts = curve(t)
        t2 = _clock()
        loss = (pts - self.target).square().sum(-1).mean()
        t3 = _clock()
        loss.backward()
        t4 = _clock()
        self.opt.step()
        end = _clock()
        parts["build"] = t1 - t0
        parts["lookup"] = t2 - t1
        parts["backward"] = t4 - t3
        parts["rest"] = (t0 - start) + (t3 - t2) + (end - t4)
        parts["total"] = end - start
        return parts

    @torch.no_grad()
    def current(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Control points and this variant's ``t`` ``(B, N)`` for them, now."""
        c = control_points(self.mlp, self.z)
        curve = torcharc.BezierSpline(c, degree=3)
        N = self.target.shape[-2]
        return c, torcharc.sample_constant_speed(curve, N, method=self.config).t


# ---------------------------------------------------------------------------- accuracy
def spacing_errors(control: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """``max_k |s(t_k) - u_k L| / L`` per curve ``(B,)``, by float64 quadrature."""
    curve = torcharc.BezierSpline(control.detach().double(), degree=3)
    t = t.detach().double()
    s = torcharc.arc_length(curve, t, method="quadrature")
    L = torcharc.arc_length(curve, method="quadrature")
    u = torch.linspace(0, 1, t.shape[-1], dtype=torch.float64)
    return ((s - u * L.unsqueeze(-1)).abs() / L.unsqueeze(-1)).amax(-1)


def mpmath_reference(control) -> _reference.PolyReference:
    """The mpmath reference of one ``(25, 2)`` spline, from its Bezier control points."""
    c = control.detach().double().numpy()
    pieces = [_reference.bezier_to_power(c[3 * k:3 * k + 4]) for k in range(SEGMENTS)]
    return _reference.PolyReference([k / SEGMENTS for k in range(SEGMENTS + 1)], pieces)


def check_quadrature(control: torch.Tensor, t: torch.Tensor, count: int) -> float:
    """Largest ``|s_quadrature - s_mpmath| / L`` over ``count`` curves at their ``t``."""
    worst = 0.0
    for b in torch.linspace(0, control.shape[0] - 1, count).round().long().unique().tolist():
        ref = mpmath_reference(control[b])
        curve = torcharc.BezierSpline(control[b].detach().double(), degree=3)
        tb = t[b].detach().double()
        s = torcharc.arc_length(curve, tb, method="quadrature").numpy()
        worst = max(worst, float(abs(s - ref.s(tb.numpy())).max() / ref.length))
    return worst


# ---------------------------------------------------------------------------- one row
def run_row(dtype_name: str, B: int, N: int, warmup: int, repeat: int, check: int) -> dict:
    dtype = getattr(torch, dtype_name)
    z, mlp, target = make_problem(B, N, dtype)
    trainers = {name: Trainer(z, mlp, target, cfg) for name, cfg in VARIANTS.items()}
    times = {name: [] for name in trainers}
    for r in range(warmup + repeat):
        for name, tr in trainers.items():                 # interleaved
            sec = tr.step()
            if r >= warmup:
                times[name].append(sec)
    ms = {name: 1e3 * statistics.median(v) for name, v in times.items()}
    shares = {}
    for name in TABLES:
        runs = [trainers[name].instrumented_step() for _ in range(max(1, min(repeat, 3)))]
        shares[name] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    accuracy, ref_check = {}, None
    for name, tr in trainers.items():
        if tr.config is None:
            continue
        c, t = tr.current()
        err = spacing_errors(c, t)
        accuracy[name] = (float(err.median()), float(err.max()))
        if name == "default table" and check:
            ref_check = check_quadrature(c, t, check)
    return {"dtype": dtype_name, "B": B, "N": N, "ms": ms, "shares": shares,
            "accuracy": accuracy, "reference_check": ref_check, "steps": repeat}


def profile_step(dtype_name: str, B: int, N: int, variant: str, rows: int = 15) -> str:
    """``torch.profiler``'s operator table (by self CPU time) of one step of ``variant``."""
    from torch.profiler import ProfilerActivity, profile

    z, mlp, target = make_problem(B, N, getattr(torch, dtype_name))
    trainer = Trainer(z, mlp, target, VARIANTS[variant])
    trainer.step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        trainer.step()
    head = f"torch.profiler, one {variant} step ({dtype_name}, B = {B}, N = {N}):"
    return head + "\n" + prof.key_averages().table(sort_by="self_cpu_time_total",
                                                   row_limit=rows)


# ---------------------------------------------------------------------------- compile
def compile_report(B: int, N: int, steps: int, variant: str = "Table(size=64)") -> dict:
    """Graphs and breaks (dynamo's explain) and recompiles of the step with ``variant``."""
    import torch._dynamo as dynamo

    warnings.filterwarnings("ignore", module=r"torch\._dynamo.*")
    logging.getLogger("torch._dynamo").setLevel(logging.ERROR)
    z, mlp, target = make_problem(B, N, torch.float32)
    config = VARIANTS[variant]

    def loss_of(control):
        curve = torcharc.BezierSpline(control, degree=3)
        pts = torcharc.sample_constant_speed(curve, N, method=config).points
        return (pts - target).square().sum(-1).mean()

    dynamo.reset()
    control = control_points(mlp, z).detach().requires_grad_(True)
    start = time.perf_counter()
    explained = dynamo.explain(loss_of)(control)
    explain_s = time.perf_counter() - start
    reasons = []
    for br in explained.break_reasons:
        where = br.user_stack[-1] if br.user_stack else None
        at = f" ({Path(where.filename).name}:{where.lineno})" if where is not None else ""
        reasons.append(f"{br.reason.splitlines()[0][:90]}{at}")

    compiled_graphs = [0]

    def counting_backend(gm, example_inputs):
        compiled_graphs[0] += 1
        return gm.forward

    dynamo.reset()
    step_fn = torch.compile(loss_of, backend=counting_backend)
    opt = torch.optim.Adam(mlp.parameters(), lr=1e-3)
    counts = []
    for _ in range(steps):
        opt.zero_grad(set_to_none=True)
        step_fn(control_points(mlp, z)).backward()
        opt.step()
        counts.append(compiled_graphs[0])
    dynamo.reset()
    return {"variant": variant, "B": B, "N": N, "graphs": explained.graph_count,
            "breaks": explained.graph_break_count, "reasons": reasons,
            "first_step_graphs": counts[0], "recompiles": counts[-1] - counts[0],
            "steps": steps, "explain_s": explain_s}


# ---------------------------------------------------------------------------- output
def _target(row: dict) -> float | None:
    return TARGET[row["dtype"]] if row["B"] >= TARGET_BATCH else None


def _mark(ratio: float, target: float | None) -> str:
    if target is None:
        return ""
    return " ✓" if ratio <= target else " ✗"


def format_rows(rows: list[dict], clock_name: str = "wall") -> list[str]:
    names = [n for n in VARIANTS if VARIANTS[n] is not None]
    lines = [f"One step, one thread, {clock_name} time (median), and each method as a multiple "
             "of the uniform-t step:", "",
             "| dtype, B, N | uniform-t step | " + " | ".join(names) + " | target | "
             "default ÷ chord/linear 256 (target ≤ 1) |",
             "|---|---|" + "---|" * len(names) + "---|---|"]
    for row in rows:
        base = row["ms"]["uniform t"]
        target = _target(row)
        goal = f"≤ ×{target:g}" if target else "—"
        cells = [f"×{row['ms'][n] / base:.1f}{_mark(row['ms'][n] / base, target)}"
                 for n in names]
        vs = row["ms"]["default table"] / row["ms"]["chord/linear 256"]
        lines.append(f"| {row['dtype']}, {row['B']}, {row['N']} | {base:.1f} ms | "
                     + " | ".join(cells) + f" | {goal} | {vs:.2f}{' ✓' if vs <= 1 else ' ✗'} |")
    lines += ["", "Shares of the step (build / lookup + evaluation / backward / rest):", "",
              "| dtype, B, N | " + " | ".join(TABLES) + " |", "|---|" + "---|" * len(TABLES)]
    for row in rows:
        cells = []
        for n in TABLES:
            s = row["shares"][n]
            cells.append(" / ".join(f"{100 * s[k] / s['total']:.0f} %"
                                    for k in ("build", "lookup", "backward", "rest")))
        lines.append(f"| {row['dtype']}, {row['B']}, {row['N']} | " + " | ".join(cells) + " |")
    lines += ["", "Spacing error max_k |s(t_k) − u_k L| / L of the points (median / worst curve):",
              "", "| dtype, B, N | " + " | ".join(names) + " | reference check |",
              "|---|" + "---|" * len(names) + "---|"]
    for row in rows:
        cells = [f"{row['accuracy'][n][0]:.1e} / {row['accuracy'][n][1]:.1e}" for n in names]
        chk = row["reference_check"]
        lines.append(f"| {row['dtype']}, {row['B']}, {row['N']} | " + " | ".join(cells)
                     + f" | {'—' if chk is None else f'{chk:.1e}'} |")
    return lines


def format_compile(rep: dict) -> list[str]:
    ok = "✓" if rep["graphs"] == 1 and rep["breaks"] == 0 else "✗"
    lines = [f"torch.compile of the {rep['variant']} step (float32, B = {rep['B']}, "
             f"N = {rep['N']}): {rep['graphs']} graph(s), {rep['breaks']} graph break(s) "
             f"(target: one graph, no break {ok}); {rep['first_step_graphs']} graph(s) "
             f"compiled at the first step, {rep['recompiles']} more over "
             f"{rep['steps'] - 1} further training steps (recompiles; target 0)."]
    if rep["reasons"]:
        lines.append("")
        lines.append("First break reasons:")
        lines.append("")
        seen = []
        for r in rep["reasons"]:
            if r not in seen:
                seen.append(r)
        lines += [f"- `{r}`" for r in seen[:6]]
    return lines


def parse_row(text: str) -> tuple[str, int, int]:
    parts = text.split(",")
    if len(parts) != 3 or parts[0] not in TARGET:
        raise argparse.ArgumentTypeError(f"a row is dtype,B,N (dtype float32 or float64), "
                                         f"got {text!r}")
    return parts[0], int(parts[1]), int(parts[2])


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=parse_row, nargs="+", default=None,
                   help="rows as dtype,B,N (default: the five of the issue)")
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                   help="wall time, or the process's CPU time (steadier on a shared machine)")
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--check", type=int, default=2,
                   help="curves on which the quadrature reference is checked against mpmath")
    p.add_argument("--compile-steps", type=int, default=6)
    p.add_argument("--no-compile", action="store_true", help="skip the torch.compile report")
    p.add_argument("--profile", metavar="VARIANT", choices=[n for n in VARIANTS if VARIANTS[n]],
                   help="print torch.profiler's operator table of one step of this variant "
                        "on the first row")
    p.add_argument("--quick", action="store_true", help="2 warm-up and 3 timed steps")
    p.add_argument("--smoke", action="store_true", help="tiny sizes, one step (for tests)")
    p.add_argument("--write-docs", action="store_true",
                   help="write the tables into docs/performance.md between its markers")
    args = p.parse_args(argv)
    global _clock
    _clock = CLOCKS[args.clock]
    if args.quick:
        args.warmup, args.repeat = 2, 3
    if args.smoke:
        args.rows = args.rows or SMOKE_ROWS
        args.warmup, args.repeat, args.check, args.compile_steps = 1, 1, 1, 2
    rows_spec = args.rows or ROWS
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {platform.machine()} "
          f"({_docs.cpu_name()}), 1 thread, {args.clock} time; median of {args.repeat} steps after "
          f"{args.warmup} warm-up, variants interleaved", flush=True)
    rows = []
    for spec in rows_spec:
        rows.append(run_row(*spec, args.warmup, args.repeat, args.check))
        r = rows[-1]
        print(f"{r['dtype']}, B={r['B']}, N={r['N']}: " + ", ".join(
            f"{n} {v:.1f} ms" for n, v in r["ms"].items()), flush=True)
    lines = format_rows(rows, args.clock)
    if not args.no_compile:
        B, N = (4, 16) if args.smoke else (64, 64)
        for variant in TABLES:
            lines += [""] + format_compile(compile_report(B, N, args.compile_steps, variant))
    print()
    print("\n".join(lines))
    if args.profile:
        print("\n" + profile_step(*rows_spec[0], args.profile))
    bad = [r["reference_check"] for r in rows
           if r["reference_check"] is not None and r["reference_check"] > 1e-12]
    if bad:
        print(f"\nREFERENCE CHECK FAILED: quadrature differs from mpmath by {max(bad):.1e} of L")
    if args.write_docs:
        command = "python benchmarks/train_step.py " + " ".join(argv or sys.argv[1:])
        _docs.write_section("train_step", lines, command.replace(" --write-docs", ""),
                            threads=1)
    return rows


if __name__ == "__main__":
    main()
