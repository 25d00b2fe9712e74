"""Small KITTI-layout datasets written by code: a planar drive with its exact IMU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from vsvio.data.imu_io import write_imu_mat
from vsvio.geometry import make_pose
from vsvio.trajectory_io import write_kitti

R_VEHICLE_FROM_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def planar_drive(frames: int, seed: int = 0, dt: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """A smooth planar drive: camera poses ``(N, 4, 4)`` and vehicle-frame IMU ``(10(N-1)+1, 6)``.

    The yaw rate varies smoothly; the IMU is the exact specific force and angular velocity
    (gravity included) of that motion, sampled 10 times per frame gap.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(10 * (frames - 1) + 1) * dt / 10
    freq, phase = rng.uniform(0.2, 0.6), rng.uniform(0, 2 * np.pi)
    speed = 8.0 + 2.0 * np.sin(0.3 * t)
    accel = 0.6 * np.cos(0.3 * t)
    yaw_rate = 0.25 * np.sin(freq * t + phase)
    yaw = np.cumsum(np.concatenate([[0.0], (yaw_rate[1:] + yaw_rate[:-1]) / 2 * np.diff(t)]))
    x = np.cumsum(
        np.concatenate(
            [[0.0], (speed[1:] * np.cos(yaw[1:]) + speed[:-1] * np.cos(yaw[:-1])) / 2 * np.diff(t)]
        )
    )
    y = np.cumsum(
        np.concatenate(
            [[0.0], (speed[1:] * np.sin(yaw[1:]) + speed[:-1] * np.sin(yaw[:-1])) / 2 * np.diff(t)]
        )
    )
    imu = np.column_stack(
        [
            accel,
            speed * yaw_rate,
            np.full_like(t, 9.81),
            np.zeros_like(t),
            np.zeros_like(t),
            yaw_rate,
        ]
    )
    c, s = np.cos(yaw[::10]), np.sin(yaw[::10])
    r_world_vehicle = np.zeros((frames, 3, 3))
    r_world_vehicle[:, 0, 0], r_world_vehicle[:, 0, 1] = c, -s
    r_world_vehicle[:, 1, 0], r_world_vehicle[:, 1, 1] = s, c
    r_world_vehicle[:, 2, 2] = 1.0
    vehicle = make_pose(r_world_vehicle, np.column_stack([x[::10], y[::10], np.zeros(frames)]))
    cam_in_vehicle = make_pose(R_VEHICLE_FROM_CAMERA, np.zeros(3))
    camera = vehicle @ cam_in_vehicle
    # KITTI GT starts at the identity in the first camera frame
    camera = np.linalg.inv(camera[0]) @ camera
    return camera, imu


def write_kitti_dataset(
    root: Path,
    names: tuple[str, ...] = ("00",),
    frames: int = 24,
    size: tuple[int, int] = (24, 40),
    seed: int = 0,
    with_poses: bool = True,
) -> Path:
    """Write a tiny KITTI-layout dataset of random images; returns ``root``."""
    rng = np.random.default_rng(seed)
    for j, name in enumerate(names):
        poses, imu = planar_drive(frames, seed=seed + j)
        image_dir = root / "sequences" / name / "image_2"
        image_dir.mkdir(parents=True)
        for i in range(frames):
            pixels = rng.integers(0, 256, size=(*size, 3), dtype=np.uint8)
            Image.fromarray(pixels).save(image_dir / f"{i:06d}.png")
        (root / "sequences" / name / "times.txt").write_text(
            "".join(f"{0.1 * i:.6e}\n" for i in range(frames))
        )
        if with_poses:
            write_kitti(root / "poses" / f"{name}.txt", poses)
        write_imu_mat(root / "imus" / f"{name}.mat", imu)
    return root


def read_depth(path: Path) -> np.ndarray:
    """A KITTI depth PNG as float32 metres: the uint16 value / 256, 0 where there is none."""
    return np.asarray(Image.open(path), dtype=np.float32) / 256.0


def exact_rotations(poses: np.ndarray) -> np.ndarray:
    """``(N, 4, 4)`` poses with each rotation block replaced by its nearest rotation.

    Pose files store about 6 digits, so their blocks are a little off SO(3); a test that
    chains thousands of them exactly needs exact rotations.
    """
    from scipy.spatial.transform import Rotation

    poses = np.asarray(poses, dtype=np.float64)
    return make_pose(Rotation.from_matrix(poses[:, :3, :3]).as_matrix(), poses[:, :3, 3])
