"""Build KITTI odometry IMU files (``imus/NN.mat``) from the unsynced KITTI raw OXTS stream.

Inputs, for odometry sequence NN (drive and frame range from :data:`ODOMETRY_DRIVES`)::

    RAW/<date>/<drive>_extract/oxts/timestamps.txt   ~100 Hz, with dropouts
    RAW/<date>/<drive>_extract/oxts/data/*.txt       one OXTS line per sample (30 fields)
    RAW/<date>/<drive>_sync/image_02/timestamps.txt  image times; odometry frame k is
                                                    raw frame first+k

The vehicle-frame channels (KITTI raw devkit field order ``lat lon alt roll pitch yaw vn ve
vf vl vu ax ay az af al au wx wy wz …``: ``ax ay az`` are fields 11-13, ``wx wy wz`` fields
17-19) are resampled linearly in time onto the frame grid: 10 samples per frame interval,
sample 10k at image time k. Gaps in the OXTS stream are bridged by that same linear
interpolation and reported (where, how long).
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vsvio.data.frame_grid import frame_grid
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

#: odometry sequence → (raw drive, first raw frame, last raw frame), from the devkit readme.
#: Sequence 03's drive (2011_09_26_drive_0067) is not in the public raw release.
ODOMETRY_DRIVES: dict[str, tuple[str, int, int]] = {
    "00": ("2011_10_03_drive_0027", 0, 4540),
    "01": ("2011_10_03_drive_0042", 0, 1100),
    "02": ("2011_10_03_drive_0034", 0, 4660),
    "03": ("2011_09_26_drive_0067", 0, 800),
    "04": ("2011_09_30_drive_0016", 0, 270),
    "05": ("2011_09_30_drive_0018", 0, 2760),
    "06": ("2011_09_30_drive_0020", 0, 1100),
    "07": ("2011_09_30_drive_0027", 0, 1100),
    "08": ("2011_09_30_drive_0028", 1100, 5170),
    "09": ("2011_09_30_drive_0033", 0, 1590),
    "10": ("2011_09_30_drive_0034", 0, 1200),
}

OXTS_FIELDS = 30
ACCEL_FIELDS = (11, 12, 13)  # ax ay az, vehicle frame (x forward, y left, z up), m/s²
GYRO_FIELDS = (17, 18, 19)  # wx wy wz, vehicle frame, rad/s
DROPOUT_FACTOR = 1.5  # a step longer than 1.5 nominal periods means samples are missing
MAX_EDGE_S = 0.1  # image times may lie at most this far outside the OXTS span


@dataclass
class Dropout:
    """A gap in the OXTS stream.

    Attributes:
        start_s: time of the last sample before the gap, seconds after the first image.
        duration_s: time between the samples around the gap.
        missing_samples: samples the nominal rate would have had in between.
        frames: ``(first, last)`` odometry frame gaps whose IMU windows it touches.
    """

    start_s: float
    duration_s: float
    missing_samples: int
    frames: tuple[int, int]


@dataclass
class ImuReport:
    """What :func:`build_sequence_imu` did for one sequence."""

    sequence: str
    drive: str
    frames: int
    samples: int
    oxts_samples: int
    nominal_period_s: float
    dropouts: list[Dropout] = field(default_factory=list)
    dropped_nonincreasing: int = 0
    output: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def parse_timestamps(path: Path) -> np.ndarray:
    """KITTI raw ``timestamps.txt`` (``YYYY-MM-DD HH:MM:SS.fffffffff``) → int64 ns."""
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise DataError(f"{path}: timestamp file is missing") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read timestamps ({exc})") from None
    out = np.empty(len(lines), dtype=np.int64)
    for i, line in enumerate(lines):
        try:
            out[i] = np.datetime64(line.strip(), "ns").astype(np.int64)
        except ValueError:
            raise DataError(f"{path}:{i + 1}: not a timestamp: {line.strip()!r}") from None
    if not len(out):
        raise DataError(f"{path}: no timestamps")
    return out


def read_oxts(extract_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """The unsynced OXTS stream of one drive.

    Returns:
        ``(ns (M,) int64, imu (M, 6) float64 [ax ay az wx wy wz])`` in file order.
    """
    oxts = Path(extract_dir) / "oxts"
    ns = parse_timestamps(oxts / "timestamps.txt")
    data_dir = oxts / "data"
    if not data_dir.is_dir():
        raise DataError(f"{data_dir}: OXTS data folder is missing")
    files = sorted(data_dir.glob("*.txt"))
    if len(files) != len(ns):
        raise DataError(
            f"{data_dir}: {len(files)} OXTS files but {len(ns)} lines in {oxts / 'timestamps.txt'}"
        )
    columns = list(ACCEL_FIELDS + GYRO_FIELDS)
    imu = np.empty((len(files), 6))
    for i, path in enumerate(files):
        fields = path.read_text().split()
        if len(fields) != OXTS_FIELDS:
            raise DataError(f"{path}: {len(fields)} fields, expected {OXTS_FIELDS}")
        try:
            imu[i] = [float(fields[c]) for c in columns]
        except ValueError:
            raise DataError(f"{path}: not a number in the IMU fields") from None
        if not np.isfinite(imu[i]).all():
            raise DataError(f"{path}: non-finite IMU value")
    return ns, imu


def resample_imu(
    imu_t: np.ndarray, imu: np.ndarray, frame_t: np.ndarray, where: str = "IMU"
) -> tuple[np.ndarray, list[Dropout], float, int]:
    """Resample an irregular IMU stream onto the frame grid, linear in time.

    Gaps in the stream are bridged by that same linear interpolation and reported.

    Args:
        imu_t: ``(M,)`` sample times in seconds (any order; non-increasing ones are dropped).
        imu: ``(M, C)`` samples (KITTI raw and EuRoC: ``(M, 6)`` ``ax ay az wx wy wz``).
        frame_t: ``(N,)`` image times in seconds (same clock).
        where: names the source in messages.

    Returns:
        ``(imu (10(N-1)+1, C), dropouts, nominal period (s), dropped sample count)``.

    Raises:
        DataError: when the image times reach more than 0.1 s beyond the stream.
    """
    # A sample that goes back in time (or repeats one) would break np.interp; keep only the
    # samples later than everything before them.
    keep = np.ones(len(imu_t), dtype=bool)
    keep[1:] = imu_t[1:] > np.maximum.accumulate(imu_t)[:-1]
    dropped = int((~keep).sum())
    if dropped:
        logger.warning("%s: dropped %d samples whose timestamps do not increase", where, dropped)
    t, imu = imu_t[keep], imu[keep]
    if len(t) < 2:
        raise DataError(f"{where}: fewer than 2 usable IMU samples")
    if frame_t[0] < t[0] - MAX_EDGE_S or frame_t[-1] > t[-1] + MAX_EDGE_S:
        raise DataError(
            f"{where}: IMU covers {t[0]:.3f}…{t[-1]:.3f} s but the images span "
            f"{frame_t[0]:.3f}…{frame_t[-1]:.3f} s"
        )
    grid = frame_grid(frame_t)
    out = np.column_stack([np.interp(grid, t, imu[:, c]) for c in range(imu.shape[1])])

    steps = np.diff(t)
    nominal = float(np.median(steps))
    dropouts = []
    for i in np.flatnonzero(steps > DROPOUT_FACTOR * nominal):
        gap_lo, gap_hi = t[i], t[i + 1]
        if gap_hi < frame_t[0] or gap_lo > frame_t[-1]:
            continue  # outside the odometry frame range: irrelevant to the output
        first = int(
            np.clip(np.searchsorted(frame_t, gap_lo, side="right") - 1, 0, len(frame_t) - 2)
        )
        last = int(np.clip(np.searchsorted(frame_t, gap_hi, side="left") - 1, 0, len(frame_t) - 2))
        dropouts.append(
            Dropout(
                start_s=float(gap_lo - frame_t[0]),
                duration_s=float(gap_hi - gap_lo),
                missing_samples=int(round((gap_hi - gap_lo) / nominal)) - 1,
                frames=(first, last),
            )
        )
    return out, dropouts, nominal, dropped


def drive_dirs(raw_root: Path, drive: str) -> tuple[Path, Path]:
    """``(extract folder, sync folder)`` of a raw drive such as ``2011_10_03_drive_0027``."""
    date = drive[:10]
    return raw_root / date / f"{drive}_extract", raw_root / date / f"{drive}_sync"


def build_sequence_imu(
    raw_root: str | os.PathLike,
    sequence: str,
    out_dir: str | os.PathLike,
    drives: dict[str, tuple[str, int, int]] = ODOMETRY_DRIVES,
) -> ImuReport:
    """Build ``out_dir/NN.mat`` for one odometry sequence from KITTI raw.

    ``drives`` maps sequence names to ``(raw drive, first raw frame, last raw frame)``; the
    default is the devkit's table (pass another one for a custom split).

    Raises:
        DataError: unknown sequence, a drive missing from ``raw_root``, too few image
            timestamps, or an OXTS stream that does not cover the frames.
    """
    from vsvio.data.imu_io import write_imu_mat

    raw_root = Path(raw_root)
    if sequence not in drives:
        raise DataError(
            f"no KITTI raw drive for odometry sequence {sequence!r} (known: {', '.join(drives)})"
        )
    drive, first, last = drives[sequence]
    extract_dir, sync_dir = drive_dirs(raw_root, drive)
    if not extract_dir.is_dir():
        note = " (not in the public raw release)" if sequence == "03" else ""
        raise DataError(f"{extract_dir}: raw drive for sequence {sequence} is missing{note}")
    image_ts = sync_dir / "image_02" / "timestamps.txt"
    image_ns = parse_timestamps(image_ts)
    if len(image_ns) <= last:
        raise DataError(
            f"{image_ts}: {len(image_ns)} timestamps, but sequence {sequence} uses raw "
            f"frames {first}…{last}"
        )
    image_ns = image_ns[first : last + 1]
    oxts_ns, oxts_imu = read_oxts(extract_dir)
    ref = image_ns[0]
    frame_t = (image_ns - ref) * 1e-9
    if (np.diff(frame_t) <= 0).any():
        raise DataError(f"{image_ts}: image timestamps do not increase")
    imu, dropouts, nominal, dropped = resample_imu(
        (oxts_ns - ref) * 1e-9, oxts_imu, frame_t, where=str(extract_dir / "oxts")
    )
    out_path = Path(out_dir) / f"{sequence}.mat"
    write_imu_mat(out_path, imu)
    for d in dropouts:
        logger.info(
            "sequence %s: OXTS dropout at %.3f s for %.3f s (%d samples, frame gaps %d…%d)",
            sequence,
            d.start_s,
            d.duration_s,
            d.missing_samples,
            *d.frames,
        )
    return ImuReport(
        sequence=sequence,
        drive=drive,
        frames=len(frame_t),
        samples=len(imu),
        oxts_samples=len(oxts_ns),
        nominal_period_s=nominal,
        dropouts=dropouts,
        dropped_nonincreasing=dropped,
        output=str(out_path),
    )


def build_kitti_imu(
    raw_root: str | os.PathLike,
    out_dir: str | os.PathLike,
    sequences: list[str] | None = None,
    drives: dict[str, tuple[str, int, int]] = ODOMETRY_DRIVES,
) -> list[ImuReport]:
    """Build ``imus/NN.mat`` for several sequences.

    Args:
        raw_root: the KITTI raw root (holding ``<date>/<drive>_extract`` and ``_sync``).
        out_dir: output folder, usually ``ROOT/imus``.
        sequences: odometry sequences; when ``None``, every sequence whose raw drive is
            present under ``raw_root``.
        drives: sequence → ``(drive, first frame, last frame)``; the devkit table by default.

    Returns:
        One :class:`ImuReport` per sequence.
    """
    raw_root = Path(raw_root)
    if not raw_root.is_dir():
        raise DataError(f"{raw_root}: KITTI raw folder does not exist")
    if sequences is None:
        sequences = [
            s for s, (drive, _, _) in drives.items() if drive_dirs(raw_root, drive)[0].is_dir()
        ]
        if not sequences:
            raise DataError(f"{raw_root}: none of the odometry drives' *_extract folders is there")
    return [build_sequence_imu(raw_root, s, out_dir, drives) for s in sequences]
