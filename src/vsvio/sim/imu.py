"""IMU synthesis: specific force and angular rate in the vehicle frame, at 100 Hz.

``f = R_world_imuᵀ (a_world − g)`` with ``g = (0, 0, −9.81)`` (world z up), so a car at
rest reads ``az ≈ +9.81``; ``ω`` is the body-frame angular rate. Both come from the
derivatives of the continuous trajectory's splines, and sample ``10k`` falls exactly on
frame ``k`` as in the real KITTI files. Noise is white noise plus a bias random walk with
OXTS-RT3003-like defaults (vibration of a moving car included in the white noise).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from vsvio.data.frame_grid import frame_grid
from vsvio.errors import SimulationError
from vsvio.sim.drives import FRAME_RATE, IMU_RATE, Trajectory

GRAVITY = 9.81  # m/s²


@dataclass(frozen=True)
class ImuNoise:
    """Continuous-time IMU noise parameters.

    Attributes:
        accel_noise_density: white noise, m/s²/√Hz.
        gyro_noise_density: white noise, rad/s/√Hz.
        accel_bias_walk: bias random walk, m/s³/√Hz.
        gyro_bias_walk: bias random walk, rad/s²/√Hz.
        accel_bias_initial: standard deviation of the initial bias, m/s².
        gyro_bias_initial: standard deviation of the initial bias, rad/s.
    """

    accel_noise_density: float = 0.01
    gyro_noise_density: float = 3e-4
    accel_bias_walk: float = 1e-3
    gyro_bias_walk: float = 2e-5
    accel_bias_initial: float = 0.02
    gyro_bias_initial: float = 5e-4

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def imu_times(frames: int) -> np.ndarray:
    """``(10(N-1)+1,)`` sample times (s) for ``frames`` frames: sample ``10k`` = frame ``k``."""
    return frame_grid(np.arange(frames) / FRAME_RATE)


def synthesize_imu(trajectory: Trajectory, times: np.ndarray) -> np.ndarray:
    """Noise-free IMU samples of a trajectory.

    Args:
        trajectory: the continuous vehicle trajectory.
        times: ``(M,)`` sample times in seconds.

    Returns:
        ``(M, 6)`` float64 ``ax ay az`` (m/s², gravity included) and ``wx wy wz`` (rad/s),
        vehicle frame (x forward, y left, z up).
    """
    kin = trajectory.kinematics(times)
    gravity = np.array([0.0, 0.0, -GRAVITY])
    specific_world = kin["acceleration"] - gravity
    specific_body = np.einsum("nji,nj->ni", kin["rotation"], specific_world)  # Rᵀ f
    return np.concatenate([specific_body, kin["angular_rate"]], axis=1)


def add_noise(
    imu: np.ndarray, noise: ImuNoise, rng: np.random.Generator, rate: float = IMU_RATE
) -> np.ndarray:
    """Add white noise and a random-walk bias to ``(M, 6)`` samples taken at ``rate`` Hz."""
    imu = np.asarray(imu, dtype=np.float64)
    if imu.ndim != 2 or imu.shape[1] != 6:
        raise SimulationError(f"IMU samples must be (M, 6), got {imu.shape}")
    dt = 1.0 / rate
    m = len(imu)
    white_sd = np.array([noise.accel_noise_density] * 3 + [noise.gyro_noise_density] * 3)
    walk_sd = np.array([noise.accel_bias_walk] * 3 + [noise.gyro_bias_walk] * 3)
    initial_sd = np.array([noise.accel_bias_initial] * 3 + [noise.gyro_bias_initial] * 3)
    bias = initial_sd * rng.standard_normal(6) + np.cumsum(
        walk_sd * np.sqrt(dt) * rng.standard_normal((m, 6)), axis=0
    )
    # A density σ (unit/√Hz) sampled at rate r has a per-sample deviation σ·√r.
    white = white_sd * np.sqrt(rate) * rng.standard_normal((m, 6))
    return imu + bias + white
