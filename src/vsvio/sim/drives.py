"""Car-like drives: continuous, C² vehicle trajectories built on scipy splines.

A drive is planned as two control signals, speed ``v(t)`` and yaw rate ``ω(t)``, that move
between constant levels through quintic smoothsteps (zero first and second derivatives at
every knot, so both are C²). Manoeuvres follow each other at random: cruising (straight or a
gentle curve), speed changes, stops, and 90° turns taken at low speed. The car turns only
while it rolls at a constant speed, as a car does. Heading and position are integrated from
the controls; height, pitch and roll come from the ground height field the car rides on, plus
a little body roll/pitch from lateral and longitudinal acceleration.

The result is a :class:`Trajectory`: ``CubicSpline`` positions and a ``RotationSpline`` of the
vehicle (IMU) frame through 100 Hz knots. Its values *are* the ground truth: camera poses,
IMU samples and the rendered world all come from it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from vsvio.conventions import FRAME_PERIOD_S, IMU_PER_FRAME
from vsvio.errors import SimulationError
from vsvio.geometry import invert, make_pose
from vsvio.sim.extrinsics import IMU_HEIGHT, T_CAM_IMU, T_IMU_CAM
from vsvio.sim.ground import GridGround, Ground, WaveGround
from vsvio.sim.style import Motion

logger = logging.getLogger(__name__)

FRAME_RATE = 1.0 / FRAME_PERIOD_S  # Hz, KITTI's 10
IMU_RATE = FRAME_RATE * IMU_PER_FRAME  # Hz, KITTI OXTS's 100
MAX_SPEED = 15.0  # m/s, the nominal top speed (a drawn Motion may go up to 20 m/s)
MAX_YAW_RATE = 0.7  # rad/s
BODY_ROLL = 0.008  # rad per m/s² of lateral acceleration (suspension)
BODY_PITCH = 0.004  # rad per m/s² of longitudinal acceleration (nose dives when braking)


@dataclass(frozen=True)
class Trajectory:
    """A continuous vehicle (IMU frame) trajectory ``T_world_imu(t)``.

    Attributes:
        position: spline ``t → (3,)`` world position of the IMU (m).
        rotation: spline ``t → R_world_imu``; ``rotation(t, 1)`` is the body-frame angular
            rate (rad/s), as scipy defines it.
        duration: the trajectory is defined on ``[0, duration]`` seconds.
    """

    position: CubicSpline
    rotation: RotationSpline
    duration: float

    def vehicle_poses(self, t: np.ndarray) -> np.ndarray:
        """``(n,)`` seconds → ``(n, 4, 4)`` ``T_world_imu``."""
        t = np.asarray(t, dtype=np.float64)
        return make_pose(self.rotation(t).as_matrix(), self.position(t))

    def camera_poses(self, t: np.ndarray) -> np.ndarray:
        """``(n,)`` seconds → ``(n, 4, 4)`` ``T_world_cam`` of camera 2."""
        return self.vehicle_poses(t) @ T_IMU_CAM

    def kinematics(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Rotation, world velocity/acceleration and body angular rate at ``(n,)`` seconds.

        Returns:
            ``rotation (n, 3, 3)`` R_world_imu, ``velocity (n, 3)`` m/s, ``acceleration
            (n, 3)`` m/s² (both world frame), ``angular_rate (n, 3)`` rad/s (body frame).
        """
        t = np.asarray(t, dtype=np.float64)
        return {
            "rotation": self.rotation(t).as_matrix(),
            "velocity": self.position(t, 1),
            "acceleration": self.position(t, 2),
            "angular_rate": self.rotation(t, 1),
        }

    def route(self) -> np.ndarray:
        """``(n, 2)`` the car's path on the ground, one point a frame period (the world is
        built along it)."""
        t = np.arange(0.0, self.duration + 1e-9, FRAME_PERIOD_S)
        return self.position(t)[:, :2]


