"""A data set that holds a curve, for DataLoader workers started with ``spawn`` (which
rebuild the data set by unpickling it in a fresh interpreter, so it must live in an
importable module)."""

from __future__ import annotations

import torch

import torcharc


class CurveSamples(torch.utils.data.Dataset):
    """Item ``i``: ``n`` constant-speed samples of curve ``i`` of each batch held (ragged
    batches and rectangular ones alike, all of one batch size)."""

    def __init__(self, *curves, n: int = 8) -> None:
        self.curves, self.n = curves, n

    def __len__(self) -> int:
        return self.curves[0].batch_shape[0]

    def __getitem__(self, i: int) -> tuple[torch.Tensor, ...]:
        return tuple(torcharc.sample_constant_speed(c, self.n).points[i] for c in self.curves)
