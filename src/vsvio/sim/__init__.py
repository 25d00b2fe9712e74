"""The built-in visual-inertial simulator: drives, IMU, world, renderer, KITTI-layout writer.

``simulate(root, names=["00"], frames=100, ...)`` is the entry point; the modules below it
can be used on their own (e.g. :func:`vsvio.sim.writer.write_sequence`).
"""

from __future__ import annotations

from vsvio.sim.extrinsics import T_CAM_IMU, T_IMU_CAM, calib_matrices, intrinsics
from vsvio.sim.imu import ImuNoise
from vsvio.sim.pipeline import simulate
from vsvio.sim.writer import write_sequence

__all__ = [
    "ImuNoise",
    "T_CAM_IMU",
    "T_IMU_CAM",
    "calib_matrices",
    "intrinsics",
    "simulate",
    "write_sequence",
]
