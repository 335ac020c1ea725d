"""Example 2 trained data-parallel with torch.distributed and DistributedDataParallel.

Every process (rank) holds a replica of the path network, draws its own shard of the
training problems, computes the arc-length losses of its shard and lets DDP average the
gradients across ranks, so all replicas take the same optimiser step. Launch with torchrun::

    # one machine, two CPU processes (gloo)
    torchrun --nproc-per-node 2 examples/ddp_train.py --device cpu

    # one machine, every GPU (nccl)
    torchrun --nproc-per-node gpu examples/ddp_train.py

    # two machines: run on each, with the address of machine 0 and a free port
    torchrun --nnodes 2 --node-rank 0|1 --nproc-per-node 4 \\
        --rdzv-backend c10d --rdzv-endpoint HOST0:29500 examples/ddp_train.py

Without torchrun (no ``RANK``/``WORLD_SIZE`` in the environment) it runs as one process.

- **Rendezvous**: torchrun sets ``RANK``, ``LOCAL_RANK``, ``WORLD_SIZE``, ``MASTER_ADDR`` and
  ``MASTER_PORT``; ``init_process_group(init_method="env://")`` reads them.
- **Seeds**: the model is created under the same seed on every rank (DDP also broadcasts
  rank 0's parameters when it wraps the model); the per-rank random stream (batch order
  within the shard, augmentation) is seeded with ``seed + rank``, so ranks do not repeat
  each other's draws.
- **Sharding**: the training set is generated from the shared seed, identically on every
  rank, and ``DistributedSampler`` gives rank ``r`` a disjoint ``1/world`` of it per epoch.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler, TensorDataset

sys.path.insert(0, str(Path(__file__).resolve().parent))
from curve_generator import PathNet, evaluate, losses, make_problems, rotate  # noqa: E402


def setup(device_name: str) -> tuple[int, int, torch.device]:
    """Join the process group if launched by torchrun; return ``(rank, world, device)``."""
    distributed = "RANK" in os.environ and "WORLD_SIZE" in os.environ
    want_cuda = device_name == "cuda" or (device_name == "auto" and torch.cuda.is_available())
    local_rank = int(os.environ.get("LOCAL_RANK", 0))
    if want_cuda:
        torch.cuda.set_device(local_rank)
        device = torch.device("cuda", local_rank)
    else:
        device = torch.device("cpu")
    if distributed and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if want_cuda else "gloo", init_method="env://")
    if distributed:
        return dist.get_rank(), dist.get_world_size(), device
    return 0, 1, device


def mean_over_ranks(value: torch.Tensor, world: int) -> float:
    """The average of a scalar over all ranks (for logging; gradients are DDP's business)."""
    value = value.detach().clone()
    if world > 1:
        dist.all_reduce(value, op=dist.ReduceOp.SUM)
        value = value / world
    return float(value)


def flat_parameters(model: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1).cpu() for p in model.parameters()])


#: ``--quick``: a tiny run of the same code path, in seconds, for tests and a first look;
#: options given explicitly still override it.
QUICK = {"train_size": 64, "test_size": 16, "batch": 16, "steps": 30}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--train-size", type=int, default=4096, help="training problems (all ranks)")
    p.add_argument("--test-size", type=int, default=512)
    p.add_argument("--batch", type=int, default=64, help="problems per step on each rank")
    p.add_argument("--steps", type=int, default=400, help="optimisation steps")
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--output", default="ddp_run",
                   help="folder for the checkpoint and per-rank summaries ('' to skip)")
    p.add_argument("--device", default="auto", help="'auto', 'cpu' (gloo) or 'cuda' (nccl)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--quick", action="store_true",
                   help="a tiny run in seconds: " + " ".join(
                       f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items()))
    if p.parse_known_args(argv)[0].quick:
        p.set_defaults(**QUICK)
    return p.parse_args(argv)


def main(argv=None) -> dict:
    from tqdm.auto import tqdm

    args = parse_args(argv)
    rank, world, device = setup(args.device)
    start = time.perf_counter()

    # The same data and the same initial model on every rank ...
    torch.manual_seed(args.seed)
    shared = torch.Generator().manual_seed(args.seed)
    train = make_problems(args.train_size, shared)
    test = make_problems(args.test_size, shared, device=device)
    model = PathNet().to(device)
    ddp = DistributedDataParallel(model) if world > 1 else model
    # ... and a different random stream per rank.
    own = torch.Generator().manual_seed(args.seed + rank)
    sampler = DistributedSampler(TensorDataset(train), num_replicas=world, rank=rank,
                                 shuffle=True, seed=args.seed, drop_last=True)
    loader = DataLoader(TensorDataset(train), batch_size=args.batch, sampler=sampler,
                        drop_last=True)
    opt = torch.optim.Adam(ddp.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps)

    history: list[float] = []
    first_batch = None
    bar = tqdm(total=args.steps, desc=f"DDP x{world}",
               disable=True if args.no_progress or rank != 0 else None)
    step, epoch = 0, 0
    while step < args.steps:
        sampler.set_epoch(epoch)
        for (batch,) in loader:
            if step == args.steps:
                break
            batch = rotate(batch, own).to(device)
            if first_batch is None:
                first_batch = float(batch.sum())     # each rank's own data (a checksum)
            terms = losses(ddp, batch)
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()          # DDP averages the gradients over the ranks
            opt.step()
            sched.step()
            history.append(mean_over_ranks(terms["total"], world))
            bar.update()
            bar.set_postfix(loss=f"{history[-1]:.3f}")
            step += 1
        epoch += 1
    bar.close()

    scores = evaluate(model, test)
    result = {"rank": rank, "world_size": world, "device": str(device),
              "seconds": time.perf_counter() - start, "loss_start": history[0],
              "loss_final": history[-1], "clear_after": scores["clear"],
              "length_ratio": scores["length_ratio"], "shard_size": len(sampler),
              "first_batch_checksum": first_batch}
    if args.output:
        folder = Path(args.output)
        folder.mkdir(parents=True, exist_ok=True)
        torch.save(flat_parameters(model), folder / f"parameters_rank{rank}.pt")
        (folder / f"summary_rank{rank}.json").write_text(json.dumps(result, indent=1))
        if rank == 0:
            torch.save(model.state_dict(), folder / "pathnet.pt")
    if rank == 0:
        print(f"[{world} x {device}] {args.steps} steps, {args.batch} problems per rank per "
              f"step, in {result['seconds']:.1f} s")
        print(f"loss {result['loss_start']:.3f} -> {result['loss_final']:.3f}; held-out "
              f"problems clear of the obstacle: {scores['clear']:.0%}; length / shortest: "
              f"{scores['length_ratio']:.3f}")
    if world > 1:
        dist.barrier()
        dist.destroy_process_group()
    return result


if __name__ == "__main__":
    main()
