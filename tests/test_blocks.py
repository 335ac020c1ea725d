"""Large evaluations run in blocks (see ``torcharc._math.blocks``); blocks change no result."""

from __future__ import annotations

import torch

import torcharc
import torcharc._math
from torcharc.arclength.gauss import interval_lengths


def _curves() -> torcharc.CatmullRom:
    g = torch.Generator().manual_seed(4)
    return torcharc.CatmullRom(torch.randn(5, 7, 3, generator=g, dtype=torch.float64))


def test_block_sizes():
    assert torcharc._math.blocks(100, 1, 8) == 100                      # small: one block
    assert torcharc._math.blocks(10**6, 1024, 64) == 128                # 8 MB / (1024·64 B)
    assert torcharc._math.blocks(10**6, 10**6, 64) == 64                # never below 64


def test_gauss_legendre_in_blocks(monkeypatch):
    c = _curves()
    lo = torch.linspace(0, 1, 301, dtype=torch.float64)[:-1].expand(5, -1)
    hi = lo + 1 / 300
    whole = interval_lengths(c, lo, hi, 6)
    monkeypatch.setattr(torcharc._math, "BLOCK_BYTES", 1)
    torch.testing.assert_close(interval_lengths(c, lo, hi, 6), whole, rtol=0, atol=0)


def test_newton_in_blocks(monkeypatch):
    c = _curves()
    u = torch.linspace(0, 1, 1001, dtype=torch.float64)
    table = torcharc.ArcLengthTable(c, tol=1e-6)
    whole = torcharc.invert(c, u, method="newton", normalized=True, table=table)
    monkeypatch.setattr(torcharc._math, "BLOCK_BYTES", 1)
    blocked = torcharc.invert(c, u, method="newton", normalized=True, table=table)
    torch.testing.assert_close(blocked, whole, rtol=0, atol=0)
