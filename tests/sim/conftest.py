"""Simulated sequences shared by the simulator tests (written once per session)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation


@pytest.fixture(scope="session")
def exact_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A noise-free 50-frame sequence at 96×320 with depth and flow (geometry, layout, flow)."""
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("sim_exact") / "kitti"
    simulate(
        root,
        names=["00"],
        frames=50,
        resolution=(96, 320),
        seed=7,
        noise=False,
        depth=True,
        flow=True,
        diversity=True,  # geometry and flow must hold whatever the style
    )
    return root


@pytest.fixture
def circle_poses():
    """``(frames, metres_per_frame, radians_per_frame) -> (frames, 4, 4)``: KITTI camera
    poses (z forward, y down) on a circle in the ground plane, exactly."""

    def make(frames: int, metres_per_frame: float, radians_per_frame: float) -> np.ndarray:
        heading = np.arange(frames) * radians_per_frame
        radius = metres_per_frame / radians_per_frame
        poses = np.tile(np.eye(4), (frames, 1, 1))
        poses[:, :3, :3] = Rotation.from_rotvec(np.outer(heading, [0.0, 1.0, 0.0])).as_matrix()
        poses[:, 0, 3] = radius * (1.0 - np.cos(heading))
        poses[:, 2, 3] = radius * np.sin(heading)
        return poses

    return make
