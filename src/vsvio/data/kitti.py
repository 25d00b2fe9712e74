"""KITTI odometry layout, for the real release and for the simulator's output alike.

::

    ROOT/sequences/NN/image_2/000000.png …   RGB PNG
    ROOT/sequences/NN/times.txt              optional; one float (s) a line
    ROOT/sequences/NN/calib.txt              optional; "P0: 12 floats" … "Tr: 12 floats"
    ROOT/poses/NN.txt                        optional; KITTI 12 columns, camera (P2) poses
    ROOT/imus/NN.mat                         key imu_data_interp, (10(N-1)+1, 6) float64

A custom rig joins vsvio by writing this layout (see the README).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from vsvio.conventions import FRAME_PERIOD_S, IMU_PER_FRAME, imu_samples
from vsvio.data.imu_io import read_imu_mat
from vsvio.data.sequence import Sequence, SequenceSet
from vsvio.errors import DataError, TrajectoryFormatError

logger = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png",)


def read_times(path: Path) -> np.ndarray:
    """``times.txt`` → ``(N,)`` seconds; non-finite or decreasing values are errors."""
    try:
        times = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: cannot read timestamps ({exc})") from None
    if times.ndim != 1:
        raise DataError(f"{path}: expected one timestamp a line")
    if not np.isfinite(times).all():
        line = int(np.argmin(np.isfinite(times))) + 1
        raise DataError(f"{path}:{line}: non-finite timestamp")
    steps = np.diff(times)
    if (steps <= 0).any():
        line = int(np.argmax(steps <= 0)) + 2
        raise DataError(f"{path}:{line}: timestamps do not increase")
    return times


def read_calib(path: Path) -> dict[str, np.ndarray]:
    """``calib.txt`` → ``{"P0": (3, 4), …, "Tr": (3, 4)}``."""
    calib: dict[str, np.ndarray] = {}
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise DataError(f"{path}: cannot read calibration ({exc})") from None
    for line_no, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        try:
            values = np.array([float(v) for v in rest.split()])
        except ValueError:
            raise DataError(f"{path}:{line_no}: not a number in {line.strip()!r}") from None
        if not sep or values.size != 12 or not np.isfinite(values).all():
            raise DataError(f"{path}:{line_no}: expected 'NAME: 12 finite numbers'")
        calib[key.strip()] = values.reshape(3, 4)
    return calib


def load_kitti_sequence(
    root: Path, name: str, require_poses: bool = False, require_images: bool = True
) -> Sequence:
    """Load and validate one sequence of the KITTI layout.

    Args:
        root: dataset root (holding ``sequences/``, ``poses/``, ``imus/``).
        name: sequence name, e.g. ``"00"``.
        require_poses: a missing ``poses/NN.txt`` is an error (training) rather than ``None``
            (inference).
        require_images: ``False`` allows IMU/pose-only data (no ``image_2`` folder).

    Raises:
        DataError: naming the file for every inconsistency (counts, non-finite values,
            missing files).
    """
    root = Path(root)
    seq_dir = root / "sequences" / name
    image_dir = seq_dir / "image_2"
    imu_path = root / "imus" / f"{name}.mat"
    pose_path = root / "poses" / f"{name}.txt"

    image_paths: list[Path] = []
    if image_dir.is_dir():
        with os.scandir(image_dir) as entries:
            image_paths = sorted(
                Path(e.path) for e in entries if e.name.lower().endswith(IMAGE_SUFFIXES)
            )
        if not image_paths:
            raise DataError(f"{image_dir}: no PNG images")
    elif require_images:
        raise DataError(f"{image_dir}: image folder is missing")

    if not imu_path.exists():
        raise DataError(f"{imu_path}: no IMU file (build it from KITTI raw with `vsvio kitti-imu`)")
    imu = read_imu_mat(imu_path)
    if (len(imu) - 1) % IMU_PER_FRAME:
        raise DataError(
            f"{imu_path}: {len(imu)} IMU rows; expected 10(N-1)+1 (10 samples per frame gap)"
        )
    n_imu = (len(imu) - 1) // IMU_PER_FRAME + 1

    poses = None
    if pose_path.exists():
        try:
            poses = _read_poses(pose_path)
        except TrajectoryFormatError as exc:
            raise DataError(str(exc)) from None
    elif require_poses:
        raise DataError(f"{pose_path}: no ground-truth pose file")

    n = len(image_paths) if image_paths else (len(poses) if poses is not None else n_imu)
    if image_paths and poses is not None and len(poses) != n:
        raise DataError(f"{pose_path}: {len(poses)} poses, but {image_dir} has {n} images")
    if n_imu != n:
        source = f"{image_dir} has {n} images" if image_paths else f"{pose_path} has {n} poses"
        raise DataError(
            f"{imu_path}: {len(imu)} IMU rows fit {n_imu} frames, but {source} "
            f"(expected {imu_samples(n)} rows)"
        )

    times_path = seq_dir / "times.txt"
    if times_path.exists():
        timestamps = read_times(times_path)
        if len(timestamps) != n:
            raise DataError(f"{times_path}: {len(timestamps)} timestamps for {n} frames")
    else:
        timestamps = FRAME_PERIOD_S * np.arange(n)  # KITTI's 10 Hz
    calib_path = seq_dir / "calib.txt"
    calib = read_calib(calib_path) if calib_path.exists() else {}
    return Sequence(name, image_paths, imu, timestamps, poses, calib)


def _read_poses(path: Path) -> np.ndarray:
    from vsvio.trajectory_io import read_kitti

    return read_kitti(path)


def discover_sequences(root: Path) -> list[str]:
    """Sequence names under ``root/sequences`` (or, for IMU/pose-only data, ``root/imus``)."""
    root = Path(root)
    if (root / "sequences").is_dir():
        names = sorted(p.name for p in (root / "sequences").iterdir() if p.is_dir())
    elif (root / "imus").is_dir():
        names = sorted(p.stem for p in (root / "imus").glob("*.mat"))
    else:
        raise DataError(f"{root}: not a KITTI-layout dataset (no sequences/ or imus/ folder)")
    if not names:
        raise DataError(f"{root}: no sequences found")
    return names


class KITTIOdometry(SequenceSet):
    """A KITTI-layout dataset: ``.sequences`` maps names to validated :class:`Sequence` s.

    Args:
        root: dataset root.
        sequences: names to load (all found when ``None``).
        require_poses: every sequence must have ground truth.
        require_images: ``False`` allows IMU/pose-only sequences (e.g. the reference GT).
        verify_images: decode every PNG now (catches truncated files). Off by default: a
            full decode of real KITTI takes minutes; ``vsvio data check`` does it, and every
            later decode (cache build, streaming) raises a :class:`DataError` naming the file.
    """

    name = "kitti"

    def __init__(
        self,
        root: str | os.PathLike,
        sequences: list[str] | None = None,
        require_poses: bool = False,
        require_images: bool = True,
        verify_images: bool = False,
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(f"{self.root}: dataset folder does not exist")
        names = discover_sequences(self.root) if sequences is None else list(sequences)
        self.sequences: dict[str, Sequence] = {
            n: load_kitti_sequence(self.root, n, require_poses, require_images) for n in names
        }
        if verify_images:
            self.verify_images()
        logger.info("loaded %d KITTI sequence(s) from %s", len(self.sequences), self.root)
