"""A comparison report of inversion methods on curves: a Markdown table and PNG plots.

[`write_comparison_report`][torcharc.diagnostics.write_comparison_report] runs
[`compare_inversions`][torcharc.diagnostics.compare_inversions] on every curve it is given
and writes, all or nothing, ``report.md`` (one row per curve and method) and three plots:
``error.png`` (the error along the curve per method), ``steps.png`` (the ODE's step sizes)
and ``speed.png`` (each curve's speed). The plots need matplotlib (the ``plot`` extra),
imported only when they are drawn.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import torch

from .._math import safe_norm
from .._progress import progress as progress_bar
from .._queries import check_curve
from .._validation import check_positive_int
from ..arclength.pieces import piece_edges
from ..curves.base import Curve
from ..curves.ragged import is_ragged
from ..io.staging import staged_outputs
from ..methods import ODE
from .inversions import INVERSION_METHODS, compare_inversions, ode_steps

__all__ = ["REPORT_FILES", "write_comparison_report"]

#: The files of a report: the Markdown table, then the plots.
REPORT_FILES = ("report.md", "error.png", "steps.png", "speed.png")
_COLOURS = {"table": "#1f77b4", "newton": "#2ca02c", "ode": "#d62728"}
_COST_WORDS = {"table_intervals": "table intervals", "accepted": "steps accepted",
               "rejected": "rejected", "speed_evaluations": "speed evaluations"}


def _items(curves) -> list[Curve]:
    """The measured units: a ragged batch as its curves, a curve as itself, a sequence as
    its curves."""
    if isinstance(curves, Curve):
        check_curve(curves, "curves")
        return list(curves) if is_ragged(curves) else [curves]
    if isinstance(curves, (str, bytes)) or not isinstance(curves, Iterable):
        raise TypeError(f"curves must be a torcharc Curve or a sequence of Curves, got "
                        f"{type(curves).__name__}")
    items = []
    for k, c in enumerate(curves):
        check_curve(c, f"curves[{k}]")
        items.extend(list(c) if is_ragged(c) else [c])
    if not items:
        raise ValueError("curves must hold at least one curve, got an empty sequence")
    return items


def _matplotlib():
    try:
        from matplotlib.figure import Figure
    except ImportError as err:
        raise ImportError("the report's plots need matplotlib: pip install "
                          "'torch-arclength[plot]' (or plots=False)") from err
    return Figure


def _flat(x: torch.Tensor, n: int | None = None) -> torch.Tensor:
    """``(*batch, ...)`` as ``(B, ...)`` rows, one per curve (float64, CPU)."""
    x = x.detach().to("cpu")
    return x.reshape(-1, n) if n is not None else x.reshape(-1)


def _cost_text(cost: dict, k: int) -> str:
    if not cost:
        return "–"
    return ", ".join(f"{int(_flat(v)[k])} {_COST_WORDS.get(name, name)}"
                     for name, v in cost.items())


def _fmt(x: float) -> str:
    return f"{x:.2e}"


def write_comparison_report(curves, directory: str | os.PathLike, *, n: int = 1001,
                            methods: Sequence = INVERSION_METHODS, names: Sequence[str] | None
                            = None, plots: bool = True, plotted: int = 8,
                            progress: bool = False, **options) -> dict:
    """Compare inversion methods on curves and write the report into ``directory``.

    Each curve (or batch) is measured by one call of
    [`compare_inversions`][torcharc.diagnostics.compare_inversions] with ``n`` targets.
    ``report.md`` holds one row per curve and method: the spacing error
    ``max |s(t(u)) − u·L| / L``, the largest ``|Δt|`` to the other methods, the wall time of
    the inversion and its cost counters. ``error.png`` draws the error along the curve per
    method, ``steps.png`` the default ODE's accepted step sizes in ``t`` and ``speed.png``
    the speed ``‖P'(t)‖``, for the first ``plotted`` curves. Every file appears, or none
    does (an error, or Ctrl-C, leaves nothing behind).

    Args:
        curves: a [`Curve`][torcharc.Curve] (a batch gives a row per curve; a ragged batch
            is measured curve by curve) or a sequence of curves.
        directory: the report's folder (made if missing; existing report files are
            replaced).
        n: targets per curve, ``u = k/(n-1)``.
        methods: the methods to compare (names or configs, as ``compare_inversions``).
        names: a label per curve (default ``0, 1, ...``).
        plots: write the PNG plots (needs matplotlib); ``False`` writes ``report.md`` only.
        plotted: how many curves the plots draw (the first ones).
        progress: a progress bar over the curves (on a terminal, with tqdm).
        **options: per-method options, ``options[name] = {...}`` (as ``compare_inversions``).

    Returns:
        dict with ``"files"`` (the paths written, ``report.md`` first), ``"rows"`` (one dict
            per curve and method: ``curve``, ``method``, ``spacing_error``, ``divergence``,
            ``time``, ``cost``) and ``"markdown"`` (the text of ``report.md``).

    Raises:
        TypeError: ``curves`` is not a curve or a sequence of curves.
        ValueError: no curve, a bad ``n`` or ``plotted``, ``names`` of the wrong length.
        ImportError: ``plots`` without matplotlib (raised before any work).
        OSError: the report cannot be written (nothing is left behind).

    Shape:
        any curve batch ``(*batch,)``; each curve of it is one row per method.

    Example:
        >>> report = write_comparison_report(torcharc.Bezier(P), "compare", n=257)
        >>> sorted(path.name for path in report["files"])
        ['error.png', 'report.md', 'speed.png', 'steps.png']
    """
    items = _items(curves)
    n = check_positive_int("n", n, minimum=2)
    plotted = check_positive_int("plotted", plotted)
    Figure = _matplotlib() if plots else None
    count = sum(math.prod(c.batch_shape) for c in items)
    if names is not None and len(names) != count:
        raise ValueError(f"names must give one label per curve ({count}), got {len(names)}")
    labels = [str(x) for x in names] if names is not None else [str(k) for k in range(count)]
    directory = Path(directory)
    paths = [directory / f for f in (REPORT_FILES if plots else REPORT_FILES[:1])]
    rows: list[dict] = []
    drawn: list[dict] = []                 # per plotted curve: u, errors, steps, speed
    with staged_outputs(*paths) as temps:
        # First calls pay one-time set-up (tables of nodes, dispatch): not measured.
        compare_inversions(items[0], 2, methods=methods, **options)
        first = 0
        steps = progress_bar(items, desc="comparing", unit="curve") \
            if progress and len(items) > 1 else items
        for item in steps:
            r = compare_inversions(item, n, methods=methods, **options)
            size = math.prod(item.batch_shape)
            for k in range(size):
                for m in r["t"]:
                    others = [_flat(d)[k] for pair, d in r["divergence"].items() if m in pair]
                    rows.append({"curve": labels[first + k], "method": m,
                                 "spacing_error": float(_flat(r["spacing_error"][m])[k]),
                                 "divergence": float(max(others)) if others else 0.0,
                                 "time": r["time"][m], "cost": _cost_text(r["cost"][m], k)})
            if plots and len(drawn) < plotted:
                drawn += _plot_data(item, r, labels[first:first + size], plotted - len(drawn))
            first += size
        text = _markdown(rows, n, count, len(drawn), len(items), plots)
        Path(temps[0]).write_text(text, encoding="utf-8")
        if plots:
            _draw(Figure, drawn, temps[1:])
    return {"files": paths, "rows": rows, "markdown": text}


def _markdown(rows: list[dict], n: int, count: int, drawn: int, calls: int,
              plots: bool) -> str:
    lines = [
        "# Inversion methods compared", "",
        f"{count} curve(s), {n} targets `u = k/(n-1)` each. Spacing error: "
        "`max |s(t(u)) − u·L| / L`, with `s` from adaptive quadrature at rounding-level "
        "tolerance; `max |Δt|`: the largest difference in `t` to the other methods; time: "
        "wall time of the inversion " + ("(of the curve alone)." if calls == count else
                                         "(of the batch the curve was measured in)."), "",
        "| curve | method | spacing error / L | max \\|Δt\\| | time (ms) | cost |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(f"| {row['curve']} | {row['method']} | {_fmt(row['spacing_error'])} | "
                     f"{_fmt(row['divergence'])} | {row['time'] * 1e3:.2f} | {row['cost']} |")
    if plots:
        lines += ["", f"Plots (the first {drawn} of {count} curve(s)): error along the curve "
                  "per method, the default ODE's step sizes, the speed.", "",
                  "![error along the curve](error.png)", "", "![ODE step sizes](steps.png)",
                  "", "![speed](speed.png)"]
    return "\n".join(lines) + "\n"


@torch.no_grad()
def _plot_data(item: Curve, r: dict, labels: list[str], room: int) -> list[dict]:
    """What the plots draw of the first ``room`` curves of one measured item."""
    size = len(labels)
    take = min(room, size)
    edges = piece_edges(item)
    frac = torch.linspace(0.0, 1.0, 512, dtype=edges.dtype, device=edges.device)
    t = edges[..., :1] + (edges[..., -1:] - edges[..., :1]) * frac
    speed = _flat(safe_norm(item.velocity(t)), 512)
    t = _flat(t, 512)
    steps = ode_steps(item, ODE())
    lo, hi = (x.detach().to("cpu").reshape(size, -1) for x in (steps["lo"], steps["hi"]))
    u = r["u"].detach().to("cpu")
    out = []
    for k in range(take):
        taken = hi[k] > lo[k]
        out.append({"label": labels[k], "u": u,
                    "error": {m: _flat(e, u.numel())[k] for m, e in r["error"].items()},
                    "step_t": ((lo[k] + hi[k]) / 2)[taken], "step": (hi[k] - lo[k])[taken],
                    "t": t[k], "speed": speed[k]})
    return out


def _draw(Figure, drawn: list[dict], paths: Sequence) -> None:
    """Draw ``error.png``, ``steps.png`` and ``speed.png`` into ``paths``."""
    many = len(drawn) > 1
    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    seen = set()
    for d in drawn:
        for m, e in d["error"].items():
            floor = torch.finfo(e.dtype).eps / 16      # exact answers drawn at this floor
            label = m if m not in seen else None
            seen.add(m)
            ax.plot(d["u"].numpy(), e.abs().clamp_min(floor).numpy(), lw=0.8,
                    color=_COLOURS.get(m), alpha=0.6 if many else 1.0, label=label)
    ax.set(yscale="log", xlabel="u = s / L", ylabel="|s(t(u)) − u·L| / L  (floor eps/16)",
           title="error along the curve, per method")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(paths[0], dpi=72, format="png")

    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    for d in drawn:
        ax.plot(d["step_t"].numpy(), d["step"].numpy(), ".", ms=3,
                label=f"curve {d['label']}" if many else None)
    ax.set(yscale="log", xlabel="t", ylabel="step size in t",
           title="default ODE: accepted steps")
    if many:
        ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(paths[1], dpi=72, format="png")

    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    for d in drawn:
        ax.plot(d["t"].numpy(), d["speed"].numpy(), lw=1.0,
                label=f"curve {d['label']}" if many else None)
    ax.set(xlabel="t", ylabel="‖P'(t)‖", title="speed")
    if many:
        ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(paths[2], dpi=72, format="png")
