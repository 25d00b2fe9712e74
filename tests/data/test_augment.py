"""Augmentations: the flip's signs follow from the mirror geometry; photometric jitter is seeded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from helpers.kitti import exact_rotations
from vsvio.data.augment import (
    IMU_FLIP_SIGNS,
    POSE_FLIP_SIGNS,
    R_VEHICLE_FROM_CAMERA,
    Augment,
    flip_window,
    photometric,
)
from vsvio.geometry import accumulate, make_pose, relative_poses
from vsvio.trajectory_io import read_kitti

MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])  # camera x → -x: a left↔right image flip


def _random_3d_vehicle_drive(n: int, dt: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Smooth vehicle poses (world z up) with roll, pitch and yaw, and their positions."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    angles = np.column_stack(
        [
            a * np.sin(f * t + p)
            for a, f, p in zip(
                [0.05, 0.08, 0.9], rng.uniform(0.5, 2, 3), rng.uniform(0, 6, 3), strict=True
            )
        ]
    )
    rot = Rotation.from_euler("xyz", angles).as_matrix()
    speed = 8.0 + np.sin(0.7 * t)
    forward = rot[:, :, 0] * speed[:, None]
    pos = np.cumsum(forward * dt, axis=0)
    return make_pose(rot, pos), pos


def test_flipped_relative_poses_accumulate_to_the_mirrored_trajectory(shared_data: Path) -> None:
    # the file stores 6 digits; exact rotations make the accumulation exact too
    gt = exact_rotations(read_kitti(shared_data / "kitti/poses/04.txt")[:120])
    flipped = accumulate(relative_poses(gt) * POSE_FLIP_SIGNS, start=MIRROR @ gt[0] @ MIRROR)
    np.testing.assert_allclose(flipped, MIRROR @ gt @ MIRROR, atol=1e-9)


def test_flip_signs_on_a_3d_trajectory() -> None:
    vehicle, _ = _random_3d_vehicle_drive(200, 0.1, seed=3)
    camera = vehicle @ make_pose(R_VEHICLE_FROM_CAMERA, np.array([1.0, -0.3, 0.7]))
    camera = np.linalg.inv(camera[0]) @ camera
    rel = relative_poses(camera)
    assert np.abs(rel[:, :3]).max() > 0.01  # every angle moves, so every sign is exercised
    flipped = accumulate(rel * POSE_FLIP_SIGNS)
    np.testing.assert_allclose(flipped, MIRROR @ camera @ MIRROR, atol=1e-9)
    wrong = POSE_FLIP_SIGNS.copy()
    wrong[0] *= -1  # flipping rx as well would be the naive guess; it must fail
    assert np.abs(accumulate(rel * wrong) - MIRROR @ camera @ MIRROR).max() > 1e-3


def test_imu_flip_matches_the_mirrored_motion() -> None:
    """Gyro and accelerometer of the mirrored drive equal the sign-flipped originals."""
    dt, gravity = 0.01, np.array([0.0, 0.0, -9.81])
    vehicle, pos = _random_3d_vehicle_drive(400, dt, seed=5)

    def imu_of(poses: np.ndarray, positions: np.ndarray, g: np.ndarray) -> np.ndarray:
        rot = poses[:, :3, :3]
        step = np.einsum("nji,njk->nik", rot[:-1], rot[1:])  # R_t^T R_{t+1}, body frame
        omega = Rotation.from_matrix(step).as_rotvec() / dt
        acc_world = np.gradient(np.gradient(positions, dt, axis=0), dt, axis=0)
        specific = np.einsum("nji,nj->ni", rot, acc_world - g)  # R^T (a - g)
        return np.column_stack([specific[:-1], omega])

    imu = imu_of(vehicle, pos, gravity)
    # Mirror the world as the flipped camera sees it: in the camera's x, i.e. the vehicle's y.
    m_v = R_VEHICLE_FROM_CAMERA @ np.diag([-1.0, 1.0, 1.0]) @ R_VEHICLE_FROM_CAMERA.T
    mirror = make_pose(m_v, np.zeros(3))
    mirrored = mirror @ vehicle @ mirror
    mirrored_imu = imu_of(mirrored, pos @ m_v.T, m_v @ gravity)
    np.testing.assert_allclose(m_v @ gravity, gravity)  # gravity lies in the mirror plane
    np.testing.assert_allclose(mirrored_imu, imu * IMU_FLIP_SIGNS, atol=1e-9)
    assert list(IMU_FLIP_SIGNS) == [1, -1, 1, -1, 1, -1]


def test_image_flip_mirrors_columns() -> None:
    images = torch.arange(2 * 3 * 2 * 4, dtype=torch.uint8).reshape(2, 3, 2, 4)
    imu, poses = np.ones((11, 6)), np.ones((1, 6))
    out, imu_f, poses_f = flip_window(images, imu, poses)
    assert torch.equal(out[..., 0], images[..., 3]) and torch.equal(out[..., 3], images[..., 0])
    np.testing.assert_array_equal(imu_f[0], IMU_FLIP_SIGNS)
    np.testing.assert_array_equal(poses_f[0], POSE_FLIP_SIGNS)


def test_photometric_is_seeded_and_window_consistent() -> None:
    rng = np.random.default_rng(0)
    frame = torch.from_numpy(rng.integers(0, 256, (3, 8, 9), dtype=np.uint8))
    images = frame.expand(4, 3, 8, 9).clone()
    a = photometric(images, np.random.default_rng(7))
    b = photometric(images, np.random.default_rng(7))
    c = photometric(images, np.random.default_rng(8))
    assert a.dtype == torch.uint8 and a.shape == images.shape
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert all(torch.equal(a[0], a[k]) for k in range(4))  # one draw per window
    assert torch.equal(photometric(images, rng, 0.0, 0.0, 0.0), images)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_augment_flips_with_probability(seed: int) -> None:
    images = torch.zeros(2, 3, 4, 4, dtype=torch.uint8)
    images[..., 0] = 200
    aug = Augment(flip_prob=1.0, brightness=0.0, colour=0.0, gamma=0.0)
    out, imu, poses = aug(images, np.ones((11, 6)), np.ones((1, 6)), np.random.default_rng(seed))
    assert (out[..., 3] == 200).all() and (out[..., 0] == 0).all()
    np.testing.assert_array_equal(imu[0], IMU_FLIP_SIGNS)
    never = Augment(flip_prob=0.0, brightness=0.0, colour=0.0, gamma=0.0)
    out, imu, _ = never(images, np.ones((11, 6)), np.ones((1, 6)), np.random.default_rng(seed))
    assert torch.equal(out, images) and (imu == 1).all()


@settings(max_examples=40, deadline=None)
@given(
    arrays(
        np.float64,
        (6, 6),
        elements=st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False),
    )
)
def test_flip_is_the_mirror_for_any_relative_poses(rel: np.ndarray) -> None:
    rel = rel * np.array([0.5, 0.5, 0.5, 3.0, 3.0, 3.0])  # |angles| < 0.5 rad, clear of gimbal lock
    np.testing.assert_allclose(
        accumulate(rel * POSE_FLIP_SIGNS), MIRROR @ accumulate(rel) @ MIRROR, atol=1e-9
    )
    np.testing.assert_allclose(rel * POSE_FLIP_SIGNS * POSE_FLIP_SIGNS, rel)  # an involution
