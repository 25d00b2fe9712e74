"""Exact optical flow of a static scene from z-depth, two camera poses and the intrinsics.

Every pixel of frame t is back-projected with its depth, moved into camera t+1 and projected
again; the flow is where it lands minus where it started. The world is static, so this is
the true motion of every surface point (KITTI convention: ``u`` right, ``v`` down, pixels).
A pixel has no flow when it sees the sky, lands behind camera t+1 or outside its image, or
(given frame t+1's depth) is hidden there behind something nearer.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from vsvio.sim.render import NEAR

#: A point counts as hidden at t+1 when its depth there exceeds the rendered surface's depth
#: by more than this fraction.
OCCLUSION_TOLERANCE = 0.05


def flow_from_depth(
    depth_t: np.ndarray,
    T_t: np.ndarray,
    T_t1: np.ndarray,
    K: np.ndarray,
    depth_t1: np.ndarray | None = None,
    occlusion_tolerance: float = OCCLUSION_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Forward flow from frame t to frame t+1 of a static scene.

    Args:
        depth_t: ``(H, W)`` camera z-depth of frame t (m); 0, negative or non-finite = none
            (sky).
        T_t: ``(4, 4)`` ``T_world_cam`` of frame t.
        T_t1: ``(4, 4)`` ``T_world_cam`` of frame t+1 (any world frame shared with ``T_t``).
        K: ``(3, 3)`` intrinsics; pixel centres at integer coordinates.
        depth_t1: ``(H, W)`` z-depth of frame t+1; when given, pixels hidden at t+1 are
            invalid.
        occlusion_tolerance: see :data:`OCCLUSION_TOLERANCE`.

    Returns:
        ``(flow (H, W, 2) float32 px, valid (H, W) bool)``; invalid pixels have zero flow.
        Valid pixels land inside ``[0, W-1] × [0, H-1]`` of frame t+1, so frame t+1 can be
        sampled bilinearly there.
    """
    depth = np.asarray(depth_t, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    T_t = np.asarray(T_t, dtype=np.float64)
    T_t1 = np.asarray(T_t1, dtype=np.float64)
    if depth.ndim != 2 or K.shape != (3, 3) or T_t.shape != (4, 4) or T_t1.shape != (4, 4):
        raise ValueError(
            f"need depth (H, W), K (3, 3), poses (4, 4); got {depth.shape}, {K.shape}, "
            f"{T_t.shape}, {T_t1.shape}"
        )
    height, width = depth.shape
    seen = np.isfinite(depth) & (depth > 0)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T  # z = 1
    points = rays * np.where(seen, depth, 1.0)[..., None]  # camera t (m)

    # inv(T_t1) @ T_t without forming the inverse: R1ᵀ (R0 p + t0 − t1).
    rot = T_t1[:3, :3].T @ T_t[:3, :3]
    shift = T_t1[:3, :3].T @ (T_t[:3, 3] - T_t1[:3, 3])
    moved = points @ rot.T + shift  # camera t+1 (m)
    z1 = moved[..., 2]
    front = z1 > NEAR
    pixel = (moved / np.where(front, z1, 1.0)[..., None]) @ K.T
    x1, y1 = pixel[..., 0], pixel[..., 1]
    inside = (x1 >= 0) & (x1 <= width - 1) & (y1 >= 0) & (y1 <= height - 1)
    valid = seen & front & inside

    if depth_t1 is not None:
        depth1 = np.asarray(depth_t1, dtype=np.float64)
        if depth1.shape != depth.shape:
            raise ValueError(f"depth_t1 is {depth1.shape}, depth_t {depth.shape}")
        # Inverse depth is affine in the pixel coordinates on a plane, so bilinear sampling
        # is exact on the road and on box faces, where sampling depth itself is not (a
        # pixel of far road spans tens of metres). The sky samples as 0: never hiding.
        inverse = np.where(np.isfinite(depth1) & (depth1 > 0), 1.0 / np.maximum(depth1, 1e-12), 0.0)
        at = np.flatnonzero(valid)
        there = ndimage.map_coordinates(
            inverse, [y1.reshape(-1)[at], x1.reshape(-1)[at]], order=1, mode="nearest"
        )
        hidden = z1.reshape(-1)[at] * there > 1.0 + occlusion_tolerance
        valid.reshape(-1)[at[hidden]] = False

    flow = np.stack([x1 - u, y1 - v], axis=-1)
    flow[~valid] = 0.0
    return flow.astype(np.float32), valid
