"""Drives are car-like and smooth; the synthesised IMU is physically consistent with them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vsvio.errors import SimulationError
from vsvio.geometry import invert, rotation_angle
from vsvio.sim.drives import (
    MAX_SPEED,
    MAX_YAW_RATE,
    plan_drive,
    random_drive,
    retimed_camera_poses,
    trajectory_from_camera_poses,
)
from vsvio.sim.extrinsics import CAMERA_HEIGHT, T_CAM_IMU, T_IMU_CAM
from vsvio.sim.imu import GRAVITY, ImuNoise, add_noise, imu_times, synthesize_imu


@pytest.fixture(scope="module")
def long_drive():
    return random_drive(3000, seed=3)  # 300 s: every manoeuvre shows up


def test_speed_and_yaw_rate_ranges(long_drive):
    traj, plan, _ = long_drive
    t = np.arange(0.0, traj.duration, 0.01)
    speed, yaw_rate = plan.evaluate(t)
    assert speed.min() >= 0.0 and speed.max() <= MAX_SPEED + 1e-9
    assert speed.max() > 10.0
    assert np.mean(speed < 0.01) > 0.01  # the car stops sometimes
    assert np.abs(yaw_rate).max() <= MAX_YAW_RATE + 1e-9
    assert np.abs(yaw_rate).max() > 0.3  # sharp turns happen
    # The spline trajectory follows the plan: its speed is the planned speed.
    v = np.linalg.norm(traj.position(t, 1), axis=1)
    np.testing.assert_allclose(v, speed, atol=0.02)
    accel, _ = plan.evaluate(t, order=1)
    assert np.abs(accel).max() < 3.5 * 1.01  # m/s², car-like


def test_ninety_degree_turns_and_gentle_grade(long_drive):
    traj, plan, _ = long_drive
    # Yaw-rate plateaus bounded by knots where it is zero: each is one turn or curve.
    zero = np.flatnonzero(np.abs(plan.yaw_rate) < 1e-12)
    turns = []
    for a, b in zip(zero[:-1], zero[1:], strict=True):
        if b > a + 1:
            t = np.linspace(plan.times[a], plan.times[b], 2001)
            turns.append(np.trapezoid(plan.evaluate(t)[1], t))
    assert any(abs(abs(angle) - np.pi / 2) < 1e-3 for angle in turns)
    euler = traj.rotation(np.arange(0.0, traj.duration, 0.1)).as_euler("xyz")
    assert np.abs(euler[:, 0]).max() < np.radians(4.0)  # roll
    assert np.abs(euler[:, 1]).max() < np.radians(4.0)  # pitch
    assert np.abs(euler[:, :2]).max() > np.radians(0.2)  # but not flat


def test_drive_is_c2_smooth(long_drive):
    traj, _, _ = long_drive
    # Second derivatives of the splines are continuous: check across every 100 Hz knot.
    knots = traj.position.x[1:-1]
    eps = 1e-7
    for order in (0, 1, 2):
        jump = traj.position(knots + eps, order) - traj.position(knots - eps, order)
        assert np.abs(jump).max() < 1e-4
    jump = traj.rotation(knots + eps, 2) - traj.rotation(knots - eps, 2)
    assert np.abs(jump).max() < 1e-4


def test_seeded_and_camera_height():
    a, _, ground = random_drive(100, seed=5)
    b, _, _ = random_drive(100, seed=5)
    c, _, _ = random_drive(100, seed=6)
    t = np.arange(0, 9.9, 0.1)
    np.testing.assert_array_equal(a.camera_poses(t), b.camera_poses(t))
    assert not np.allclose(a.camera_poses(t), c.camera_poses(t))
    cam = a.camera_poses(t)
    above = cam[:, 2, 3] - ground.height(cam[:, :2, 3])
    np.testing.assert_allclose(above, CAMERA_HEIGHT, atol=0.05)
    # camera axes: z forward = vehicle x, y down = -world z (nearly)
    np.testing.assert_allclose(cam[:, :3, 1] @ [0, 0, 1], -1.0, atol=2e-3)


def test_plan_knots_are_increasing():
    plan = plan_drive(120.0, np.random.default_rng(1))
    assert np.all(np.diff(plan.times) > 0)
    assert plan.times[-1] >= 121.0


def _integrate(imu, rotation, velocity, position, dt=0.01):
    """Strapdown integration in the world frame (z up): midpoint rotation, trapezoid force."""
    gravity = np.array([0.0, 0.0, -GRAVITY])
    r, v, p = rotation, velocity, position
    for i in range(len(imu) - 1):
        a0 = r @ imu[i, :3] + gravity
        r = r @ Rotation.from_rotvec(0.5 * (imu[i, 3:] + imu[i + 1, 3:]) * dt).as_matrix()
        a1 = r @ imu[i + 1, :3] + gravity
        p = p + v * dt + dt * dt / 6.0 * (2 * a0 + a1)
        v = v + 0.5 * dt * (a0 + a1)
    return r, p


def test_noise_free_imu_integrates_to_the_ground_truth():
    frames = 160
    traj, _, _ = random_drive(frames, seed=12)
    t = imu_times(frames)
    imu = synthesize_imu(traj, t)
    cams = traj.camera_poses(np.arange(frames) / 10.0)
    checked = 0
    for k in range(0, frames - 10, 10):  # 1 s windows
        start = 10 * k
        kin = traj.kinematics(t[start : start + 1])
        r1, p1 = _integrate(
            imu[start : start + 101],
            kin["rotation"][0],
            kin["velocity"][0],
            traj.position(t[start]),
        )
        v0 = traj.vehicle_poses(t[start : start + 1])[0]
        v1 = np.eye(4)
        v1[:3, :3], v1[:3, 3] = r1, p1
        estimate = T_CAM_IMU @ invert(v0) @ v1 @ T_IMU_CAM
        truth = invert(cams[k]) @ cams[k + 10]
        error = invert(truth) @ estimate
        assert np.linalg.norm(error[:3, 3]) < 0.02
        assert np.degrees(rotation_angle(error[:3, :3])) < 0.05
        checked += 1
    assert checked == 15


def test_imu_axes_and_gravity_sign():
    # Hand-made motions in a flat world: standing, accelerating forward, turning left.
    frames = 31
    poses = np.tile(np.eye(4), (frames, 1, 1))
    t = np.arange(frames) / 10.0
    still = trajectory_from_camera_poses(poses)[0]
    imu = synthesize_imu(still, imu_times(frames))
    np.testing.assert_allclose(imu[:, :3], [[0.0, 0.0, GRAVITY]] * len(imu), atol=1e-9)
    np.testing.assert_allclose(imu[:, 3:], 0.0, atol=1e-12)

    def camera_poses(x, y, yaw):
        vehicle = np.tile(np.eye(4), (frames, 1, 1))
        vehicle[:, :3, :3] = Rotation.from_euler("z", yaw[:, None]).as_matrix()
        vehicle[:, 0, 3], vehicle[:, 1, 3] = x, y
        return vehicle @ T_IMU_CAM

    accelerating = trajectory_from_camera_poses(camera_poses(0.5 * 2.0 * t**2, 0 * t, 0 * t))[0]
    imu = synthesize_imu(accelerating, imu_times(frames))[50:250]
    np.testing.assert_allclose(imu[:, 0], 2.0, atol=1e-6)  # +x = forward
    np.testing.assert_allclose(imu[:, 1], 0.0, atol=1e-6)
    np.testing.assert_allclose(imu[:, 2], GRAVITY, atol=1e-6)  # z up: gravity reads +9.81

    radius, rate = 20.0, 0.4  # a left turn (counter-clockwise seen from above)
    yaw = rate * t
    turning = camera_poses(radius * np.sin(yaw), radius * (1 - np.cos(yaw)), yaw)
    imu = synthesize_imu(trajectory_from_camera_poses(turning)[0], imu_times(frames))[50:250]
    np.testing.assert_allclose(imu[:, 5], rate, atol=2e-3)  # +wz = turning left
    np.testing.assert_allclose(imu[:, 1], radius * rate**2, rtol=0.02)  # +y = left, centripetal
    np.testing.assert_allclose(imu[:, 3:5], 0.0, atol=1e-6)


def test_noise_statistics():
    rng = np.random.default_rng(0)
    noise = ImuNoise(
        accel_bias_walk=0.0, gyro_bias_walk=0.0, accel_bias_initial=0.0, gyro_bias_initial=0.0
    )
    clean = np.zeros((20001, 6))
    noisy = add_noise(clean, noise, rng)
    np.testing.assert_allclose(noisy[:, :3].std(), noise.accel_noise_density * 10.0, rtol=0.03)
    np.testing.assert_allclose(noisy[:, 3:].std(), noise.gyro_noise_density * 10.0, rtol=0.03)
    walk_only = ImuNoise(
        accel_noise_density=0.0,
        gyro_noise_density=0.0,
        accel_bias_initial=0.0,
        gyro_bias_initial=0.0,
    )
    bias = add_noise(clean, walk_only, np.random.default_rng(1))
    # A random walk of density q: increments have deviation q·√dt.
    steps = np.diff(bias, axis=0)
    np.testing.assert_allclose(steps[:, :3].std(), walk_only.accel_bias_walk * 0.1, rtol=0.03)
    np.testing.assert_allclose(steps[:, 3:].std(), walk_only.gyro_bias_walk * 0.1, rtol=0.03)


def test_retimed_poses_are_the_same_route_at_the_new_speed(circle_poses):
    poses = circle_poses(61, 1.0, 0.02)  # 10 m/s, 0.2 rad/s
    faster = retimed_camera_poses(poses, 1.5)
    assert len(faster) == 41  # floor(60 / 1.5) + 1
    np.testing.assert_array_equal(faster[0], poses[0])
    # frames 0, 2, 4 … of the faster drive are frames 0, 3, 6 … of the given one (away from
    # the splines' free ends), and between them it keeps to the circle at 1.5 times the speed
    np.testing.assert_allclose(faster[::2][2:-2], poses[::3][2:-2], atol=1e-4)
    step = np.linalg.norm(np.diff(faster[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(step[3:-3], 1.5, rtol=1e-3)  # metres a frame: 15 m/s
    rotations = faster[:, :3, :3]
    turn = rotation_angle(np.swapaxes(rotations[:-1], 1, 2) @ rotations[1:])
    np.testing.assert_allclose(turn[3:-3], 0.03, rtol=1e-3)
    slower = retimed_camera_poses(poses, 0.5)
    assert len(slower) == 121
    np.testing.assert_allclose(slower[::2][2:-2], poses[2:-2], atol=1e-4)
    np.testing.assert_array_equal(retimed_camera_poses(poses, 1.0), poses)


@pytest.mark.parametrize("speed", [0.0, 0.1, 5.0, float("nan"), -1.0])
def test_retimed_poses_refuse_a_bad_speed(speed, circle_poses):
    with pytest.raises(SimulationError, match="speed must lie in 0.25..4"):
        retimed_camera_poses(circle_poses(10, 1.0, 0.02), speed)
