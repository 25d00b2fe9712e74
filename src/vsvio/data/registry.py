"""The dataset registry: names on the command line and in configs map to loader classes.

A custom rig joins by writing the KITTI layout (``sequences/NN/image_2``, ``poses/NN.txt``,
``imus/NN.mat``) and using ``"kitti"`` (``vsvio import-bag`` writes it from a ROS bag); a
new on-disk format adds one entry here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from vsvio.data.euroc import EuRoC
from vsvio.data.kitti import KITTIOdometry
from vsvio.data.tumvi import TUMVI
from vsvio.errors import DataError

DATASETS: dict[str, type] = {"kitti": KITTIOdometry, "euroc": EuRoC, "tumvi": TUMVI}


def build_dataset(
    name: str,
    root: str | os.PathLike,
    sequences: list[str] | None = None,
    imu_frame: str = "imu",
    **kwargs: Any,
) -> KITTIOdometry | EuRoC:
    """Instantiate dataset ``name`` at ``root``.

    Args:
        name: a key of :data:`DATASETS`.
        root: dataset folder.
        sequences: names to load; all when ``None``.
        imu_frame: ``"imu"`` keeps the IMU as stored; ``"vehicle"`` rotates it into KITTI's
            x-forward, y-left, z-up convention through each sequence's ``T_cam_imu``
            (:func:`vsvio.data.extrinsics.sequence_in_frame`).
        **kwargs: passed to the loader (e.g. ``require_poses=True``).

    Raises:
        DataError: for an unknown name (listing the choices) or bad data.
    """
    from vsvio.data.extrinsics import ImuFrame, parse_imu_frame, sequence_in_frame

    try:
        cls = DATASETS[name]
    except KeyError:
        import difflib

        near = difflib.get_close_matches(str(name), list(DATASETS), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise DataError(
            f"unknown dataset {name!r}{hint} (choose one of: {', '.join(sorted(DATASETS))})"
        ) from None
    frame = parse_imu_frame(imu_frame)
    dataset = cls(Path(root), sequences=sequences, **kwargs)
    if frame is not ImuFrame.IMU:
        dataset.sequences = {n: sequence_in_frame(s, frame) for n, s in dataset.sequences.items()}
    return dataset


def list_sequences(name: str, root: str | os.PathLike) -> list[str] | None:
    """The sequence names a dataset at ``root`` holds (``None`` if its loader cannot say).

    Raises:
        DataError: an unknown dataset name, or a root that is not such a dataset.
    """
    build = DATASETS.get(name)
    if build is None:
        build_dataset(name, root)  # raises the unknown-name error with its suggestion
    discover = getattr(build, "discover", None)
    return None if discover is None else list(discover(Path(root)))