@dataclass(frozen=True)
class DrivePlan:
    """The control knots of a random drive: between knots each signal follows a smoothstep.

    Attributes:
        times: ``(K,)`` knot times (s), increasing, ``times[0] = 0``.
        speed: ``(K,)`` m/s.
        yaw_rate: ``(K,)`` rad/s.
    """

    times: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray

    def evaluate(self, t: np.ndarray, order: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Speed and yaw rate (or their ``order``-th derivative, 0–2) at ``(n,)`` seconds."""
        t = np.clip(np.asarray(t, dtype=np.float64), self.times[0], self.times[-1])
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        span = self.times[i + 1] - self.times[i]
        s = (t - self.times[i]) / span
        weight = _smoothstep(s, order) / span**order
        speed = (self.speed[i] if order == 0 else 0.0) + (
            self.speed[i + 1] - self.speed[i]
        ) * weight
        yaw = (self.yaw_rate[i] if order == 0 else 0.0) + (
            self.yaw_rate[i + 1] - self.yaw_rate[i]
        ) * weight
        return speed, yaw


def _smoothstep(s: np.ndarray, order: int = 0) -> np.ndarray:
    """Quintic smoothstep ``6s⁵ − 15s⁴ + 10s³`` (C²: flat at both ends) or a derivative."""
    if order == 0:
        return s**3 * (s * (6 * s - 15) + 10)
    if order == 1:
        return 30 * s**2 * (s - 1) ** 2
    if order == 2:
        return 60 * s * (s - 1) * (2 * s - 1)
    raise ValueError(f"order {order} not in 0..2")


def plan_drive(
    duration: float, rng: np.random.Generator, motion: Motion | None = None
) -> DrivePlan:
    """Random manoeuvres covering at least ``duration`` seconds.

    Manoeuvres (nominal :class:`~vsvio.sim.style.Motion` ranges): cruise (2–8 s,
    straight or a gentle curve of radius 80–400 m), change speed (3–15 m/s, 0.8–2.5 m/s²
    accelerating, 1–3 m/s² braking), stop (1–5 s standing), and a 90° turn (slow to 3.5–6 m/s,
    radius 8–15 m, yaw rate ≤ 0.7 rad/s). ``motion`` gives other ranges and probabilities.
    """
    m = motion or Motion()
    knots: list[tuple[float, float, float]] = []
    v = 0.0 if rng.random() < m.start_standing else float(rng.uniform(*m.start_speed))
    t = 0.0
    knots.append((t, v, 0.0))

    def seg(length: float, v_end: float, w_end: float) -> None:
        nonlocal t, v
        t += max(float(length), 0.2)
        v = float(v_end)
        knots.append((t, v, float(w_end)))

    def change_speed(target: float) -> None:
        accel = rng.uniform(*m.accel) if target > v else rng.uniform(*m.brake)
        # The smoothstep's peak slope is 1.875·Δv/T.
        seg(1.875 * abs(target - v) / accel, target, 0.0)

    while t < duration + 1.0:
        if v < 0.5:  # standing: the only way on is to accelerate
            change_speed(float(rng.uniform(*m.restart_speed)))
            continue
        choice = rng.choice(["cruise", "speed", "stop", "turn"], p=list(m.manoeuvres))
        if choice == "cruise":
            hold = rng.uniform(*m.cruise_s)
            if rng.random() < m.curve_share:
                curvature = rng.choice([-1.0, 1.0]) / rng.uniform(*m.curve_radius)
                w = float(np.clip(v * curvature, -0.25, 0.25))
                ramp = rng.uniform(1.5, 3.0)
                seg(ramp, v, w)
                seg(hold, v, w)
                seg(ramp, v, 0.0)
            else:
                seg(hold, v, 0.0)
        elif choice == "speed":
            change_speed(float(rng.uniform(*m.speed_range)))
        elif choice == "stop":
            change_speed(0.0)
            seg(rng.uniform(*m.stop_s), 0.0, 0.0)
        else:
            low, high = m.turn_speed
            if not low <= v <= high:
                change_speed(float(rng.uniform(low, high)))
            radius = rng.uniform(*m.turn_radius)
            # A fixed angle (nominal: 90°) draws nothing, so the nominal stream is unchanged.
            low, high = m.turn_angle_deg
            angle = np.radians(low if low == high else rng.uniform(low, high))
            w_max = min(v / radius, MAX_YAW_RATE)
            ramp = rng.uniform(1.0, 2.0)
            # The heading change is w_max·(ramp + hold): each smoothstep ramp adds w_max·ramp/2.
            ramp = min(ramp, angle / w_max)
            hold = angle / w_max - ramp
            sign = rng.choice([-1.0, 1.0])
            seg(ramp, v, sign * w_max)
            if hold > 1e-3:
                t += hold
                knots.append((t, v, sign * w_max))
            seg(ramp, v, 0.0)
    table = np.asarray(knots)
    return DrivePlan(times=table[:, 0], speed=table[:, 1], yaw_rate=table[:, 2])


def random_drive(
    frames: int,
    seed: int | np.random.Generator,
    ground: Ground | None = None,
    motion: Motion | None = None,
) -> tuple[Trajectory, DrivePlan, Ground]:
    """A seeded car-like drive long enough for ``frames`` frames at 10 Hz.

    Args:
        frames: number of camera frames (≥ 2).
        seed: an integer seed or a numpy Generator.
        ground: the surface to drive on; a random :class:`WaveGround` (grades up to the
            motion's ``max_grade``) when ``None``.
        motion: speed profile, manoeuvre mix and turn ranges; nominal when ``None``.

    Returns:
        ``(trajectory, plan, ground)``.
    """
    if frames < 2:
        raise SimulationError(f"a drive needs at least 2 frames, got {frames}")
    rng = np.random.default_rng(seed)
    motion = motion or Motion()
    ground = WaveGround.random(rng, motion.max_grade) if ground is None else ground
    duration = (frames - 1) / FRAME_RATE
    plan = plan_drive(duration, rng, motion)
    heading0 = float(rng.uniform(-np.pi, np.pi))

    # Integrate heading and position finely (1 kHz), then keep 100 Hz knots for the splines.
    fine_step = 1e-3
    fine = np.arange(0.0, duration + 0.1 + fine_step / 2, fine_step)
    speed, yaw_rate = plan.evaluate(fine)
    heading = heading0 + cumulative_trapezoid(yaw_rate, fine, initial=0.0)
    xy = np.stack(
        [
            cumulative_trapezoid(speed * np.cos(heading), fine, initial=0.0),
            cumulative_trapezoid(speed * np.sin(heading), fine, initial=0.0),
        ],
        axis=1,
    )
    stride = int(round(1.0 / (IMU_RATE * fine_step)))
    knots_t = fine[::stride]
    xy, heading = xy[::stride], heading[::stride]
    speed, yaw_rate = speed[::stride], yaw_rate[::stride]
    accel, _ = plan.evaluate(knots_t, order=1)

    slope = ground.gradient(xy)
    forward = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    left = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    pitch = -np.arctan(np.sum(slope * forward, axis=1)) - BODY_PITCH * accel
    roll = np.arctan(np.sum(slope * left, axis=1)) + BODY_ROLL * speed * yaw_rate
    position = np.column_stack([xy, ground.height(xy) + IMU_HEIGHT])
    rotation = Rotation.from_euler("xyz", np.stack([roll, pitch, heading], axis=1))
    trajectory = Trajectory(
        position=CubicSpline(knots_t, position, axis=0),
        rotation=RotationSpline(knots_t, rotation),
        duration=duration,
    )
    logger.debug("planned a %.1f s drive with %d knots", duration, len(plan.times))
    return trajectory, plan, ground


def retimed_camera_poses(
    poses: np.ndarray, speed: float, frame_rate: float = FRAME_RATE
) -> np.ndarray:
    """The camera poses of the same route driven ``speed`` times as fast, at ``frame_rate``.

    Splines through the given poses (positions cubic, rotations a ``RotationSpline``, as
    :func:`trajectory_from_camera_poses` fits them) are sampled every ``speed / frame_rate``
    seconds: every speed and turn rate is multiplied by ``speed``, the path is the same. A
    training set gains the speeds its drives lack (docs/generalization.md E41).

    Args:
        poses: ``(N, 4, 4)`` camera poses at ``frame_rate``.
        speed: the factor, in ``[0.25, 4]``; ``1`` returns ``poses`` unchanged.

    Returns:
        ``(M, 4, 4)`` poses, ``M = floor((N - 1) / speed) + 1``, the first one ``poses[0]``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if not (np.isfinite(speed) and 0.25 <= speed <= 4.0):
        raise SimulationError(f"speed must lie in 0.25..4, got {speed!r}")
    if speed == 1.0:
        return poses
    count = int(np.floor((len(poses) - 1) / speed + 1e-9)) + 1
    if count < 2:
        raise SimulationError(f"{len(poses)} poses played {speed:g}x as fast leave {count}")
    times = np.arange(len(poses)) / frame_rate
    new_times = np.minimum(np.arange(count) * speed / frame_rate, times[-1])
    position = CubicSpline(times, poses[:, :3, 3], axis=0)(new_times)
    rotation = RotationSpline(times, Rotation.from_matrix(poses[:, :3, :3]))(new_times)
    out = np.tile(np.eye(4), (count, 1, 1))
    out[:, :3, :3] = rotation.as_matrix()
    out[:, :3, 3] = position
    out[0] = poses[0]  # exactly (a KITTI file's identity), not the splines' rounding of it
    return out


def trajectory_from_camera_poses(
    poses: np.ndarray, frame_rate: float = FRAME_RATE
) -> tuple[Trajectory, np.ndarray, GridGround]:
    """A continuous trajectory through given camera poses (e.g. a KITTI ground-truth file).

    The world frame is the first frame's vehicle frame (x forward, y left, z up), so that the
    ground is roughly ``z = -IMU_HEIGHT``. Splines interpolate the vehicle poses at the frame
    times, and the ground is fitted under the route.

    Args:
        poses: ``(N, 4, 4)`` camera 2 poses in any world frame (KITTI: the first camera's).
        frame_rate: Hz.

    Returns:
        ``(trajectory, T_world_pose_frame (4, 4), ground)``, where the middle term maps the
        pose file's world frame into the simulator's world: ``T_world_cam = M @ poses[k]``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 2:
        raise SimulationError(f"need at least 2 camera poses (N, 4, 4), got {poses.shape}")
    frame_to_world = T_IMU_CAM @ invert(poses[0])
    vehicle = frame_to_world @ poses @ T_CAM_IMU
    times = np.arange(len(poses)) / frame_rate
    rotation = Rotation.from_matrix(vehicle[:, :3, :3])
    trajectory = Trajectory(
        position=CubicSpline(times, vehicle[:, :3, 3], axis=0),
        rotation=RotationSpline(times, rotation),
        duration=float(times[-1]),
    )
    # Road points: IMU_HEIGHT below the IMU along the vehicle's up axis.
    road = vehicle[:, :3, 3] - IMU_HEIGHT * vehicle[:, :3, 2]
    return trajectory, frame_to_world, GridGround.from_route(road)
