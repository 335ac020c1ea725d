"""Regenerate the figures of the "How it works" page from torcharc itself.

    python docs/figures.py               # writes docs/images/*.png
    python docs/figures.py OUT_DIR       # somewhere else

Every number plotted is computed here by torcharc in float64. Spacing errors are measured
against ``s(t)`` by adaptive Gauss–Legendre quadrature at a tolerance of 1e-14 of the length
(the reference the test suite checks against mpmath and closed forms).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

import torcharc
from torcharc.cli import DEMO_WAYPOINTS

F64 = torch.float64
#: Floor for zero errors on logarithmic axes.
FLOOR = 1e-17
#: Reference tolerance of the exact s(t).
REF_TOL = 1e-14

# Curves of the page. The cusp: ‖P'(t)‖ = 3|1 - 2t| sqrt((1 - 2t)² + 1), zero at t = 1/2.
CUSP = ((0.0, 0.0), (1.0, 1.0), (0.0, 1.0), (1.0, 0.0))
# The cusp with P2 moved by 0.0188: a sharp slow turn, speed varying about 300 times.
SLOW_TURN = ((0.0, 0.0), (1.0, 1.0), (0.0188, 1.0), (1.0, 0.0))
# A smooth cubic of one piece, for clean convergence orders.
SMOOTH = ((0.0, 0.0), (1.0, 2.0), (3.0, -1.0), (4.0, 1.0))

NAMES = ("lurch.png", "table-knots.png", "convergence.png", "methods.png")


def _tensor(points) -> torch.Tensor:
    return torch.tensor(points, dtype=F64)


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy()


def spacing_error(curve, t: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """``|s(t) - u L| / L`` per target, with the reference ``s`` and ``L`` by quadrature."""
    s = torcharc.arc_length(curve, t, tol=REF_TOL)
    L = torcharc.arc_length(curve, tol=REF_TOL)
    return ((s - u * L).abs() / L).clamp_min(FLOOR)


# ------------------------------------------------------------------------------ figures
def lurch(plt, quick: bool):
    """Equal steps of t against equal steps of s on the demo spline, and their speeds."""
    curve = torcharc.CatmullRom(_tensor(DEMO_WAYPOINTS), alpha=0.0)
    n = 11 if quick else 21
    dense = torch.linspace(0, 1, 60 if quick else 600, dtype=F64)
    path = _np(curve(dense))
    t_eq = torch.linspace(0, 1, n, dtype=F64)
    p_t = _np(curve(t_eq))
    p_s, _ = torcharc.sample_constant_speed(curve, n)
    p_s = _np(p_s)
    q = torcharc.reparametrize(curve)
    L = float(q.length)
    waypoints = np.asarray(DEMO_WAYPOINTS)

    fig = plt.figure(figsize=(8.0, 5.4), layout="constrained")
    grid = fig.add_gridspec(3, 2, height_ratios=[1, 1, 2.2], width_ratios=[1, 2.6])
    for row, (pts, colour, label) in enumerate((
            (p_t, "C3", f"{n} points at equal steps of $t$"),
            (p_s, "C0", f"{n} points at equal steps of $s$"))):
        zoom, ax = fig.add_subplot(grid[row, 0]), fig.add_subplot(grid[row, 1])
        for a in (zoom, ax):
            a.plot(path[:, 0], path[:, 1], color="0.6", lw=1.2)
            a.plot(pts[:, 0], pts[:, 1], "o", color=colour, ms=5,
                   label=label if a is ax else None)
            a.plot(waypoints[:, 0], waypoints[:, 1], "s", mfc="none", mec="k", ms=7,
                   label="waypoints" if a is ax and row == 0 else None)
            a.set_yticks([])
        zoom.set_xlim(-0.15, 0.9)
        zoom.set_ylim(-0.1, 0.3)
        zoom.set_ylabel("segment 1", fontsize=8)
        ax.set_ylim(-0.35, 0.35)
        ax.set_xlim(-0.3, 10.3)
        ax.legend(loc="lower left", fontsize=8, frameon=False, ncols=2)
    zoom.set_xlabel("x (zoom)")
    ax.set_xlabel("x")
    ax = fig.add_subplot(grid[2, :])
    ax.plot(_np(dense), _np(curve.speed(dense)), color="C3", label=r"$\|P'(t)\|$ against $t$")
    ax.plot(_np(dense), _np(q.speed(dense)), color="C0",
            label=rf"$\|Q'(u)\| = L = {L:.3f}$ against $u$")
    ax.axvline(0.5, color="0.7", lw=0.8, ls=":")
    ax.text(0.25, 0.92, "segment 1", transform=ax.get_xaxis_transform(), ha="center",
            fontsize=8)
    ax.text(0.75, 0.92, "segment 2", transform=ax.get_xaxis_transform(), ha="center",
            fontsize=8)
    ax.set_xlabel("parameter ($t$ for $P$, $u$ for $Q$)")
    ax.set_ylabel("speed")
    ax.set_xlim(0, 1)
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    fig.suptitle("Uniform Catmull-Rom through (0, 0), (0.5, 0.2), (10, 0): constant $t$ lurches",
                 fontsize=10)
    return fig


def table_knots(plt, quick: bool):
    """Knots placed by the tolerance on the cusp curve, and each table's spacing error."""
    curve = torcharc.Bezier(_tensor(CUSP))
    tol = 1e-6
    tables = {
        f"integrated, hermite, tol={tol:g}": torcharc.ArcLengthTable(curve, tol=tol),
        f"integrated, linear, tol={tol:g}": torcharc.ArcLengthTable(
            curve, tol=tol, interpolation="linear"),
        "chord, linear, size=200 (game engines)": torcharc.ArcLengthTable(
            curve, mode="chord", interpolation="linear"),
    }
    hermite = next(iter(tables.values()))
    dense = torch.linspace(0, 1, 80 if quick else 800, dtype=F64)
    path = _np(curve(dense))
    knots = _np(curve(hermite.t))
    L = hermite.length

    fig, (left, right) = plt.subplots(1, 2, figsize=(9.0, 4.0), layout="constrained",
                                      width_ratios=[1, 1.5])
    left.plot(path[:, 0], path[:, 1], color="0.6", lw=1.2)
    left.plot(knots[:, 0], knots[:, 1], "o", color="C0", ms=3,
              label=f"{hermite.size} knot intervals (hermite)")
    cusp = _np(curve(torch.tensor([0.5], dtype=F64)))[0]
    left.annotate("cusp, $P'(1/2) = 0$", cusp, xytext=(0.55, 0.45), fontsize=8,
                  arrowprops={"arrowstyle": "->", "color": "0.3"})
    left.set_aspect("equal")
    left.set_title("knots on the curve", fontsize=9)
    left.legend(loc="lower center", fontsize=8, frameon=False)

    bins, per_bin = (50, 4) if quick else (250, 32)
    u = torch.linspace(0, 1, bins * per_bin, dtype=F64)
    centres = _np(u.reshape(bins, per_bin).mean(-1))
    for (label, table), colour in zip(tables.items(), ("C0", "C1", "C3"), strict=True):
        err = spacing_error(curve, table.t_of_s(u, normalized=True), u)
        # The upper envelope: the largest error in each of `bins` equal ranges of s.
        envelope = _np(err.reshape(bins, per_bin).amax(-1))
        right.semilogy(centres, envelope, color=colour, lw=1.2, drawstyle="steps-mid",
                       label=f"{label}: K={table.size}, max {float(err.max()):.1e}",
                       zorder=3 if colour == "C0" else 2)
    right.axhline(tol, color="0.4", ls="--", lw=0.8)
    right.text(0.01, tol * 1.6, "tol", fontsize=8, color="0.3")
    right.plot(_np(hermite.s / L), np.full(hermite.size + 1, 2e-10), "|", color="C0", ms=6)
    right.set_ylim(1e-10, 1e-3)
    right.set_xlim(0, 1)
    right.set_xlabel("$s / L$")
    right.set_ylabel(r"spacing error $|s(\hat t(s)) - s| / L$")
    right.set_title(f"largest spacing error per 1/{bins} of the length (ticks: hermite knots)",
                    fontsize=9)
    right.legend(loc="upper right", fontsize=7.5, frameon=False)
    return fig


