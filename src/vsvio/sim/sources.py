"""Where a simulated drive comes from: a KITTI pose file and its IMU, or the synthesised IMU."""

from __future__ import annotations

import os

import numpy as np

from vsvio.conventions import imu_samples
from vsvio.errors import SimulationError, TrajectoryFormatError
from vsvio.sim.drives import Trajectory
from vsvio.sim.imu import ImuNoise, add_noise, imu_times, synthesize_imu
from vsvio.trajectory_io import read_kitti


def load_trajectory(path: str | os.PathLike, frames: int | None) -> tuple[np.ndarray, int]:
    """The first ``frames`` poses of a KITTI file (all when ``None``), and the file's count."""
    try:
        poses = read_kitti(path)
    except TrajectoryFormatError as exc:
        raise SimulationError(str(exc)) from None
    total = len(poses)
    if frames is not None:
        if int(frames) < 2:
            raise SimulationError(f"frames must be at least 2, got {frames}")
        if int(frames) > len(poses):
            raise SimulationError(f"{path}: --frames {frames}, but the file has {len(poses)} poses")
        poses = poses[: int(frames)]
    if len(poses) < 2:
        raise SimulationError(f"{path}: needs at least 2 poses, found {len(poses)}")
    return poses, total


def load_imu(
    path: str | os.PathLike, trajectory: str | os.PathLike, file_poses: int, frames: int
) -> np.ndarray:
    """The IMU of the trajectory file, cut to ``frames`` frames.

    The file must fit the whole trajectory file (``10(P-1)+1`` samples for ``P`` poses): a
    longer IMU belongs to another drive as surely as a shorter one does.
    """
    from vsvio.data.imu_io import read_imu_mat
    from vsvio.errors import DataError

    try:
        data = read_imu_mat(path)  # refuses a damaged file, a wrong shape, non-finite rows
    except DataError as exc:
        raise SimulationError(str(exc)) from None
    need = imu_samples(file_poses)
    if len(data) != need:
        raise SimulationError(
            f"{path}: {len(data)} IMU samples, but {trajectory} has {file_poses} poses, which "
            f"need {need} (10 per frame gap + 1); is it the IMU of another drive?"
        )
    return data[: imu_samples(frames)]


def make_imu(
    traj: Trajectory,
    frames: int,
    given: np.ndarray | None,
    noise: bool,
    params: ImuNoise,
    rng: np.random.Generator,
) -> np.ndarray:
    """``given`` (a file's IMU) as it is, else the IMU synthesised from ``traj`` for
    ``frames`` frames, with noise drawn from ``rng`` when ``noise``."""
    if given is not None:
        return given
    data = synthesize_imu(traj, imu_times(frames))
    return add_noise(data, params, rng) if noise else data
