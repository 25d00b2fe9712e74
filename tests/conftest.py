"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """``../shared/data`` beside the checkout (override with ``VSVIO_SHARED_DATA``)."""
    return Path(os.environ.get("VSVIO_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The reference data folder; tests that need it skip cleanly on a user's fresh clone."""
    path = shared_data_dir()
    if not (path / "README.md").exists():
        pytest.skip(f"reference data not found at {path} (see ../shared/data/README.md)")
    return path
