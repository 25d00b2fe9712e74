"""The rotation the gyroscope measured over a frame gap, as the pose regressor's prior.

With ``model.rotation_prior=gyro`` the network regresses a *correction* to the gyro's
rotation instead of the whole rotation: ``angles = gyro_euler(imu window) + residual``. A
small LSTM cannot regress a rotation to the 1e-3 rad a frame that a gyro integrates for free,
and rotation drift dominates t_rel over 100–800 m segments (docs/generalization.md, E5: the
true rotation in place of the regressed one cut the tiny model's unseen-world t_rel from 10.5
to 4.7 %, and the gyro's alone to 4.8 %). The paper regresses the whole pose; the ``paper``
preset keeps that (``rotation_prior=none``) so that its published checkpoints import.

The IMU is in vsvio's vehicle frame (x forward, y left, z up) and the pose in the camera
frame (x right, y down, z forward), related by :data:`CAMERA_FROM_VEHICLE`, KITTI's and the
simulator's mounting. Pure torch, differentiable, batched.
"""

from __future__ import annotations

import torch

from vsvio.conventions import IMU_PERIOD_S

#: Rotation camera ← vehicle: camera x = -vehicle y, camera y = -vehicle z, camera z = vehicle x.
CAMERA_FROM_VEHICLE = ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0))


def rodrigues(rotvec: torch.Tensor) -> torch.Tensor:
    """Rotation vectors ``(..., 3)`` (rad) → rotation matrices ``(..., 3, 3)``."""
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)[..., None]  # (..., 1, 1)
    theta = theta2.clamp_min(1e-24).sqrt()
    small = theta2 < 1e-8
    # sin(θ)/θ and (1 - cos θ)/θ², with their Taylor series near 0 (no 0/0)
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / theta2.clamp_min(1e-24))
    x, y, z = rotvec.unbind(-1)
    zero = torch.zeros_like(x)
    skew = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).view(*rotvec.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(skew)
    return eye + a * skew + b * (skew @ skew)


def matrix_from_euler(angles: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` angles ``[rx, ry, rz]`` → ``(..., 3, 3)`` ``R = Rz·Ry·Rx``, the inverse of
    :func:`euler_from_matrix`."""
    cx, cy, cz = torch.cos(angles).unbind(-1)
    sx, sy, sz = torch.sin(angles).unbind(-1)
    rows = [
        cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx,
        sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx,
        -sy, cy * sx, cy * cx,
    ]  # fmt: skip
    return torch.stack(rows, -1).view(*angles.shape[:-1], 3, 3)


def euler_from_matrix(rotation: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 3)`` → ``(..., 3)`` angles ``[rx, ry, rz]`` with ``R = Rz·Ry·Rx``
    (vsvio's convention, scipy's ``"xyz"``)."""
    rx = torch.atan2(rotation[..., 2, 1], rotation[..., 2, 2])
    ry = torch.asin((-rotation[..., 2, 0]).clamp(-1.0, 1.0))
    rz = torch.atan2(rotation[..., 1, 0], rotation[..., 0, 0])
    return torch.stack([rx, ry, rz], -1)


def gyro_euler(windows: torch.Tensor) -> torch.Tensor:
    """The camera's rotation over each frame gap from the gyro samples of its window.

    Args:
        windows: ``(..., 11, 6)`` IMU windows, ``wx wy wz`` (rad/s, vehicle frame) in the
            last three columns; sample 0 on frame t, sample 10 on frame t+1.

    Returns:
        ``(..., 3)`` Euler angles (rad) of ``inv(R_t)·R_{t+1}`` in the camera frame,
        integrated over the 10 intervals with the trapezoidal rate of each.
    """
    omega = windows[..., 3:].to(torch.float64 if windows.dtype == torch.float64 else torch.float32)
    steps = 0.5 * (omega[..., :-1, :] + omega[..., 1:, :]) * IMU_PERIOD_S  # (..., 10, 3)
    parts = rodrigues(steps)
    rotation = parts[..., 0, :, :]
    for k in range(1, parts.shape[-3]):  # body-frame increments compose on the right
        rotation = rotation @ parts[..., k, :, :]
    c = torch.tensor(CAMERA_FROM_VEHICLE, dtype=rotation.dtype, device=rotation.device)
    return euler_from_matrix(c @ rotation @ c.T).to(windows.dtype)
