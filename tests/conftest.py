"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """``../shared/data`` beside the checkout (override with ``VSVIO_SHARED_DATA``)."""
    return Path(os.environ.get("VSVIO_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


@pytest.fixture(autouse=True, scope="session")
def _export_cache(tmp_path_factory):
    """The suite caches its ONNX exports in a folder of its own, not the user's ~/.cache."""
    os.environ["VSVIO_CACHE"] = str(tmp_path_factory.mktemp("vsvio-cache"))


@pytest.fixture
def restore_vsvio_logging():
    """CLI commands install their log handler for the process; later tests must not see it."""
    import logging

    package = logging.getLogger("vsvio")
    handlers, level = list(package.handlers), package.level
    yield
    package.handlers[:] = handlers
    package.setLevel(level)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The reference data folder; tests that need it skip cleanly on a user's fresh clone."""
    path = shared_data_dir()
    if not (path / "README.md").exists():
        pytest.skip(f"reference data not found at {path} (see ../shared/data/README.md)")
    return path


@pytest.fixture
def one_thread():
    """Torch on one thread for the test: on a shared 2-core machine two threads make
    millisecond-sized ops about ten times slower (thread hand-off dominates)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
