"""Round-trip properties of the pose maths, and the Euler convention against scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from helpers.kitti import exact_rotations
from vsvio import geometry
from vsvio.trajectory_io import read_kitti

angle = st.floats(-np.pi, np.pi, allow_nan=False)
small = st.floats(-50.0, 50.0, allow_nan=False)
vectors = st.tuples(angle, st.floats(-1.5, 1.5), angle, small, small, small).map(np.array)


def random_poses(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rots = Rotation.random(n, random_state=seed).as_matrix()
    return geometry.make_pose(rots, rng.normal(scale=20.0, size=(n, 3)))


@given(vectors)
def test_vector_pose_round_trip(vec):
    back = geometry.vector_from_pose(geometry.pose_from_vector(vec))
    np.testing.assert_allclose(
        geometry.pose_from_vector(back), geometry.pose_from_vector(vec), atol=1e-12
    )


@given(st.tuples(angle, angle, angle).map(np.array))
def test_euler_convention_is_rz_ry_rx(angles):
    rx, ry, rz = angles

    def axis(i, a):
        return Rotation.from_rotvec(np.eye(3)[i] * a).as_matrix()

    expected = axis(2, rz) @ axis(1, ry) @ axis(0, rx)
    np.testing.assert_allclose(geometry.rotation_from_euler(angles), expected, atol=1e-12)
    # the paper's convention is scipy's extrinsic "xyz"
    np.testing.assert_allclose(expected, Rotation.from_euler("xyz", angles).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9])
@given(rx=angle, rz=angle)
@settings(max_examples=30)
def test_gimbal_lock_still_round_trips(pitch, rx, rz):
    rot = geometry.rotation_from_euler(np.array([rx, pitch, rz]))
    back = geometry.rotation_from_euler(geometry.euler_from_rotation(rot))
    # at the singularity the angle split loses about half the float digits
    np.testing.assert_allclose(back, rot, atol=1e-8)


@given(st.integers(0, 10_000))
@settings(max_examples=25)
def test_inverse_and_composition(seed):
    a, b, c = random_poses(seed, 3)
    np.testing.assert_allclose(geometry.compose(a, geometry.invert(a)), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(geometry.invert(a), np.linalg.inv(a), atol=1e-10)
    np.testing.assert_allclose(a @ geometry.relative_se3(a, b), b, atol=1e-10)
    left = geometry.compose(geometry.compose(a, b), c)
    np.testing.assert_allclose(left, geometry.compose(a, geometry.compose(b, c)), atol=1e-10)
    np.testing.assert_allclose(
        geometry.invert(geometry.compose(a, b)),
        geometry.compose(geometry.invert(b), geometry.invert(a)),
        atol=1e-10,
    )


@given(st.integers(0, 10_000), st.integers(2, 40))
@settings(max_examples=25)
def test_relative_accumulate_round_trip(seed, n):
    poses = random_poses(seed, n)
    rel = geometry.relative_poses(poses)
    assert rel.shape == (n - 1, 6)
    np.testing.assert_allclose(geometry.accumulate(rel, poses[0]), poses, atol=1e-9)


def test_relative_pose_of_a_known_step():
    # one metre forward along the camera's z, with a 10° yaw about the camera's -y (a left turn)
    start = np.eye(4)
    step = geometry.make_pose(Rotation.from_rotvec([0, -np.radians(10), 0]).as_matrix(), [0, 0, 1])
    rel = geometry.relative_poses(np.stack([start, step]))[0]
    np.testing.assert_allclose(rel, [0, -np.radians(10), 0, 0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("seq", ["00", "01", "02", "04", "06", "08", "09"])
def test_round_trip_on_real_kitti_ground_truth(shared_data, seq):
    # The files hold 6 digits, so their rotations are projected onto SO(3) first; the chain
    # itself must then be exact to 1e-9 over thousands of frames.
    poses = exact_rotations(read_kitti(shared_data / "kitti" / "poses" / f"{seq}.txt"))
    back = geometry.accumulate(geometry.relative_poses(poses), poses[0])
    assert np.abs(back - poses).max() < 1e-9


def test_path_length_and_rotation_angle():
    poses = geometry.accumulate(np.tile([0, 0, 0.1, 3.0, 4.0, 0.0], (4, 1)))
    np.testing.assert_allclose(geometry.path_length(poses), [0, 5, 10, 15, 20], atol=1e-12)
    np.testing.assert_allclose(geometry.rotation_angle(poses[2, :3, :3]), 0.2, atol=1e-12)
