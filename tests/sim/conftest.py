"""Simulated sequences shared by the simulator tests (written once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest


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
