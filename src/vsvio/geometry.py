"""SE(3) poses, the paper's relative-pose vector and path accumulation (numpy + scipy only).

Conventions (shared by every module of vsvio):

* A pose is a 4×4 homogeneous matrix ``P`` mapping points of the body (camera) frame into the
  world frame; a trajectory is an array ``(N, 4, 4)``.
* The relative pose of frame gap ``t → t+1`` is ``inv(P_t) @ P_{t+1}``.
* Its 6-vector is ``[rx, ry, rz, tx, ty, tz]``: Euler angles in radians first, with
  ``R = Rz @ Ry @ Rx`` (scipy's extrinsic ``"xyz"``), then the translation in metres.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

EULER_SEQ = "xyz"  # extrinsic x, then y, then z: R = Rz·Ry·Rx


def rotation_from_euler(angles: np.ndarray) -> np.ndarray:
    """Rotation matrices from Euler angles.

    Args:
        angles: ``(..., 3)`` ``[rx, ry, rz]`` in radians.

    Returns:
        ``(..., 3, 3)`` with ``R = Rz @ Ry @ Rx``.
    """
    angles = np.asarray(angles, dtype=np.float64)
    flat = angles.reshape(-1, 3)
    mats = Rotation.from_euler(EULER_SEQ, flat).as_matrix()
    return mats.reshape(*angles.shape[:-1], 3, 3)


def euler_from_rotation(rotations: np.ndarray) -> np.ndarray:
    """Euler angles ``[rx, ry, rz]`` (radians) of ``(..., 3, 3)`` rotation matrices.

    At pitch ±90° the decomposition is not unique; scipy picks one valid answer, which still
    maps back to the same matrix, so its gimbal-lock warning is silenced.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    flat = rotations.reshape(-1, 3, 3)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*[Gg]imbal lock.*")
        angles = Rotation.from_matrix(flat).as_euler(EULER_SEQ)
    return angles.reshape(*rotations.shape[:-2], 3)


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Stack ``(..., 3, 3)`` rotations and ``(..., 3)`` translations into ``(..., 4, 4)``."""
    rotation = np.asarray(rotation, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    out = np.zeros((*rotation.shape[:-2], 4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def pose_from_vector(vec: np.ndarray) -> np.ndarray:
    """``(..., 6)`` ``[rx, ry, rz, tx, ty, tz]`` → ``(..., 4, 4)``."""
    vec = np.asarray(vec, dtype=np.float64)
    return make_pose(rotation_from_euler(vec[..., :3]), vec[..., 3:])


def vector_from_pose(pose: np.ndarray) -> np.ndarray:
    """``(..., 4, 4)`` → ``(..., 6)`` ``[rx, ry, rz, tx, ty, tz]``."""
    pose = np.asarray(pose, dtype=np.float64)
    return np.concatenate([euler_from_rotation(pose[..., :3, :3]), pose[..., :3, 3]], axis=-1)


def invert(pose: np.ndarray) -> np.ndarray:
    """Inverse of rigid ``(..., 4, 4)`` poses, using ``R^T`` rather than a general inverse."""
    pose = np.asarray(pose, dtype=np.float64)
    rot_t = np.swapaxes(pose[..., :3, :3], -1, -2)
    return make_pose(rot_t, -np.einsum("...ij,...j->...i", rot_t, pose[..., :3, 3]))


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for broadcastable ``(..., 4, 4)`` poses."""
    return np.matmul(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))


def relative_se3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose of ``b`` in the frame of ``a``: ``inv(a) @ b`` (so ``a @ result == b``)."""
    return compose(invert(a), b)


def relative_poses(poses: np.ndarray) -> np.ndarray:
    """Relative pose vectors of consecutive frames.

    Args:
        poses: ``(N, 4, 4)`` absolute poses.

    Returns:
        ``(N-1, 6)`` vectors of ``inv(P_t) @ P_{t+1}``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    return vector_from_pose(relative_se3(poses[:-1], poses[1:]))


def accumulate(rel: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Chain relative pose vectors into a trajectory.

    Args:
        rel: ``(N-1, 6)`` relative pose vectors.
        start: ``(4, 4)`` first pose; identity when ``None``.

    Returns:
        ``(N, 4, 4)`` with ``out[0] = start`` and ``out[t+1] = out[t] @ T(rel[t])``.
    """
    steps = pose_from_vector(np.asarray(rel, dtype=np.float64).reshape(-1, 6))
    out = np.empty((len(steps) + 1, 4, 4))
    out[0] = np.eye(4) if start is None else np.asarray(start, dtype=np.float64)
    for t, step in enumerate(steps):  # sequential by nature: each pose depends on the last
        out[t + 1] = out[t] @ step
    return out


def rotation_angle(rotations: np.ndarray) -> np.ndarray:
    """Rotation angle in radians of ``(..., 3, 3)`` matrices, as the KITTI devkit computes it."""
    rotations = np.asarray(rotations, dtype=np.float64)
    cos = (np.trace(rotations, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def rotation_error(rotations: np.ndarray) -> np.ndarray:
    """How far ``(..., 3, 3)`` matrices are from SO(3): ``max |R R^T - I|`` and ``|det - 1|``."""
    rotations = np.asarray(rotations, dtype=np.float64)
    gram = rotations @ np.swapaxes(rotations, -1, -2)
    ortho = np.abs(gram - np.eye(3)).max(axis=(-2, -1))
    return np.maximum(ortho, np.abs(np.linalg.det(rotations) - 1.0))


def path_length(poses: np.ndarray) -> np.ndarray:
    """Cumulative distance along a trajectory in metres, ``(N,)``, starting at 0."""
    pos = np.asarray(poses, dtype=np.float64)[:, :3, 3]
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])
