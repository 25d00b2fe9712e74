"""Fixed sensor geometry of the simulated car: KITTI-like intrinsics and camera→IMU extrinsic.

Frames:

* **IMU / vehicle** (``imu``): x forward, y left, z up, origin at the IMU, 0.93 m above the
  road (as the OXTS unit of the KITTI car).
* **Camera** (``cam``, KITTI ``image_2``, the rendering camera ``P2``): x right, y down,
  z forward, 1.65 m above the road.

``T_A_B`` maps points of frame B into frame A: ``p_A = T_A_B @ p_B``. Camera poses written to
``poses/NN.txt`` are ``T_world_cam = T_world_imu @ T_IMU_CAM``. The datasets code imports
``T_IMU_CAM`` / ``T_CAM_IMU`` from here, so this module is the single source of the extrinsic.
"""

from __future__ import annotations

import numpy as np

from vsvio.errors import SimulationError

IMU_HEIGHT = 0.93  # m above the road, as the KITTI OXTS unit
CAMERA_HEIGHT = 1.65  # m above the road, as the KITTI cameras

# Camera axes expressed in the IMU frame: cam z (forward) = imu x, cam x (right) = imu -y,
# cam y (down) = imu -z. The columns of R_IMU_CAM are the camera axes in IMU coordinates.
R_IMU_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
# Camera 2 position in the IMU frame, from the KITTI 2011_09_30 calibration chain
# (IMU→Velodyne→cam0) plus cam2's 6 cm offset to the left of cam0.
T_IMU_CAM_TRANSLATION = np.array([1.08, -0.27, CAMERA_HEIGHT - IMU_HEIGHT])

T_IMU_CAM = np.eye(4)
T_IMU_CAM[:3, :3] = R_IMU_CAM
T_IMU_CAM[:3, 3] = T_IMU_CAM_TRANSLATION
T_IMU_CAM.setflags(write=False)

T_CAM_IMU = np.eye(4)
T_CAM_IMU[:3, :3] = R_IMU_CAM.T
T_CAM_IMU[:3, 3] = -R_IMU_CAM.T @ T_IMU_CAM_TRANSLATION
T_CAM_IMU.setflags(write=False)

# KITTI odometry P2 at its native 1241×376 (sequence 00-02).
KITTI_SIZE = (376, 1241)  # (H, W) pixels
KITTI_FX = 718.856
KITTI_CX = 607.1928
KITTI_CY = 185.2157
# Camera centres along the camera x axis relative to cam2 (m): cam0 is 6 cm to its right, the
# stereo baseline is 0.54 m, so KITTI's four rectified cameras keep their arrangement.
CAMERA_OFFSETS = {"P0": 0.06, "P1": 0.06 + 0.54, "P2": 0.0, "P3": 0.54}


def intrinsics(resolution: tuple[int, int]) -> np.ndarray:
    """KITTI P2 intrinsics scaled to ``resolution = (H, W)``.

    Pixel centres sit at integer coordinates (``u = fx·X/Z + cx`` is the column index), as in
    KITTI. Each axis is scaled by its own ratio, so ``fx != fy`` for aspect ratios other than
    KITTI's.

    Returns:
        ``(3, 3)`` float64 camera matrix.
    """
    height, width = _check_resolution(resolution)
    sx = width / KITTI_SIZE[1]
    sy = height / KITTI_SIZE[0]
    # Scale about pixel edges (-0.5) so that the image footprint maps exactly.
    return np.array(
        [
            [KITTI_FX * sx, 0.0, (KITTI_CX + 0.5) * sx - 0.5],
            [0.0, KITTI_FX * sy, (KITTI_CY + 0.5) * sy - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


def calib_matrices(camera_matrix: np.ndarray) -> dict[str, np.ndarray]:
    """KITTI-style ``calib.txt`` entries for a rendering camera matrix.

    ``P2 = K [I | 0]`` is the rendering camera (the poses are its poses); ``P0``, ``P1``,
    ``P3`` are KITTI's other rectified cameras placed by :data:`CAMERA_OFFSETS`. ``Tr`` is
    ``T_CAM_IMU`` (IMU/vehicle → camera 2); real KITTI stores Velodyne → cam0 there, and the
    simulator has no Velodyne.

    Returns:
        ``{"P0", "P1", "P2", "P3", "Tr"}`` → ``(3, 4)`` float64.
    """
    k = np.asarray(camera_matrix, dtype=np.float64)
    out: dict[str, np.ndarray] = {}
    for name, offset in CAMERA_OFFSETS.items():
        # A camera `offset` metres to the right sees x_cam = x_cam2 - offset.
        out[name] = k @ np.hstack([np.eye(3), np.array([[-offset], [0.0], [0.0]])])
    out["Tr"] = np.array(T_CAM_IMU[:3, :])
    return out


def _check_resolution(resolution: tuple[int, int]) -> tuple[int, int]:
    try:
        height, width = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise SimulationError(f"resolution must be (height, width), got {resolution!r}") from None
    if height < 8 or width < 8 or height > 4096 or width > 4096:
        raise SimulationError(f"resolution {height}x{width} is outside 8..4096 pixels per side")
    return height, width
