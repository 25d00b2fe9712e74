"""Small KITTI-layout datasets written by code, for the datasets tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from helpers.kitti import write_kitti_dataset


@pytest.fixture
def kitti_root(tmp_path: Path) -> Path:
    """Two sequences, 24 frames of 24×40 each."""
    return write_kitti_dataset(tmp_path / "kitti", names=("00", "01"))


@pytest.fixture(scope="session")
def sim_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Simulator output (KITTI layout, noisy IMU, 64×208): one sequence of 40 frames."""
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("sim") / "kitti"
    simulate(root, names=["00"], frames=40, resolution=(64, 208), seed=0)
    return root


@pytest.fixture(scope="session")
def sim04_exact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Noise-free simulator drive as odometry sequence 04 (271 frames, tiny images)."""
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("sim04") / "kitti"
    simulate(root, names=["04"], frames=271, resolution=(16, 32), seed=1, noise=False)
    return root
