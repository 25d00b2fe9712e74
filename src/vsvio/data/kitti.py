"""KITTI odometry layout, for the real release and for the simulator's output alike.

::

    ROOT/sequences/NN/image_2/000000.png …   RGB PNG, numbered 0…N-1, one size and mode
    ROOT/sequences/NN/times.txt              one float (s) a line, evenly spaced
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
from vsvio.data.image_files import check_headers, list_frames
from vsvio.data.imu_io import read_imu_mat
from vsvio.data.sequence import Sequence, SequenceSet
from vsvio.data.text_io import read_text
from vsvio.errors import DataError, TrajectoryFormatError

logger = logging.getLogger(__name__)


def sequence_paths(root: str | os.PathLike, name: str) -> dict[str, Path]:
    """Where sequence ``name`` of a KITTI-layout ``root`` lives: ``sequence`` (its folder),
    ``poses`` and ``imu``; what the reader, the importer and the simulator agree on."""
    root = Path(root)
    return {
        "sequence": root / "sequences" / name,
        "poses": root / "poses" / f"{name}.txt",
        "imu": root / "imus" / f"{name}.mat",
    }


SPACING_TOLERANCE = 0.5  # a frame gap may differ from the median gap by at most 50 %


def read_times(path: Path) -> np.ndarray:
    """``times.txt`` → ``(N,)`` seconds, one number a line (blank lines skipped).

    Raises:
        DataError: naming the file and line of a value that is not a finite number, of
            timestamps that do not increase, or of a gap unlike the others (see
            :func:`check_frame_spacing`).
    """
    text = read_text(path, "timestamps")
    values: list[float] = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 1:
            raise DataError(f"{path}:{line_no}: expected one timestamp a line, found {len(fields)}")
        try:
            value = float(fields[0])
        except ValueError:
            raise DataError(f"{path}:{line_no}: not a number: {fields[0][:40]!r}") from None
        if not np.isfinite(value):
            raise DataError(f"{path}:{line_no}: non-finite timestamp")
        if values and value <= values[-1]:
            raise DataError(f"{path}:{line_no}: timestamps do not increase")
        values.append(value)
    if not values:
        raise DataError(f"{path}: no timestamps")
    times = np.asarray(values, dtype=np.float64)
    check_frame_spacing(times, str(path))
    return times


def check_frame_spacing(times: np.ndarray, source: str) -> None:
    """Refuse frame gaps outside ``SPACING_TOLERANCE`` of the median gap.

    The model sees one frame gap per IMU window and was trained at one frame rate; a gap
    twice the others (a dropped frame) or half of them (a repeated one) is a different
    motion under the same window.

    Raises:
        DataError: naming ``source`` and the first frame whose gap is off.
    """
    gaps = np.diff(np.asarray(times, dtype=np.float64))
    if gaps.size < 2:
        return
    median = float(np.median(gaps))
    lo, hi = (1 - SPACING_TOLERANCE) * median, (1 + SPACING_TOLERANCE) * median
    bad = np.flatnonzero((gaps < lo) | (gaps > hi))
    if bad.size:
        k = int(bad[0]) + 1
        raise DataError(
            f"{source}: frame {k} comes {gaps[k - 1]:.4g} s after frame {k - 1}, but the "
            f"median gap is {median:.4g} s; frames must be evenly spaced (a dropped or "
            "repeated frame?)"
        )


def read_calib(path: Path) -> dict[str, np.ndarray]:
    """``calib.txt`` → ``{"P0": (3, 4), …, "Tr": (3, 4)}``.

    Raises:
        DataError: naming the file and line of a malformed entry or a repeated name.
    """
    calib: dict[str, np.ndarray] = {}
    lines = read_text(path, "calibration").splitlines()
    first_line: dict[str, int] = {}
    for line_no, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        key = key.strip()
        try:
            values = np.array([float(v) for v in rest.split()])
        except ValueError:
            raise DataError(f"{path}:{line_no}: not a number in {line.strip()[:60]!r}") from None
        if not sep or not key or values.size != 12 or not np.isfinite(values).all():
            raise DataError(f"{path}:{line_no}: expected 'NAME: 12 finite numbers'")
        if key in calib:
            raise DataError(
                f"{path}:{line_no}: {key} is given twice (first on line {first_line[key]})"
            )
        calib[key] = values.reshape(3, 4)
        first_line[key] = line_no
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
    paths = sequence_paths(root, name)
    seq_dir, imu_path, pose_path = paths["sequence"], paths["imu"], paths["poses"]
    image_dir = seq_dir / "image_2"

    image_paths: list[Path] = []
    if image_dir.is_dir():
        image_paths = list_frames(image_dir)
        check_headers(image_paths)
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
    measured = True
    if times_path.exists():
        timestamps = read_times(times_path)
        if len(timestamps) != n:
            raise DataError(f"{times_path}: {len(timestamps)} timestamps for {n} frames")
    elif image_paths:
        # Invented times would be reported as a duration and written into TUM files.
        raise DataError(
            f"{times_path}: missing; a sequence with images needs one timestamp (s) per frame"
        )
    else:
        # IMU/pose-only data (no sequence folder): KITTI's 10 Hz, flagged as assumed
        timestamps, measured = FRAME_PERIOD_S * np.arange(n), False
        logger.info("sequence %s: no %s; frame times assumed at 10 Hz", name, times_path)
    calib_path = seq_dir / "calib.txt"
    calib = read_calib(calib_path) if calib_path.exists() else {}
    return Sequence(name, image_paths, imu, timestamps, poses, calib, times_measured=measured)


def _read_poses(path: Path) -> np.ndarray:
    from vsvio.trajectory_io import read_kitti

    return read_kitti(path)


def discover_sequences(root: Path) -> list[str]:
    """Sequence names under ``root/sequences`` (or, for IMU/pose-only data, ``root/imus``)."""
    root = Path(root)
    if (root / "sequences").is_dir():
        # hidden folders are interrupted writes (``.NN.partial-*``), never sequences
        names = sorted(
            p.name for p in (root / "sequences").iterdir() if p.is_dir() and p.name[0] != "."
        )
    elif (root / "imus").is_dir():
        names = sorted(p.stem for p in (root / "imus").glob("*.mat") if p.name[0] != ".")
    else:
        from vsvio.data.detect import layout_hint

        raise DataError(
            f"{root}: not a KITTI-layout dataset (no sequences/ or imus/ folder)"
            + layout_hint(root, "kitti")
        )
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
        found = discover_sequences(self.root)
        names = found if sequences is None else list(sequences)
        for n in names:
            if n not in found and not (
                not require_images and sequence_paths(self.root, n)["imu"].is_file()
            ):
                raise DataError(
                    f"{self.root}: no sequence {n!r}; the dataset has {', '.join(found)}"
                )
        self.sequences: dict[str, Sequence] = {
            n: load_kitti_sequence(self.root, n, require_poses, require_images) for n in names
        }
        if verify_images:
            self.verify_images()
        logger.info("loaded %d KITTI sequence(s) from %s", len(self.sequences), self.root)

    @staticmethod
    def discover(root: str | os.PathLike) -> list[str]:
        """The names of the sequences under ``root``."""
        if not Path(root).is_dir():
            raise DataError(f"{root}: dataset folder does not exist")
        return discover_sequences(Path(root))
