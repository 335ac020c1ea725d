"""Example 1: learn trajectories from noisy, timestamped observations of constant-speed motion.

Objects move at constant speed along unknown smooth paths and are seen, with noise, at
random times ``τ ∈ [0, 1]``. Each path is modelled by a B-spline (one batch of curves, fitted
together) and the first one also by a ``torcharc.MLPCurve``. A constant-speed object
is at ``Q(τ) = P(t(τ·L))``, the model reparametrised by arc length, so the loss compares
``Q(τ_k)`` with the observations; the inversion ``t(u)`` is torcharc's table lookup, and the
gradients flow through it into the control points.

Run ``python examples/fit_trajectories.py --help`` for the options; the default size runs in
well under a minute on a CPU and uses CUDA when it is available.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

import torcharc
from torcharc import methods
from torcharc.losses import constant_speed_loss

#: The table of every model evaluation: a fixed size (about 3 intervals per spline piece,
#: Hermite interpolation), so every step costs the same and no refinement loop runs.
TABLE = methods.Table(size=32)


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def make_truth(curves: int, generator: torch.Generator, dtype, device) -> torcharc.BSpline:
    """Smooth random paths: cubic B-splines through a random walk with momentum."""
    steps = torch.randn(curves, 7, 2, generator=generator, dtype=torch.float64)
    heading = torch.cumsum(0.45 * steps, dim=1) + torch.tensor([1.0, 0.0], dtype=torch.float64)
    points = torch.cat([torch.zeros(curves, 1, 2, dtype=torch.float64),
                        torch.cumsum(heading, dim=1)], dim=1)
    points = points - points.mean(dim=1, keepdim=True)
    points = points / points.abs().amax(dim=(1, 2), keepdim=True)       # inside [-1, 1]^2
    return torcharc.BSpline(points.to(dtype=dtype, device=device), degree=3)


def observe(truth: torcharc.Curve, count: int, noise: float, generator: torch.Generator):
    """Noisy observations at sorted random times: ``τ`` ``(B, K)``, ``y`` ``(B, K, 2)``."""
    batch = truth.batch_shape[0]
    tau = torch.rand(batch, count, generator=generator, dtype=torch.float64).sort(-1).values
    tau = tau.to(dtype=truth.dtype, device=truth.device)
    with torch.no_grad():
        exact = truth(torcharc.invert(truth, tau, method="newton", normalized=True))
    jitter = torch.randn(exact.shape, generator=generator, dtype=torch.float64)
    return tau, exact + noise * jitter.to(dtype=exact.dtype, device=exact.device)


def constant_speed_positions(curve: torcharc.Curve, tau: torch.Tensor) -> torch.Tensor:
    """Where an object moving at constant speed along ``curve`` is at times ``τ``."""
    return curve(torcharc.invert(curve, tau, method=TABLE, normalized=True))


def initial_spline(y: torch.Tensor, control_points: int) -> torcharc.BSpline:
    """A straight spline from the first to the last observation (evenly spaced controls)."""
    w = torch.linspace(0.0, 1.0, control_points, dtype=y.dtype, device=y.device)[:, None]
    ctrl = y[:, :1] * (1 - w) + y[:, -1:] * w
    return torcharc.BSpline(ctrl.clone(), degree=3, learnable=True)


def initial_mlp(y: torch.Tensor, seed: int) -> torcharc.MLPCurve:
    torch.manual_seed(seed)
    mlp = torcharc.MLPCurve(2, hidden=32, layers=3, batch_shape=(1,), fourier_features=3,
                            dtype=y.dtype, device=y.device)
    with torch.no_grad():
        mlp.origin.copy_(y[:1, 0])
        mlp.direction.copy_(y[:1, -1] - y[:1, 0])
    return mlp


def fit(model: torcharc.Curve, tau, y, steps: int, lr: float, regularise: float,
        progress: bool, label: str) -> list[float]:
    """Adam on the mean squared error of the constant-speed positions; returns the losses."""
    from tqdm.auto import tqdm

    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    history = []
    bar = tqdm(range(steps), desc=label, disable=True if not progress else None, leave=False)
    for _ in bar:
        opt.zero_grad(set_to_none=True)
        err = ((constant_speed_positions(model, tau) - y) ** 2).sum(-1).mean()
        loss = err
        if regularise:
            loss = loss + regularise * constant_speed_loss(model, nodes=4, intervals=2).mean()
        loss.backward()
        opt.step()
        sched.step()
        history.append(float(err.detach()))
        bar.set_postfix(mse=f"{history[-1]:.2e}")
    return history


def rms_error(model: torcharc.Curve, truth: torcharc.Curve, n: int = 200) -> torch.Tensor:
    """RMS distance between model and truth positions over time, per object ``(B,)``."""
    with torch.no_grad():
        tau = torch.linspace(0.0, 1.0, n, dtype=truth.dtype, device=truth.device)
        exact = truth(torcharc.invert(truth, tau, method="newton", normalized=True))
        got = constant_speed_positions(model, tau)
        return ((got - exact) ** 2).sum(-1).mean(-1).sqrt()


def plot(path: Path, truth, tau, y, spline, spline_start, mlp, show: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = truth.dtype
    dense = torch.linspace(0.0, 1.0, 400, dtype=dt, device=truth.device)
    with torch.no_grad():
        exact = truth(torcharc.invert(truth, dense, method="newton", normalized=True))
        fitted = constant_speed_positions(spline, dense)
        mlp_fit = constant_speed_positions(mlp, dense)
        # speed over time of object 0: the spline's own parameter used as time (t = τ), the
        # constant-speed motion before and after training, and the truth
        raw = spline.speed(dense)[0]
        length_fit = torcharc.arc_length(spline)[0]
        length_start = torcharc.arc_length(spline_start)[0]
        length_true = torcharc.arc_length(truth)[0]
        q = torcharc.reparametrize(spline, method=TABLE)
        steps = q(dense)[0].diff(dim=0).norm(dim=-1) / dense.diff()   # finite differences
    cpu = [x.cpu() for x in (exact, fitted, mlp_fit, y, raw, steps, dense)]
    exact, fitted, mlp_fit, y, raw, steps, dense = cpu

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for b in range(min(show, exact.shape[0])):
        c = colors[b % len(colors)]
        ax.plot(exact[b, :, 0], exact[b, :, 1], color="0.6", lw=4, alpha=0.6,
                label="truth" if b == 0 else None)
        ax.scatter(y[b, :, 0], y[b, :, 1], s=8, color=c, alpha=0.7)
        ax.plot(fitted[b, :, 0], fitted[b, :, 1], color=c, lw=1.6,
                label="B-spline fit" if b == 0 else None)
    ax.plot(mlp_fit[0, :, 0], mlp_fit[0, :, 1], "k--", lw=1.2, label="MLPCurve fit (object 0)")
    ax.set_title("paths: truth, noisy observations, fits")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)

    mid = 0.5 * (dense[1:] + dense[:-1])
    bx.axhline(float(length_true), color="0.3", ls=":", lw=2, label="truth (constant)")
    bx.axhline(float(length_start), color=colors[1], lw=1.5,
               label="before training (straight start)")
    bx.plot(mid, steps, color=colors[0], lw=2, label="after training, by arc length")
    bx.plot(dense, raw, color=colors[3], lw=1.2,
            label="after training, spline parameter t as time")
    bx.set_xlabel("time τ")
    bx.set_ylabel("speed (length per unit time)")
    bx.set_title("speed over time of object 0")
    bx.set_ylim(0, 1.25 * float(raw.max()))
    bx.legend(loc="best", fontsize=8)
    fig.suptitle(f"object 0: fitted length {float(length_fit):.3f}, true length "
                 f"{float(length_true):.3f}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: ``--quick``: a tiny run of the same code path, in seconds, for tests and a first look;
#: options given explicitly still override it.
QUICK = {"curves": 3, "observations": 12, "control_points": 6, "steps": 12}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--curves", type=int, default=16, help="number of objects (paths)")
    p.add_argument("--observations", type=int, default=40, help="observations per object")
    p.add_argument("--control-points", type=int, default=10,
                   help="control points of each fitted B-spline")
    p.add_argument("--steps", type=int, default=200, help="optimisation steps (each model)")
    p.add_argument("--lr", type=float, default=0.05,
                   help="Adam learning rate of the splines (the MLP uses a fifth of it)")
    p.add_argument("--noise", type=float, default=0.02, help="observation noise (std)")
    p.add_argument("--regularise", type=float, default=1e-3,
                   help="weight of the constant-speed regulariser on the spline parameter")
    p.add_argument("--output", default="fit_trajectories.png",
                   help="where to save the figure ('' to skip)")
    p.add_argument("--device", default="auto", help="'auto', 'cpu', 'cuda', 'cuda:1', ...")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true",
                   help="hide the progress bars (shown only when stderr is a terminal)")
    p.add_argument("--quick", action="store_true",
                   help="a tiny run in seconds: " + " ".join(
                       f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items()))
    if p.parse_known_args(argv)[0].quick:
        p.set_defaults(**QUICK)
    return p.parse_args(argv)


def main(argv=None) -> dict:
    """Run the example; returns the final errors (also printed)."""
    args = parse_args(argv)
    device = pick_device(args.device)
    dtype = torch.float32
    gen = torch.Generator().manual_seed(args.seed)
    start = time.perf_counter()

    truth = make_truth(args.curves, gen, dtype, device)
    tau, y = observe(truth, args.observations, args.noise, gen)

    spline = initial_spline(y, args.control_points)
    spline_start = initial_spline(y, args.control_points)
    spline_hist = fit(spline, tau, y, args.steps, args.lr, args.regularise,
                      not args.no_progress, "B-splines")
    mlp = initial_mlp(y[:1], args.seed)
    mlp_hist = fit(mlp, tau[:1], y[:1], args.steps, 0.2 * args.lr, 0.0,
                   not args.no_progress, "MLPCurve")

    spline_rms = rms_error(spline, truth)
    mlp_rms = rms_error(mlp, torcharc.BSpline(truth.control_points[:1], degree=3))
    result = {
        "device": str(device),
        "seconds": time.perf_counter() - start,
        "spline_mse_start": spline_hist[0],
        "spline_mse_final": spline_hist[-1],
        "mlp_mse_start": mlp_hist[0],
        "mlp_mse_final": mlp_hist[-1],
        "spline_rms_error": float(spline_rms.mean()),
        "mlp_rms_error": float(mlp_rms.mean()),
        "noise": args.noise,
    }
    if args.output:
        plot(Path(args.output), truth, tau, y, spline, spline_start, mlp, show=4)
        result["figure"] = str(args.output)
    print(f"[{device}] {args.curves} objects x {args.observations} observations, "
          f"{args.steps} steps in {result['seconds']:.1f} s")
    print(f"B-splines: observation MSE {spline_hist[0]:.3e} -> {spline_hist[-1]:.3e} "
          f"(noise variance {2 * args.noise ** 2:.1e}); RMS error to the true motion "
          f"{result['spline_rms_error']:.4f}")
    print(f"MLPCurve:  observation MSE {mlp_hist[0]:.3e} -> {mlp_hist[-1]:.3e}; RMS error "
          f"to the true motion {result['mlp_rms_error']:.4f}")
    if "figure" in result:
        print(f"figure saved to {result['figure']}")
    return result


if __name__ == "__main__":
    main()
