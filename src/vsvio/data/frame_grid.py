"""The frame grid: where IMU samples fall between frames, and resampling a stream onto it.

Every dataset gives the model 10 IMU samples per frame gap, sample ``10k`` on frame ``k``
(:data:`vsvio.conventions.IMU_PER_FRAME`). KITTI raw (100 Hz OXTS with dropouts), EuRoC
(200 Hz) and any other rig get there through :func:`resample_imu`; the simulator samples
its continuous trajectory at :func:`frame_grid` directly.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from vsvio.conventions import IMU_PER_FRAME
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

DROPOUT_FACTOR = 1.5  # a step longer than 1.5 nominal periods means samples are missing
MAX_EDGE_S = 0.1  # frame times may lie at most this far outside the IMU stream's span


@dataclass
class Dropout:
    """A gap in an IMU stream.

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


def frame_grid(frame_times: np.ndarray) -> np.ndarray:
    """IMU sample times on the frame grid: 10 per frame gap, sample ``10k`` at frame ``k``.

    Args:
        frame_times: ``(N,)`` increasing frame times, seconds (float) or nanoseconds (int).

    Returns:
        ``(10(N-1)+1,)`` sample times of the same dtype. Integer times stay integers (each
        inner sample is floored to the unit): 19-digit nanosecond stamps do not fit a float64.
    """
    t = np.asarray(frame_times)
    steps = np.arange(IMU_PER_FRAME)[None, :]
    gaps = np.diff(t)[:, None]
    if np.issubdtype(t.dtype, np.integer):
        inner = t[:-1, None] + (gaps * steps) // IMU_PER_FRAME
    else:
        inner = t[:-1, None] + (steps / IMU_PER_FRAME) * gaps
    return np.concatenate([inner.reshape(-1), t[-1:]])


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
