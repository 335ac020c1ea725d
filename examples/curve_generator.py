"""Example 2: a network that outputs curves — paths from a start to a goal around an obstacle.

A small MLP maps a conditioning vector ``(start, goal, obstacle centre, obstacle radius)`` to
the interior control points of a Bezier curve whose end points are the start and the goal.
It is trained end to end, with no example paths, on two terms measured along the curve by
arc length:

- the length penalty ``torcharc.losses.length_loss`` (divided by the start–goal distance),
  which asks for short paths;
- an obstacle penalty averaged over points *equally spaced in arc length*
  (``torcharc.sample_constant_speed``), i.e. ``(1/L) ∫ max(0, r + margin - ‖Q(s) - c‖)² ds``.
  Sampled at equal steps of the curve's own parameter instead, the penalty could be dodged
  by a curve that simply moves fast through the obstacle (few samples land inside);
  in arc length every stretch of the path counts by its length.

A light ``constant_speed_loss`` keeps the Bezier's own parametrisation even. The held-out
score compares each learned length with the exact shortest path around the disc.

Run ``python examples/curve_generator.py --help`` for the options.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch
from torch import nn

import torcharc
from torcharc import methods
from torcharc.losses import constant_speed_loss, length_loss

#: A fixed-size table for resampling in the training loop (Bezier: one piece, 32 intervals).
TABLE = methods.Table(size=32)
#: Clearance asked of the paths beyond the obstacle's radius.
MARGIN = 0.05
CONDITION = 7                       # start (2), goal (2), centre (2), radius (1)
FEATURES = 3                        # the obstacle in the segment's frame: along, across, r


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def make_problems(count: int, generator: torch.Generator, dtype=torch.float32,
                  device="cpu") -> torch.Tensor:
    """Random problems ``(count, 7)``: start and goal across a box, a disc near their middle.

    The disc always cuts the straight segment from start to goal (so the straight line is
    never the answer) and leaves both ends outside with room to spare.
    """
    g = generator
    f64 = torch.float64
    angle = torch.rand(count, generator=g, dtype=f64) * 2 * math.pi
    half = 0.8 + 0.2 * torch.rand(count, generator=g, dtype=f64)
    direction = torch.stack([angle.cos(), angle.sin()], -1)
    centre = 0.3 * (torch.rand(count, 2, generator=g, dtype=f64) - 0.5)
    start = centre - half[:, None] * direction
    goal = centre + half[:, None] * direction
    radius = 0.2 + 0.25 * torch.rand(count, generator=g, dtype=f64)
    normal = torch.stack([-direction[:, 1], direction[:, 0]], -1)
    offset = (torch.rand(count, generator=g, dtype=f64) - 0.5) * radius   # |offset| < r/2
    obstacle = centre + offset[:, None] * normal
    out = torch.cat([start, goal, obstacle, radius[:, None]], -1)
    return out.to(dtype=dtype, device=device)


def shortest_length(problems: torch.Tensor) -> torch.Tensor:
    """Exact length of the shortest path around the disc (tangent, arc, tangent), ``(B,)``."""
    a, b, c, r = problems[:, 0:2], problems[:, 2:4], problems[:, 4:6], problems[:, 6]
    da, db = (a - c).norm(dim=-1), (b - c).norm(dim=-1)
    cos_aob = ((a - c) * (b - c)).sum(-1) / (da * db)
    theta = torch.arccos(cos_aob.clamp(-1, 1))
    arc = theta - torch.arccos(r / da) - torch.arccos(r / db)
    around = (da**2 - r**2).sqrt() + (db**2 - r**2).sqrt() + r * arc.clamp_min(0)
    straight = (b - a).norm(dim=-1)
    return torch.where(arc > 0, around, straight)


class PathNet(nn.Module):
    """Conditioning ``(B, 7)`` -> a batch of ``B`` Bezier curves from start to goal.

    The conditioning vector is first expressed in the frame of the start–goal segment (the
    obstacle's position along and across it and its radius, in units of its length); the MLP
    maps those to the ``k`` interior control points in the same frame. So one network serves
    problems at any position, orientation and scale, and the ends are exact by construction.
    """

    def __init__(self, interior: int = 4, hidden: int = 64) -> None:
        super().__init__()
        self.interior = interior
        self.net = nn.Sequential(
            nn.Linear(FEATURES, hidden), nn.SiLU(),
            nn.Linear(hidden, hidden), nn.SiLU(),
            nn.Linear(hidden, 2 * interior),
        )
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def control_points(self, problems: torch.Tensor) -> torch.Tensor:
        a, b, c, r = problems[:, 0:2], problems[:, 2:4], problems[:, 4:6], problems[:, 6:7]
        axis = b - a
        scale = axis.norm(dim=-1, keepdim=True)
        along = axis / scale
        across = torch.stack([-along[:, 1], along[:, 0]], -1)
        rel = c - a
        features = torch.cat([(rel * along).sum(-1, keepdim=True) / scale,
                              (rel * across).sum(-1, keepdim=True) / scale, r / scale], -1)
        offsets = self.net(features).reshape(-1, self.interior, 2)
        k = torch.arange(1, self.interior + 1, dtype=a.dtype, device=a.device)
        base = a[:, None] + axis[:, None] * (k / (self.interior + 1))[None, :, None]
        inner = base + scale[:, None] * (offsets[..., :1] * along[:, None]
                                         + offsets[..., 1:] * across[:, None])
        return torch.cat([a[:, None], inner, b[:, None]], dim=1)      # (B, k + 2, 2)

    def forward(self, problems: torch.Tensor) -> torcharc.Bezier:
        return torcharc.Bezier(self.control_points(problems))


def obstacle_penalty(curve: torcharc.Curve, problems: torch.Tensor, samples: int = 32):
    """``(1/L) ∫ max(0, r + margin - ‖Q(s) - c‖)² ds / r²`` on arc-length samples, ``(B,)``."""
    points, _ = torcharc.sample_constant_speed(curve, samples, method=TABLE)
    c, r = problems[:, None, 4:6], problems[:, 6:7]
    depth = torch.relu(r + MARGIN - (points - c).norm(dim=-1))
    return (depth / r).pow(2).mean(-1)


def losses(model: nn.Module, problems: torch.Tensor, *, obstacle_weight: float = 30.0,
           speed_weight: float = 0.01) -> dict[str, torch.Tensor]:
    curve = model(problems)
    distance = (problems[:, 2:4] - problems[:, 0:2]).norm(dim=-1)
    terms = {
        "length": (length_loss(curve, method=TABLE) / distance).mean(),
        "obstacle": obstacle_penalty(curve, problems).mean(),
        "speed": constant_speed_loss(curve, nodes=8, intervals=1).mean(),
    }
    terms["total"] = (terms["length"] + obstacle_weight * terms["obstacle"]
                      + speed_weight * terms["speed"])
    return terms


@torch.no_grad()
def evaluate(model: nn.Module, problems: torch.Tensor) -> dict[str, float]:
    """Clearance on 256 arc-length samples, and length against the exact shortest path."""
    curve = model(problems)
    points, _ = torcharc.sample_constant_speed(curve, 256)
    gap = (points - problems[:, None, 4:6]).norm(dim=-1).amin(-1) - problems[:, 6]
    ratio = torcharc.arc_length(curve) / shortest_length(problems)
    return {"clear": float((gap >= 0).float().mean()), "length_ratio": float(ratio.mean()),
            "worst_gap": float(gap.min())}


def rotate(problems: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Random rotations and reflections: the task is equivariant, so this is free data."""
    n = problems.shape[0]
    angle = torch.rand(n, generator=generator, dtype=torch.float64) * 2 * math.pi
    flip = torch.where(torch.rand(n, generator=generator) < 0.5, -1.0, 1.0).to(torch.float64)
    cos, sin = angle.cos(), angle.sin()
    rot = torch.stack([torch.stack([cos, -sin * flip], -1), torch.stack([sin, cos * flip], -1)],
                      -2).to(dtype=problems.dtype, device=problems.device)       # (n, 2, 2)
    pts = problems[:, :6].reshape(n, 3, 2) @ rot.transpose(-1, -2)
    return torch.cat([pts.reshape(n, 6), problems[:, 6:]], -1)


def plot(path: Path, model, problems, history, show: int = 6) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with torch.no_grad():
        curve = model(problems[:show])
        dense = curve(torch.linspace(0, 1, 200, dtype=problems.dtype,
                                     device=problems.device)).cpu()
        even, _ = torcharc.sample_constant_speed(curve, 16)
        ctrl = curve.control_points.cpu()
    even, probs = even.cpu(), problems[:show].cpu()
    cols = 4
    rows = math.ceil((show + 1) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows),
                             constrained_layout=True)
    axes = axes.ravel()
    for i in range(show):
        ax = axes[i]
        a, b, c, r = probs[i, 0:2], probs[i, 2:4], probs[i, 4:6], float(probs[i, 6])
        ax.add_patch(plt.Circle(c.tolist(), r, color="0.8"))
        ax.add_patch(plt.Circle(c.tolist(), r + MARGIN, fill=False, ls=":", color="0.5"))
        ax.plot(ctrl[i, :, 0], ctrl[i, :, 1], "o--", color="0.6", ms=3, lw=0.8)
        ax.plot(dense[i, :, 0], dense[i, :, 1], color="C0", lw=2)
        ax.plot(even[i, :, 0], even[i, :, 1], "o", color="C3", ms=3)
        ax.plot(*a.tolist(), "gs")
        ax.plot(*b.tolist(), "k*", ms=10)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    ax = axes[show]
    steps = range(1, len(history["total"]) + 1)
    for key in ("total", "length", "obstacle"):
        ax.plot(steps, history[key], label=key)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_title("training losses")
    ax.legend(fontsize=8)
    for ax in axes[show + 1:]:
        ax.axis("off")
    fig.suptitle("held-out problems: path (blue), control points (grey), 16 points equally "
                 "spaced in arc length (red)", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


#: ``--quick``: a tiny run of the same code path, in seconds, for tests and a first look;
#: options given explicitly still override it.
QUICK = {"train_size": 64, "test_size": 16, "batch": 16, "steps": 12}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--train-size", type=int, default=4096, help="training problems")
    p.add_argument("--test-size", type=int, default=512, help="held-out problems")
    p.add_argument("--batch", type=int, default=128, help="problems per step")
    p.add_argument("--steps", type=int, default=400, help="optimisation steps")
    p.add_argument("--lr", type=float, default=3e-3, help="Adam learning rate")
    p.add_argument("--interior", type=int, default=4,
                   help="interior control points (the Bezier has interior + 2)")
    p.add_argument("--hidden", type=int, default=64, help="width of the network")
    p.add_argument("--output", default="curve_generator.png",
                   help="where to save the figure ('' to skip)")
    p.add_argument("--device", default="auto", help="'auto', 'cpu', 'cuda', ...")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true",
                   help="hide the progress bar (shown only when stderr is a terminal)")
    p.add_argument("--quick", action="store_true",
                   help="a tiny run in seconds: " + " ".join(
                       f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items()))
    if p.parse_known_args(argv)[0].quick:
        p.set_defaults(**QUICK)
    return p.parse_args(argv)


