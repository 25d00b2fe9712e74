"""The numbers every part of vsvio agrees on, each defined once (see docs/architecture.md).

Data, model, metrics and simulator import these rather than writing their own literal, so
that the IMU-per-frame rule or the frame period cannot drift apart between modules.
"""

from __future__ import annotations

#: IMU intervals per frame gap: sample ``10k`` falls on frame ``k``, so N frames carry
#: ``10(N-1)+1`` IMU samples (KITTI's 100 Hz OXTS against its 10 Hz camera).
IMU_PER_FRAME = 10

#: IMU samples one frame gap owns, both ends included: ``imu[10k : 10k+11]`` for gap ``k``.
IMU_WINDOW = IMU_PER_FRAME + 1

#: Seconds between KITTI frames (10 Hz): the devkit's speed and the default ``times.txt``.
FRAME_PERIOD_S = 0.1

#: Seconds between IMU samples: ``IMU_PER_FRAME`` intervals a frame gap (KITTI's 100 Hz).
IMU_PERIOD_S = FRAME_PERIOD_S / IMU_PER_FRAME


def imu_samples(frames: int) -> int:
    """IMU rows of a sequence of ``frames`` frames: ``10(N-1)+1``."""
    return IMU_PER_FRAME * (frames - 1) + 1
