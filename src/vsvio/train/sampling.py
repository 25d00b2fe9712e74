"""The epoch's window order: a function of ``(seed, epoch)`` that can start mid-epoch.

Resuming exactly needs the order of an interrupted epoch to replay identically, and to
skip the windows already trained on. ``DistributedSampler`` already derives its shuffle
from ``seed + epoch`` and shards by rank; this subclass adds rotation-balanced weighted
draws (what ``WeightedRandomSampler`` does, which cannot shard) and a start offset.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Dataset, DistributedSampler


class EpochSampler(DistributedSampler):
    """Deterministic, shardable, resumable sampler.

    Args:
        dataset: the window dataset (only its length is used).
        num_replicas: world size.
        rank: this process's rank.
        seed: run seed; the order of epoch ``e`` depends only on ``(seed, e)``.
        weights: optional ``(len(dataset),)`` non-negative sampling weights; draws are then
            with replacement, ``len(dataset)`` per epoch, as ``WeightedRandomSampler`` does.
    """

    def __init__(
        self,
        dataset: Dataset,
        num_replicas: int = 1,
        rank: int = 0,
        seed: int = 0,
        weights: np.ndarray | None = None,
    ) -> None:
        super().__init__(dataset, num_replicas=num_replicas, rank=rank, shuffle=True, seed=seed)
        self.weights = None if weights is None else torch.as_tensor(weights, dtype=torch.double)
        self.start = 0

    def set_start(self, start: int) -> None:
        """Skip the first ``start`` indices of this rank's order in the current epoch."""
        self.start = int(start)

    def epoch_order(self) -> list[int]:
        """This rank's full index order for the current epoch (before ``start``)."""
        if self.weights is None:
            return list(super().__iter__())
        generator = torch.Generator()
        generator.manual_seed(self.seed + self.epoch)
        drawn = torch.multinomial(
            self.weights, self.total_size, replacement=True, generator=generator
        ).tolist()
        return drawn[self.rank : self.total_size : self.num_replicas]

    def __iter__(self) -> Iterator[int]:
        return iter(self.epoch_order()[self.start :])

    def __len__(self) -> int:
        return max(0, self.num_samples - self.start)