def convergence(plt, quick: bool):
    """Spacing error against table size on a smooth cubic: orders 4 and 2."""
    curve = torcharc.Bezier(_tensor(SMOOTH))
    sizes = [4, 16, 64] if quick else [4, 8, 16, 32, 64, 128, 256, 512, 1024]
    u = torch.linspace(0, 1, 201 if quick else 2001, dtype=F64)
    kinds = {
        "integrated, hermite": {},
        "integrated, linear": {"interpolation": "linear"},
        "chord, hermite": {"mode": "chord"},
        "chord, linear": {"mode": "chord", "interpolation": "linear"},
    }
    markers = ("o", "s", "^", "v")
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    fit = slice(2, 7) if not quick else slice(0, 3)
    for (label, kwargs), marker in zip(kinds.items(), markers, strict=True):
        errs = []
        for size in sizes:
            table = torcharc.ArcLengthTable(curve, size=size, **kwargs)
            errs.append(float(spacing_error(curve, table.t_of_s(u, normalized=True), u).max()))
        slope = np.polyfit(np.log(sizes[fit]), np.log(errs[fit]), 1)[0]
        ax.loglog(sizes, errs, marker=marker, ms=4, lw=1, label=f"{label}: slope {slope:.2f}")
    # Tables sized by tol (knots placed where the error needs them).
    tols = [1e-6] if quick else [1e-4, 1e-6, 1e-8, 1e-10, 1e-11]
    sized = [torcharc.ArcLengthTable(curve, tol=tol) for tol in tols]
    errs = [float(spacing_error(curve, tab.t_of_s(u, normalized=True), u).max())
            for tab in sized]
    ax.loglog([tab.size for tab in sized], errs, "*", color="k", ms=8,
              label="integrated, hermite, sized by tol")
    for tab, err, tol in zip(sized, errs, tols, strict=True):
        ax.annotate(f"tol={tol:g}", (tab.size, err), xytext=(4, 4), textcoords="offset points",
                    fontsize=7)
    ax.set_xlabel("table size K (intervals, uniform in $t$)")
    ax.set_ylabel(r"max spacing error $|s(\hat t(s)) - s| / L$")
    ax.set_title("Convergence of table inversion, cubic Bezier", fontsize=10)
    ax.grid(True, which="major", color="0.9")
    ax.legend(fontsize=8, frameon=False, loc="lower left")
    return fig