def main(argv=None) -> dict:
    """Train, evaluate on held-out problems, save the figure; returns the scores."""
    from tqdm.auto import tqdm

    args = parse_args(argv)
    device = pick_device(args.device)
    start = time.perf_counter()
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    train = make_problems(args.train_size, gen, device=device)
    test = make_problems(args.test_size, gen, device=device)
    model = PathNet(args.interior, args.hidden).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps)
    before = evaluate(model, test)
    history: dict[str, list[float]] = {"total": [], "length": [], "obstacle": []}
    for _ in (bar := tqdm(range(args.steps), disable=True if args.no_progress else None,
                           desc="PathNet")):
        idx = torch.randint(0, args.train_size, (args.batch,), generator=gen)
        batch = rotate(train[idx.to(device)], gen)
        terms = losses(model, batch)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        opt.step()
        sched.step()
        for key in history:
            history[key].append(float(terms[key].detach()))
        bar.set_postfix(loss=f"{history['total'][-1]:.3f}")
    after = evaluate(model, test)
    result = {"device": str(device), "seconds": time.perf_counter() - start,
              "loss_start": history["total"][0], "loss_final": history["total"][-1],
              "clear_before": before["clear"], "clear_after": after["clear"],
              "length_ratio": after["length_ratio"], "worst_gap": after["worst_gap"]}
    if args.output:
        plot(Path(args.output), model, test, history)
        result["figure"] = str(args.output)
    print(f"[{device}] {args.steps} steps of {args.batch} problems in {result['seconds']:.1f} s")
    print(f"held-out problems clear of the obstacle: {before['clear']:.0%} before training "
          f"(straight lines), {after['clear']:.0%} after")
    print(f"learned length / shortest possible length: {after['length_ratio']:.3f} on average")
    if "figure" in result:
        print(f"figure saved to {result['figure']}")
    return result


if __name__ == "__main__":
    main()
