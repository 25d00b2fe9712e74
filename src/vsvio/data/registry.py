"""The dataset registry: names on the command line and in configs map to loader classes.

A custom rig joins by writing the KITTI layout (``sequences/NN/image_2``, ``poses/NN.txt``,
``imus/NN.mat``) and using ``"kitti"``; a new on-disk format adds one entry here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from vsvio.data.euroc import EuRoC
from vsvio.data.kitti import KITTIOdometry
from vsvio.errors import DataError

DATASETS: dict[str, type] = {"kitti": KITTIOdometry, "euroc": EuRoC}


def build_dataset(
    name: str, root: str | os.PathLike, sequences: list[str] | None = None, **kwargs: Any
) -> KITTIOdometry | EuRoC:
    """Instantiate dataset ``name`` at ``root``.

    Args:
        name: a key of :data:`DATASETS`.
        root: dataset folder.
        sequences: names to load; all when ``None``.
        **kwargs: passed to the loader (e.g. ``require_poses=True``).

    Raises:
        DataError: for an unknown name (listing the choices) or bad data.
    """
    try:
        cls = DATASETS[name]
    except KeyError:
        raise DataError(
            f"unknown dataset {name!r}; choose one of: {', '.join(sorted(DATASETS))}"
        ) from None
    return cls(Path(root), sequences=sequences, **kwargs)
