"""Does the data match the sensor setup the model was trained with?

A model learns one frame rate and one set of IMU axes. EuRoC without ``--imu-frame vehicle``
feeds gravity on +x to a model that learned it on +z (the euroc_micro path became 58 m in
4.7 s, against 13.5 m with the flag), and 20 Hz frames give a 10 Hz model half its usual
motion per step. Before streaming, each sequence is checked against the checkpoint's
setup: an integer multiple of the model's frame rate is resampled exactly (every k-th
frame, with the IMU samples at the same times); anything else is an error that names the
flag that fixes it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from vsvio.errors import EvaluationError

logger = logging.getLogger(__name__)

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class SensorSetup:
    """What a model was trained with.

    Attributes:
        frame_rate: camera frames per second (Hz).
        gravity: the IMU axis that gravity's reaction points along, e.g. ``"+z"`` in
            KITTI's vehicle axes (x forward, y left, z up), which the simulator also uses.
    """

    frame_rate: float = 10.0
    gravity: str = "+z"

    def to_dict(self) -> dict:
        return {"frame_rate": self.frame_rate, "imu_axes": "vehicle (x forward, y left, z up)",
                "gravity": self.gravity}  # fmt: skip


#: Every vsvio checkpoint so far was trained on KITTI-layout data at 10 Hz in vehicle axes.
KITTI_SETUP = SensorSetup()


def checkpoint_setup(meta: dict | None) -> SensorSetup:
    """The setup in a checkpoint's ``meta["sensor"]``, or KITTI's where none is recorded."""
    sensor = (meta or {}).get("sensor")
    if not sensor:
        return KITTI_SETUP
    return SensorSetup(float(sensor.get("frame_rate", 10.0)), str(sensor.get("gravity", "+z")))


def measured_setup(sequences) -> SensorSetup:
    """The setup a set of training sequences shows: their median frame rate and the gravity
    axis most of them agree on (KITTI's ``+z`` when none shows one clearly)."""
    from collections import Counter

    rates = [frame_rate(seq) for seq in sequences]
    axes = Counter(a for a in (gravity_axis(seq.imu) for seq in sequences) if a is not None)
    gravity = axes.most_common(1)[0][0] if axes else KITTI_SETUP.gravity
    return SensorSetup(round(float(np.median(rates)), 3) if rates else 10.0, gravity)


def frame_rate(sequence) -> float:
    """The sequence's median frame rate (Hz)."""
    return 1.0 / float(np.median(np.diff(np.asarray(sequence.timestamps, dtype=np.float64))))


def gravity_axis(imu: np.ndarray) -> str | None:
    """``"+z"``-style axis of the mean accelerometer reading when it is clearly gravity (a
    norm of 7–12 m/s² with 80 % of it on one axis), else ``None``."""
    mean = np.asarray(imu, dtype=np.float64)[:, :3].mean(axis=0)
    norm = float(np.linalg.norm(mean))
    axis = int(np.argmax(np.abs(mean)))
    if not 7.0 <= norm <= 12.0 or abs(mean[axis]) < 0.8 * norm:
        return None
    return f"{'+' if mean[axis] > 0 else '-'}{AXES[axis]}"


def subsample(sequence, k: int):
    """Every ``k``-th frame of ``sequence``, with the IMU samples of the new frame gaps
    (10 per gap, at the new gap's times: every ``k``-th sample)."""
    from vsvio.data.sequence import Sequence

    n = (len(sequence) - 1) // k + 1
    return Sequence(
        sequence.name,
        sequence.image_paths[: (n - 1) * k + 1 : k],
        sequence.imu[: 10 * k * (n - 1) + 1 : k],
        sequence.timestamps[: (n - 1) * k + 1 : k],
        None if sequence.poses is None else sequence.poses[: (n - 1) * k + 1 : k],
        sequence.calib,
        sequence.times_measured,
    )


def fit_sequence(sequence, setup: SensorSetup, imu_frame: str = "imu"):
    """``(sequence, note)``: ``sequence`` checked against ``setup``, resampled when its rate
    is a multiple (``note`` then says so; else ``None``).

    Raises:
        EvaluationError: a frame rate that is no integer multiple of the model's, or
            gravity on another IMU axis than the model's, naming the flag that fixes it.
    """
    name, note = sequence.name, None
    if sequence.times_measured:
        rate = frame_rate(sequence)
        ratio = rate / setup.frame_rate
        k = int(round(ratio))
        if abs(ratio - 1.0) > 0.05:
            if k >= 2 and abs(ratio - k) <= 0.01 * k:
                note = (
                    f"sequence {name}: {rate:.4g} Hz frames resampled to the model's "
                    f"{setup.frame_rate:g} Hz (every {k}th frame, the IMU at the same times)"
                )
                logger.info("%s", note)
                sequence = subsample(sequence, k)
            else:
                raise EvaluationError(
                    f"sequence {name}: frames at {rate:.4g} Hz, but the model was trained at "
                    f"{setup.frame_rate:g} Hz; re-import it with --frame-rate "
                    f"{setup.frame_rate:g} (vsvio import-asl or import-bag)"
                )
    found = gravity_axis(sequence.imu)
    if found is not None and found != setup.gravity:
        fix = ("add --imu-frame vehicle (it rotates the IMU into x-forward, z-up axes with "
               "the sequence's T_cam_imu)") if imu_frame != "vehicle" else (
               "the sequence's T_cam_imu does not turn its IMU into vehicle axes; check "
               "calib.txt")  # fmt: skip
        raise EvaluationError(
            f"sequence {name}: gravity is along {found} of its IMU, but the model was trained "
            f"with gravity along {setup.gravity} (KITTI's vehicle axes); {fix}"
        )
    return sequence, note
