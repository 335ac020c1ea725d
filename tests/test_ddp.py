"""Data-parallel training of Example 2: two gloo processes on localhost, launched by torchrun."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import torch.distributed as dist

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "ddp_train.py"
TIME_LIMIT = 60


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(not dist.is_available() or not dist.is_gloo_available(),
                    reason="torch.distributed with the gloo backend is not available")
def test_two_ranks_end_identical_and_learn(tmp_path):
    port = _free_port()
    env = {k: v for k, v in os.environ.items()
           if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")}
    env.update(OMP_NUM_THREADS="1", MASTER_ADDR="127.0.0.1", PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "1",
           "--nproc-per-node", "2", "--master-addr", "127.0.0.1", "--master-port", str(port),
           str(EXAMPLE), "--device", "cpu", "--steps", "30", "--train-size", "256",
           "--test-size", "32", "--batch", "16", "--no-progress", "--output", str(tmp_path)]
    start = time.monotonic()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=TIME_LIMIT)
    elapsed = time.monotonic() - start
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert elapsed < TIME_LIMIT

    summaries = [json.loads((tmp_path / f"summary_rank{r}.json").read_text()) for r in (0, 1)]
    assert [s["rank"] for s in summaries] == [0, 1]
    assert all(s["world_size"] == 2 for s in summaries)
    # each rank trained on its own half of the data ...
    assert all(s["shard_size"] == 128 for s in summaries)
    assert summaries[0]["first_batch_checksum"] != summaries[1]["first_batch_checksum"]
    # ... yet, gradients being averaged, the replicas stay bit-for-bit identical
    params = [torch.load(tmp_path / f"parameters_rank{r}.pt") for r in (0, 1)]
    assert params[0].numel() > 1000
    assert torch.equal(params[0], params[1])
    # the logged loss is the mean over ranks, so both ranks report the same curve; it fell
    assert summaries[0]["loss_final"] == pytest.approx(summaries[1]["loss_final"], rel=1e-6)
    assert summaries[0]["loss_final"] < 0.6 * summaries[0]["loss_start"]
    assert "loss" in proc.stdout and (tmp_path / "pathnet.pt").is_file()
