"""Datasets: KITTI odometry (real or simulated), EuRoC, TUM-VI, ROS bags, windows, simulator.

The public names below are imported lazily (PEP 562), so ``import vsvio.data`` stays
instant and pulls in neither torch nor scipy until a name is used.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Frame": "sequence",
    "Sequence": "sequence",
    "read_image": "sequence",
    "KITTIOdometry": "kitti",
    "EuRoC": "euroc",
    "TUMVI": "tumvi",
    "import_bag": "importer",
    "import_asl": "importer",
    "export_bag": "bag_export",
    "WindowDataset": "windows",
    "FrameCache": "cache",
    "Augment": "augment",
    "DATASETS": "registry",
    "build_dataset": "registry",
    "check_dataset": "check",
    "build_kitti_imu": "kitti_raw",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = importlib.import_module(f"vsvio.data.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'vsvio.data' has no attribute {name!r}")
