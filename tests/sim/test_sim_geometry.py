"""The rendered images carry true multi-view geometry (read back from the files on disk)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from helpers.kitti import read_depth
from vsvio.geometry import invert
from vsvio.trajectory_io import read_kitti

BOUND = 0.5  # warped error must be at most half the error without motion compensation


def _load(root):
    seq = root / "sequences" / "00"
    lines = dict(line.split(":", 1) for line in (seq / "calib.txt").read_text().splitlines())
    p2 = np.array(lines["P2"].split(), dtype=float).reshape(3, 4)
    grey = [
        np.array(Image.open(p)).astype(np.float64).mean(axis=2)
        for p in sorted((seq / "image_2").glob("*.png"))
    ]
    depth = [read_depth(p) for p in sorted((seq / "depth_2").glob("*.png"))]
    return grey, depth, p2[:, :3], read_kitti(root / "poses" / "00.txt")


def _project(depth_t, k, rel):
    """Pixel coordinates ``(u, v)`` in frame t+1 and depth there of every pixel of frame t."""
    h, w = depth_t.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    points = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(k).T * depth_t[..., None]
    to_t1 = invert(rel)
    q = points @ to_t1[:3, :3].T + to_t1[:3, 3]
    z = np.maximum(q[..., 2], 1e-6)
    return k[0, 0] * q[..., 0] / z + k[0, 2], k[1, 1] * q[..., 1] / z + k[1, 2], q[..., 2]


def covisible(depth_t, depth_t1, k, rel):
    """Pixels of frame t seen in t+1 under the *true* pose: inside, and not occluded there.

    The mask belongs to the scene, not to the pose under test, so the perturbed-pose check
    uses the same pixels.
    """
    h, w = depth_t.shape
    uu, vv, z = _project(depth_t, k, rel)
    inside = (depth_t > 0) & (z > 0.1) & (uu >= 0) & (uu <= w - 1) & (vv >= 0) & (vv <= h - 1)
    seen = ndimage.map_coordinates(depth_t1, [vv, uu], order=0, mode="nearest")
    return inside & (np.abs(seen - z) < 0.05 * z + 0.1)


def photometric_errors(img_t, img_t1, depth_t, k, rel, mask):
    """Mean |I_t − warp(I_{t+1})| with pose ``rel = inv(P_t) P_{t+1}``, and the unwarped error.

    Both are averaged over ``mask`` (pixels projecting outside frame t+1 are dropped).
    """
    h, w = img_t.shape
    uu, vv, z = _project(depth_t, k, rel)
    ok = mask & (z > 0.1) & (uu >= 0) & (uu <= w - 1) & (vv >= 0) & (vv <= h - 1)
    assert ok.mean() > 0.3
    warped = ndimage.map_coordinates(img_t1, [vv[ok], uu[ok]], order=1)
    return np.abs(warped - img_t[ok]).mean(), np.abs(img_t1[ok] - img_t[ok]).mean()


@pytest.fixture(scope="module")
def pairs(exact_root):
    grey, depth, k, poses = _load(exact_root)
    rel = invert(poses[:-1]) @ poses[1:]
    moved = np.flatnonzero(np.linalg.norm(rel[:, :3, 3], axis=1) >= 0.5)
    assert len(moved) >= 6, "the drive should move at least 0.5 m in most frame gaps"
    chosen = np.random.default_rng(0).choice(moved, size=6, replace=False)
    return [
        (grey[i], grey[i + 1], depth[i], k, rel[i], covisible(depth[i], depth[i + 1], k, rel[i]))
        for i in sorted(chosen)
    ]


def test_warp_with_true_pose_halves_the_error(pairs):
    for img_t, img_t1, depth_t, k, rel, mask in pairs:
        assert mask.mean() > 0.4
        warped, unwarped = photometric_errors(img_t, img_t1, depth_t, k, rel, mask)
        assert warped <= BOUND * unwarped, (warped, unwarped)


@pytest.mark.parametrize("axis", [0, 1], ids=["x-right", "y-down"])
def test_warp_with_pose_off_by_30cm_fails_the_bound(pairs, axis):
    for img_t, img_t1, depth_t, k, rel, mask in pairs:
        wrong = rel.copy()
        wrong[axis, 3] += 0.3
        warped, unwarped = photometric_errors(img_t, img_t1, depth_t, k, wrong, mask)
        assert warped > BOUND * unwarped, (warped, unwarped)


def test_depth_of_the_road_matches_the_camera_height(exact_root):
    grey, depth, k, _ = _load(exact_root)
    d = depth[10]
    h = d.shape[0]
    # Bottom rows, image centre: the road just ahead. A level camera 1.65 m up sees it at
    # z = fy·1.65 / (v − cy); road grade and body pitch change that by a few per cent only.
    for v in (h - 1, h - 5, h - 10):
        expected = k[1, 1] * 1.65 / (v - k[1, 2])
        assert d[v, d.shape[1] // 2] == pytest.approx(expected, rel=0.08)
    assert np.all(d[0] >= 0) and (d == 0).any()  # sky has no depth


def test_geometry_holds_along_a_real_kitti_trajectory(tmp_path, shared_data):
    from vsvio.sim import simulate

    root = tmp_path / "k04"
    simulate(root, frames=16, resolution=(64, 208), noise=False, depth=True,
             trajectory=shared_data / "kitti" / "poses" / "04.txt")  # fmt: skip
    grey, depth, k, poses = _load(root)
    rel = invert(poses[:-1]) @ poses[1:]
    for i in (0, 7, 14):
        assert np.linalg.norm(rel[i, :3, 3]) > 0.5  # KITTI 04 is a fast straight drive
        mask = covisible(depth[i], depth[i + 1], k, rel[i])
        warped, unwarped = photometric_errors(grey[i], grey[i + 1], depth[i], k, rel[i], mask)
        assert warped <= BOUND * unwarped
        wrong = rel[i].copy()
        wrong[0, 3] += 0.3
        assert photometric_errors(grey[i], grey[i + 1], depth[i], k, wrong, mask)[0] > (
            BOUND * unwarped
        )
