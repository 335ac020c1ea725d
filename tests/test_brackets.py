"""The table's bracket search: the merge for evenly spaced shared targets is ``searchsorted``."""

from __future__ import annotations

import pytest
import torch

import torcharc
from torcharc.arclength.brackets import bracket


def _merged(monkeypatch, *args, fn=bracket, **kwargs):
    """``fn(*args, **kwargs)``, failing if the bracket search fell back to the plain one."""
    def plain(*a, **k):
        raise AssertionError("the merge fell back to searchsorted")

    with monkeypatch.context() as m:
        m.setattr(torch, "searchsorted", plain)
        return fn(*args, **kwargs)


def _rows(B: int, K: int, dtype, *, seed: int, duplicates: bool = False) -> torch.Tensor:
    """Sorted rows of knots in ``[0, L_b]`` bunched towards 0 (as at a slow point)."""
    g = torch.Generator().manual_seed(seed)
    keys = torch.rand(B, K, generator=g, dtype=torch.float64) ** 3
    if duplicates:
        keys[:, K // 3: K // 2] = keys[:, K // 3: K // 3 + 1]       # a run of equal knots
    return keys.sort(-1).values.to(dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("N", [20_000, 100_001])
@pytest.mark.parametrize("duplicates", [False, True])
def test_merge_equals_searchsorted(dtype, N, duplicates, monkeypatch):
    B, K = 3, 700
    L = torch.tensor([1.0, 3.7, 1e-3], dtype=dtype)
    keys = _rows(B, K, dtype, seed=N, duplicates=duplicates) * L.unsqueeze(-1)
    u = torch.linspace(0, 1, N, dtype=dtype)
    x = u * L.unsqueeze(-1)
    # Queries landing exactly on knots are where an off-by-one would show.
    keys[:, ::50] = x[:, 7 : 7 + 50 * keys[:, ::50].shape[-1] : 50][:, : keys[:, ::50].shape[-1]]
    keys = keys.sort(-1).values
    want = torch.searchsorted(keys, x, right=True)
    got = _merged(monkeypatch, keys, x, u, L)
    assert got.dtype == torch.long
    assert torch.equal(got, want)


def test_merge_with_absolute_targets_and_clamping(monkeypatch):
    """Shared distances past some curves' lengths are clamped per curve, as the table does."""
    dtype = torch.float64
    L = torch.tensor([0.5, 2.0], dtype=dtype)
    keys = _rows(2, 300, dtype, seed=1) * L.unsqueeze(-1)
    s = torch.linspace(0, 2.0, 30_000, dtype=dtype)
    x = torch.minimum(s.expand(2, -1), L.unsqueeze(-1))
    want = torch.searchsorted(keys, x.contiguous(), right=True)
    assert torch.equal(_merged(monkeypatch, keys, x, s), want)


def test_uneven_or_unsorted_guides_use_the_plain_search():
    dtype = torch.float64
    keys = _rows(2, 100, dtype, seed=2)
    u = torch.linspace(0, 1, 20_000, dtype=dtype) ** 2                 # sorted, not even
    x = u.expand(2, -1)
    assert torch.equal(bracket(keys, x, u), torch.searchsorted(keys, x.contiguous(), right=True))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_table_lookup_is_the_same_on_both_paths(dtype, monkeypatch):
    """``t_of_s`` on shared evenly spaced targets equals the per-curve (searchsorted) path."""
    torch.manual_seed(0)
    c = torcharc.Bezier(torch.randn(8, 4, 3, dtype=dtype))
    table = torcharc.ArcLengthTable(c)
    u = torch.linspace(0, 1, 4001, dtype=dtype)
    fast = _merged(monkeypatch, u, fn=table.t_of_s, normalized=True)
    per_curve = table.t_of_s(u.expand(8, -1).clone(), normalized=True)
    assert torch.equal(fast, per_curve)
    s = torch.linspace(0, float(table.length.max()), 4001, dtype=dtype)
    assert torch.equal(table.t_of_s(s), table.t_of_s(s.expand(8, -1).clone()))
    t = torch.linspace(0, 1, 4001, dtype=dtype)
    assert torch.equal(table.s_of_t(t), table.s_of_t(t.expand(8, -1).clone()))


def test_a_slice_of_an_even_grid_merges(monkeypatch):
    dtype = torch.float64
    keys = _rows(2, 300, dtype, seed=3)
    u = torch.linspace(0, 1, 40_001, dtype=dtype)[10_000:30_000]
    x = u.expand(2, -1)
    want = torch.searchsorted(keys, x.contiguous(), right=True)
    assert torch.equal(_merged(monkeypatch, keys, x, u), want)


@pytest.mark.parametrize("shared", [True, False])
def test_lookups_in_blocks_equal_one_lookup(monkeypatch, shared):
    """Large lookups go in blocks; small blocks (forced here) give the very same result."""
    import torcharc._math

    torch.manual_seed(1)
    c = torcharc.CatmullRom(torch.randn(3, 6, 2, dtype=torch.float64))
    table = torcharc.ArcLengthTable(c)
    u = torch.linspace(0, 1, 30_001, dtype=torch.float64)
    u = u if shared else u.expand(3, -1).clone()
    whole = table.t_of_s(u, normalized=True)
    monkeypatch.setattr(torcharc._math, "BLOCK_BYTES", 1 << 10)
    assert table._block(whole) < whole.shape[-1]                  # it really is blocked
    assert torch.equal(table.t_of_s(u, normalized=True), whole)
