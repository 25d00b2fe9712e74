"""Training augmentations: a geometry-consistent horizontal flip and photometric jitter.

The flip's sign changes are *derived* from the mirror, not typed in:

* Flipping an image left↔right is the camera seeing a world mirrored in its own x axis
  (camera frame x right, y down, z forward): ``M_c = diag(-1, 1, 1)``. The mirrored
  trajectory is ``P' = M P M`` (``M = diag(-1, 1, 1, 1)``), so every relative pose becomes
  ``M T M``: translation ``t' = M_c t`` and rotation ``R' = M_c R M_c``. Conjugating a rotation
  about axis ``n`` by a reflection gives a rotation about ``M_c n`` by ``det(M_c)·θ``, so with
  ``R = Rz·Ry·Rx`` the Euler angles become ``(rx, -ry, -rz)`` (diagonal of ``det·M_c``).
* The IMU lives in the vehicle frame (x forward, y left, z up). The same mirror seen there
  is ``M_v = R_vc M_c R_vcᵀ = diag(1, -1, 1)``. Specific force is a true vector (``a' = M_v a``);
  angular velocity is a pseudo-vector (``ω' = det(M_v) M_v ω``).

:func:`flip_signs` computes the resulting sign vectors from these matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

#: Camera axes (x right, y down, z forward) in vehicle axes (x forward, y left, z up):
#: column j is camera axis j expressed in the vehicle frame.
R_VEHICLE_FROM_CAMERA = np.array(
    [
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]
)

#: A horizontal image flip mirrors the camera frame's x axis.
CAMERA_MIRROR = np.diag([-1.0, 1.0, 1.0])


def flip_signs(
    mirror: np.ndarray = CAMERA_MIRROR, r_vehicle_from_camera: np.ndarray = R_VEHICLE_FROM_CAMERA
) -> tuple[np.ndarray, np.ndarray]:
    """Sign vectors that a camera-frame mirror induces on the IMU and pose channels.

    Args:
        mirror: ``(3, 3)`` reflection in the camera frame.
        r_vehicle_from_camera: ``(3, 3)`` rotation from camera to vehicle axes.

    Returns:
        ``(imu_signs (6,), pose_signs (6,))`` for ``[ax ay az wx wy wz]`` and
        ``[rx ry rz tx ty tz]``.

    Raises:
        ValueError: when the mirror is not diagonal in both frames (then no per-channel sign
            flip exists; a full matrix would be needed).
    """
    det = float(np.linalg.det(mirror))
    mirror_vehicle = r_vehicle_from_camera @ mirror @ r_vehicle_from_camera.T
    for m in (mirror, mirror_vehicle):
        if not np.allclose(m, np.diag(np.diag(m))):
            raise ValueError("the mirror is not axis-aligned; signs cannot express it")
    vec_c, vec_v = np.diag(mirror), np.diag(mirror_vehicle)
    imu_signs = np.concatenate([vec_v, det * vec_v])  # specific force: vector; ω: pseudo-vector
    # R' = M R M: a rotation about M n by det(M)·θ; for Euler xyz each elementary angle maps
    # independently because M is diagonal, so angle i picks up det·M_ii.
    pose_signs = np.concatenate([det * vec_c, vec_c])
    return imu_signs, pose_signs


IMU_FLIP_SIGNS, POSE_FLIP_SIGNS = flip_signs()


def flip_window(
    images: torch.Tensor, imu: np.ndarray, poses: np.ndarray
) -> tuple[torch.Tensor, np.ndarray, np.ndarray]:
    """Mirror one training window left↔right.

    Args:
        images: ``(T+1, 3, h, w)`` (any dtype).
        imu: ``(10T+1, 6)`` vehicle-frame IMU.
        poses: ``(T, 6)`` relative poses ``[rx ry rz tx ty tz]``.

    Returns:
        The flipped ``(images, imu, poses)``.
    """
    return images.flip(-1), imu * IMU_FLIP_SIGNS, poses * POSE_FLIP_SIGNS


def photometric(
    images: torch.Tensor,
    rng: np.random.Generator,
    brightness: float = 0.2,
    colour: float = 0.1,
    gamma: float = 0.2,
) -> torch.Tensor:
    """Brightness, per-channel colour gain and gamma jitter, the same for every frame.

    One draw per window (not per frame), because a brightness jump between two frames
    would be a visual-odometry signal the real camera never produces.

    Args:
        images: ``(T+1, 3, h, w)`` uint8.
        rng: the source of the draw (seeded by the caller).
        brightness: gain drawn from ``[1-b, 1+b]``.
        colour: per-channel gain drawn from ``[1-c, 1+c]``.
        gamma: exponent drawn from ``[1-g, 1+g]``.

    Returns:
        ``(T+1, 3, h, w)`` uint8.
    """
    gain = rng.uniform(1.0 - brightness, 1.0 + brightness)
    channel = rng.uniform(1.0 - colour, 1.0 + colour, size=3)
    exponent = rng.uniform(1.0 - gamma, 1.0 + gamma)
    x = images.to(torch.float32) / 255.0
    x = x.pow_(exponent)
    scale = torch.as_tensor(gain * channel, dtype=torch.float32).view(1, 3, 1, 1)
    x = (x * scale).clamp_(0.0, 1.0)
    return x.mul_(255.0).round_().to(torch.uint8)


@dataclass
class Augment:
    """Training-time augmentation of one window.

    Attributes:
        flip_prob: probability of a horizontal flip (with IMU/pose sign changes).
        brightness: see :func:`photometric`; 0 disables.
        colour: see :func:`photometric`; 0 disables.
        gamma: see :func:`photometric`; 0 disables.
    """

    flip_prob: float = 0.5
    brightness: float = 0.2
    colour: float = 0.1
    gamma: float = 0.2

    def __call__(
        self,
        images: torch.Tensor,
        imu: np.ndarray,
        poses: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[torch.Tensor, np.ndarray, np.ndarray]:
        """Augment ``(images (T+1,3,h,w) uint8, imu (10T+1,6), poses (T,6))``."""
        if rng.random() < self.flip_prob:
            images, imu, poses = flip_window(images, imu, poses)
        if self.brightness or self.colour or self.gamma:
            images = photometric(images, rng, self.brightness, self.colour, self.gamma)
        return images, imu, poses
