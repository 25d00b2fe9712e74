"""A short simulated drive and the shipped tiny models, for the evaluation tests."""

from __future__ import annotations

from pathlib import Path

import pytest

#: Frames of the drive: long enough for a fitted usage of 20 % to mean something (12 gaps).
FRAMES = 61


@pytest.fixture(scope="session")
def sim_root(tmp_path_factory) -> Path:
    """One simulated 61-frame drive (sequence ``00``) at the tiny models' 64x208."""
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("sim")
    simulate(root, names=["00"], frames=FRAMES, resolution=(64, 208), seed=21)
    return root


@pytest.fixture(scope="session")
def sim_drive(sim_root):
    """The drive as a :class:`vsvio.data.sequence.Sequence`."""
    from vsvio.evaluate import load_dataset

    return load_dataset("kitti", sim_root, ["00"]).sequences["00"]


@pytest.fixture(scope="session")
def tiny_random():
    """The shipped ``sim-tiny-random`` model (VIO trained under ``random:0.221``)."""
    from vsvio.model.checkpoint import load_checkpoint
    from vsvio.model.zoo import resolve_checkpoint

    return load_checkpoint(resolve_checkpoint("sim-tiny-random"))[0]