def methods(plt, quick: bool):
    """Spacing error over u of each inversion method on the slow turn (speed ratio ~300)."""
    curve = torcharc.Bezier(_tensor(SLOW_TURN))
    u = torch.linspace(0, 1, 51 if quick else 1001, dtype=F64)
    runs = {
        "table (default, gauss)": {"method": "table"},
        "newton (default)": {"method": "newton"},
        "ode, grid='shared'": {"method": "ode", "grid": "shared"},
        "ode, grid='per_query'": {"method": "ode", "grid": "per_query"},
    }
    if quick:                                 # the layout only: loose, fast solves
        for kwargs in runs.values():
            if kwargs["method"] == "ode":
                kwargs["rtol"] = 1e-6
    fig, ax = plt.subplots(figsize=(7.2, 4.2), layout="constrained")
    for (label, kwargs), colour in zip(runs.items(), ("C0", "C2", "C1", "C4"), strict=True):
        err = spacing_error(curve, torcharc.invert(curve, u, normalized=True, **kwargs), u)
        ax.semilogy(_np(u), _np(err), color=colour, lw=0.9,
                    label=f"{label}: max {float(err.max()):.1e}")
    speed = curve.speed(torch.tensor([0.5], dtype=F64))
    ax.set_ylim(FLOOR, 1e-5)
    ax.set_xlim(0, 1)
    ax.set_xlabel("$u = s / L$ (targets)")
    ax.set_ylabel(r"spacing error $|s(t) - uL| / L$")
    ax.set_title(f"Inversion methods, float64, cubic with a slow turn "
                 f"(min speed {float(speed):.3f}, about 1/300 of the max)", fontsize=9)
    ax.legend(fontsize=8, frameon=False, loc="upper left", ncols=2)
    return fig


FIGURES = dict(zip(NAMES, (lurch, table_knots, convergence, methods), strict=True))


def main(out_dir=None, quick: bool = False) -> list[Path]:
    """Write every figure of the page as a PNG into ``out_dir``; return their paths.

    Args:
        out_dir: target folder (created if needed); default ``docs/images`` next to this file.
        quick: fewer samples, sizes and pixels (for tests); the figures keep their layout.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir) if out_dir is not None else Path(__file__).parent / "images"
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with torch.no_grad():
        for name, make in FIGURES.items():
            fig = make(plt, quick)
            path = out / name
            fig.savefig(path, dpi=40 if quick else 100, metadata={"Software": None})
            plt.close(fig)
            paths.append(path)
    return paths


if __name__ == "__main__":
    for p in main(sys.argv[1] if len(sys.argv) > 1 else None):
        print(p)
