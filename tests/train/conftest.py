"""Simulated data shared by the training tests (made once per session, small)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

FRAMES = 80


@pytest.fixture(scope="session")
def sim_root(tmp_path_factory) -> Path:
    """Two training sequences (00, 01) and a validation sequence (02) at the tiny size."""
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("sim")
    simulate(root, names=["00", "01", "02"], frames=FRAMES, resolution=(64, 208), seed=0)
    return root


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """One torch thread: on a small shared CPU two OpenMP threads per process stall badly."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """One frame cache for every run of the session."""
    return tmp_path_factory.mktemp("cache")


def vsvio_command(*args: str) -> list[str]:
    """``python -m vsvio ARGS`` with this interpreter."""
    return [sys.executable, "-m", "vsvio", *args]


def run_env() -> dict[str, str]:
    """The test process's environment with the source tree importable."""
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[2] / "src")
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    env["OMP_NUM_THREADS"] = "1"  # see one_thread(); torchrun sets the same for its workers
    return env


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``vsvio ARGS`` in a fresh process (what a user or torchrun does)."""
    return subprocess.run(
        vsvio_command(*args), env=run_env(), capture_output=True, text=True, timeout=timeout
    )
