"""Write a KITTI raw drive (synced image stamps, the unsynced ~100 Hz OXTS stream) from an IMU
signal, for the ``vsvio kitti-imu`` tests."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

BASE = dt.datetime(2011, 9, 30, 12, 40, 11)
DROPOUTS = [(2.03, 7), (15.55, 9), (20.0, 3)]  # (start s, missing samples)
# The 30 values of an OXTS line, in the order of the KITTI raw devkit's dataformat.txt.
OXTS_COLUMNS = (
    "lat lon alt roll pitch yaw vn ve vf vl vu ax ay az af al au wx wy wz wf wl wu "
    "pos_accuracy vel_accuracy navstat numsats posmode velmode orimode"
).split()
IMU_COLUMNS = ("ax", "ay", "az", "wx", "wy", "wz")  # vsvio's channel order


def _stamp(seconds: float) -> str:
    t = BASE + dt.timedelta(seconds=float(seconds))
    return t.strftime("%Y-%m-%d %H:%M:%S.%f") + "000"


def write_raw_drive(
    raw_root: Path,
    drive: str,
    frame_t: np.ndarray,
    imu_t: np.ndarray,
    imu: np.ndarray,
    first: int,
    seed: int = 0,
) -> None:
    """Write ``drive`` in KITTI raw layout from an IMU signal known at ``imu_t``.

    The OXTS stream runs at a jittered ~100 Hz from 1 s before the first image to 1 s after
    the last, with the dropouts of :data:`DROPOUTS` and one repeated timestamp; the synced
    image timestamps have ``first`` extra raw frames before the odometry range.
    """
    rng = np.random.default_rng(seed)
    date = drive[:10]
    sync = raw_root / date / f"{drive}_sync" / "image_02"
    sync.mkdir(parents=True)
    pre = frame_t[0] - 0.1 * np.arange(first, 0, -1)
    post = frame_t[-1] + 0.1 * np.arange(1, 4)
    all_frames = np.concatenate([pre, frame_t, post])
    (sync / "timestamps.txt").write_text("".join(_stamp(t) + "\n" for t in all_frames))

    oxts_t = np.arange(frame_t[0] - 1.0, frame_t[-1] + 1.0, 0.01)
    oxts_t = oxts_t + rng.uniform(-0.002, 0.002, len(oxts_t))
    keep = np.ones(len(oxts_t), dtype=bool)
    for start, missing in DROPOUTS:
        i = int(np.searchsorted(oxts_t, frame_t[0] + start))
        keep[i : i + missing] = False
    oxts_t = oxts_t[keep]
    values = np.column_stack([np.interp(oxts_t, imu_t, imu[:, c]) for c in range(6)])
    # a repeated sample, as the real extracts have
    oxts_t, values = np.insert(oxts_t, 500, oxts_t[500]), np.insert(values, 500, values[500], 0)
    data = raw_root / date / f"{drive}_extract" / "oxts" / "data"
    data.mkdir(parents=True)
    (data.parent / "timestamps.txt").write_text("".join(_stamp(t) + "\n" for t in oxts_t))
    assert len(OXTS_COLUMNS) == 30
    for i, row in enumerate(values):
        # every other field gets noise, so reading the wrong column cannot pass
        fields = dict(zip(OXTS_COLUMNS, rng.normal(size=30), strict=True))
        fields.update(zip(IMU_COLUMNS, row, strict=True))
        line = " ".join(f"{fields[name]:.12g}" for name in OXTS_COLUMNS)
        (data / f"{i:010d}.txt").write_text(line + "\n")
