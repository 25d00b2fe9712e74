"""The epoch order: a function of (seed, epoch), sharded by rank, resumable mid-epoch."""

from __future__ import annotations

import numpy as np
import torch

from vsvio.train.sampling import EpochSampler
from vsvio.train.state import TrainerState, capture_rng, epoch_seed, restore_rng, seed_everything


class Sized(torch.utils.data.Dataset):
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> int:
        return i


def order(n=23, epoch=0, seed=0, rank=0, world=1, weights=None, start=0):
    sampler = EpochSampler(Sized(n), world, rank, seed=seed, weights=weights)
    sampler.set_epoch(epoch)
    sampler.set_start(start)
    return list(sampler)


def test_order_depends_only_on_seed_and_epoch():
    assert order(epoch=3) == order(epoch=3)
    assert order(epoch=3) != order(epoch=4)
    assert order(seed=1) != order(seed=2)
    assert sorted(order()) == list(range(23))


def test_resume_skips_the_consumed_prefix():
    full = order(epoch=2)
    assert order(epoch=2, start=8) == full[8:]
    sampler = EpochSampler(Sized(23), seed=0)
    sampler.set_start(8)
    assert len(sampler) == 15


def test_ranks_split_the_epoch():
    shards = [order(n=24, rank=r, world=2, epoch=1) for r in range(2)]
    assert len(shards[0]) == len(shards[1]) == 12
    assert sorted(shards[0] + shards[1]) == list(range(24))


def test_weighted_draws_follow_the_weights():
    weights = np.zeros(10)
    weights[[2, 7]] = 1.0
    drawn = order(n=10, weights=weights, epoch=5)
    assert len(drawn) == 10 and set(drawn) <= {2, 7}
    assert drawn == order(n=10, weights=weights, epoch=5)
    halves = [order(n=10, weights=weights, rank=r, world=2, epoch=5) for r in range(2)]
    assert sorted(halves[0] + halves[1]) == sorted(drawn)


def test_rng_round_trip_through_a_weights_only_checkpoint(tmp_path):
    seed_everything(epoch_seed(3, 1))
    state = TrainerState(rng=[capture_rng()], epoch=1, step_in_epoch=2)
    path = tmp_path / "state.pt"
    torch.save(state.to_dict(), path)
    expected = (torch.rand(3), np.random.rand(3), __import__("random").random())
    loaded = TrainerState.from_dict(torch.load(path, weights_only=True))
    seed_everything(123)
    restore_rng(loaded.rng[0])
    again = (torch.rand(3), np.random.rand(3), __import__("random").random())
    torch.testing.assert_close(again[0], expected[0])
    np.testing.assert_array_equal(again[1], expected[1])
    assert again[2] == expected[2]
    assert (loaded.epoch, loaded.step_in_epoch) == (1, 2)


def test_epoch_seeds_differ_by_epoch_and_rank():
    seeds = {epoch_seed(0, e, r) for e in range(50) for r in range(8)}
    assert len(seeds) == 400
