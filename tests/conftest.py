"""Shared fixtures: dtypes, devices and the per-dtype tolerance table."""

from __future__ import annotations

import pytest
import torch

CUDA = torch.cuda.is_available()

#: Tolerances for comparisons against closed forms, by dtype (``rtol``, ``atol``).
TOLERANCES = {
    torch.float32: {"rtol": 1e-5, "atol": 1e-5},
    torch.float64: {"rtol": 1e-12, "atol": 1e-12},
}

DTYPES = [pytest.param(torch.float32, id="float32"), pytest.param(torch.float64, id="float64")]

#: "cpu", plus "cuda" which runs when a GPU is present and is skipped otherwise.
DEVICES = [
    pytest.param("cpu", id="cpu"),
    pytest.param("cuda", id="cuda", marks=[
        pytest.mark.cuda, pytest.mark.skipif(not CUDA, reason="needs a CUDA device")]),
]


@pytest.fixture(params=DTYPES)
def dtype(request) -> torch.dtype:
    """Each floating dtype torcharc supports."""
    return request.param


@pytest.fixture(params=DEVICES)
def device(request) -> torch.device:
    """Each available device."""
    return torch.device(request.param)


@pytest.fixture
def tol(dtype) -> dict:
    """``rtol``/``atol`` for ``torch.testing.assert_close`` at the current ``dtype``."""
    return TOLERANCES[dtype]


@pytest.fixture
def tolerances() -> dict:
    """The whole tolerance table, keyed by dtype."""
    return TOLERANCES
