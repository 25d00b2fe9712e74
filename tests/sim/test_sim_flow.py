"""Exact simulator flow: hand-worked cases of the geometry, and the files checked against
the images (backward warping) and against an independent reprojection of ``depth_2``."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image
from scipy import ndimage

from helpers.kitti import read_depth
from vsvio.data.flow_io import read_flow
from vsvio.geometry import make_pose
from vsvio.sim.flow import flow_from_depth
from vsvio.trajectory_io import read_kitti

K = np.array([[100.0, 0.0, 31.5], [0.0, 90.0, 23.5], [0.0, 0.0, 1.0]])
SHAPE = (48, 64)


def _grid():
    v, u = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]].astype(np.float64)
    return u, v


def test_forward_motion_towards_a_wall_expands_about_the_principal_point():
    # A wall 10 m ahead, the camera moves 2 m forward: x' − c = (x − c)·10/8.
    depth = np.full(SHAPE, 10.0)
    flow, valid = flow_from_depth(depth, np.eye(4), make_pose(np.eye(3), [0, 0, 2.0]), K)
    u, v = _grid()
    expect_u = (u - K[0, 2]) * 0.25
    expect_v = (v - K[1, 2]) * 0.25
    inside = (u + expect_u >= 0) & (u + expect_u <= 63) & (v + expect_v >= 0) & (v + expect_v <= 47)
    np.testing.assert_array_equal(valid, inside)  # the border leaves the view
    np.testing.assert_allclose(flow[..., 0][valid], expect_u[valid], atol=1e-4)
    np.testing.assert_allclose(flow[..., 1][valid], expect_v[valid], atol=1e-4)
    assert (flow[~valid] == 0).all()


def test_pure_rotation_is_a_homography_whatever_the_depth():
    rng = np.random.default_rng(0)
    depth = rng.uniform(2.0, 80.0, SHAPE)
    yaw = np.radians(2.0)  # about the camera's y axis (down): the scene moves sideways
    rot = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    flow, valid = flow_from_depth(depth, np.eye(4), make_pose(rot, np.zeros(3)), K)
    u, v = _grid()
    h = K @ rot.T @ np.linalg.inv(K)  # pixels of t → pixels of t+1
    p = np.stack([u, v, np.ones_like(u)], -1) @ h.T
    expect = p[..., :2] / p[..., 2:] - np.stack([u, v], -1)
    assert valid.mean() > 0.7
    np.testing.assert_allclose(flow[valid], expect[valid], atol=1e-4)
    # turning right (+y yaw) moves the scene left in the image
    assert (flow[valid][:, 0] < 0).all()


def test_sky_behind_and_hidden_pixels_are_invalid():
    depth = np.full(SHAPE, 10.0)
    depth[:10] = 0.0  # sky written as 0
    depth[10:12] = np.inf  # or as inf
    moving = make_pose(np.eye(3), [0.0, 0.0, 0.5])
    _, valid = flow_from_depth(depth, np.eye(4), moving, K)
    assert not valid[:12].any() and valid[20:30, 20:40].all()
    # moving 12 m forward puts the 10 m wall behind the camera
    _, valid = flow_from_depth(depth, np.eye(4), make_pose(np.eye(3), [0, 0, 12.0]), K)
    assert not valid.any()
    # at t+1 a post 3 m ahead covers the middle columns: the wall behind it is hidden there
    depth_t1 = np.full(SHAPE, 9.5)
    depth_t1[:, 28:36] = 3.0
    flow, valid = flow_from_depth(depth, np.eye(4), moving, K, depth_t1)
    landing = np.arange(SHAPE[1]) + flow[30, :, 0]
    hidden = (landing > 28.5) & (landing < 34.5)
    assert hidden.any() and not valid[30][hidden].any()
    assert valid[30][(landing < 26) | (landing > 37)][3:-3].all()


def test_sideways_motion_gives_parallax_inverse_to_depth():
    # Moving 0.5 m right, a point at depth Z moves u = −fx·0.5/Z in the image, v = 0.
    depth = np.repeat(np.linspace(2.0, 40.0, SHAPE[1])[None], SHAPE[0], axis=0)
    flow, valid = flow_from_depth(depth, np.eye(4), make_pose(np.eye(3), [0.5, 0, 0]), K)
    expect = -K[0, 0] * 0.5 / depth
    u, _ = _grid()
    np.testing.assert_array_equal(valid, u + expect >= 0)
    np.testing.assert_allclose(flow[..., 0][valid], expect[valid], rtol=1e-5)
    np.testing.assert_allclose(flow[..., 1], 0.0, atol=1e-5)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="depth"):
        flow_from_depth(np.ones((4, 4, 1)), np.eye(4), np.eye(4), K)
    with pytest.raises(ValueError, match="depth_t1"):
        flow_from_depth(np.ones((4, 4)), np.eye(4), np.eye(4), K, np.ones((4, 5)))


# -- the files written by the simulator --------------------------------------------------------


def _sequence(root):
    seq = root / "sequences" / "00"
    lines = dict(line.split(":", 1) for line in (seq / "calib.txt").read_text().splitlines())
    k = np.array(lines["P2"].split(), dtype=float).reshape(3, 4)[:, :3]
    return seq, k, read_kitti(root / "poses" / "00.txt")


def _grey(path):
    return np.asarray(Image.open(path), dtype=np.float64).mean(axis=2)


def test_flow_files_follow_the_layout(exact_root):
    seq, _, poses = _sequence(exact_root)
    names = sorted(p.name for p in (seq / "flow_2").iterdir())
    assert names == [f"{t:06d}.png" for t in range(len(poses) - 1)]
    flow, valid = read_flow(seq / "flow_2" / "000000.png")
    assert flow.shape == (96, 320, 2) and valid.mean() > 0.4
    config = yaml.safe_load((exact_root / "sim.yaml").read_text())
    assert config["flow"] is True and config["sequences"]["00"]["flow"] is True


def test_warping_frame_t1_by_the_flow_reproduces_frame_t(exact_root):
    seq, _, poses = _sequence(exact_root)
    step = np.linalg.norm(poses[1:, :3, 3] - poses[:-1, :3, 3], axis=1)
    moving = np.flatnonzero(step >= 0.5)  # the camera moves: no-flow is a poor guess
    assert len(moving) >= 6
    ratios = []
    for t in moving[:: max(1, len(moving) // 6)]:
        flow, valid = read_flow(seq / "flow_2" / f"{t:06d}.png")
        img_t, img_t1 = (
            _grey(seq / "image_2" / f"{t:06d}.png"),
            _grey(seq / "image_2" / f"{t + 1:06d}.png"),
        )
        v, u = np.mgrid[0 : img_t.shape[0], 0 : img_t.shape[1]]
        warped = ndimage.map_coordinates(
            img_t1, [v[valid] + flow[valid][:, 1], u[valid] + flow[valid][:, 0]], order=1
        )
        warp_error = np.abs(warped - img_t[valid]).mean()
        zero_error = np.abs(img_t1[valid] - img_t[valid]).mean()
        assert zero_error > 2.0
        ratios.append(warp_error / zero_error)
    # Measured: 0.25 on average, 0.19–0.35 (what is left is the resampling of fine texture
    # at 96×320); a wrong flow (poses swapped) gives more than 1.
    assert np.mean(ratios) < 0.3 and max(ratios) < 0.45, ratios


def test_flow_agrees_with_an_independent_reprojection_of_depth_2(exact_root):
    seq, k, poses = _sequence(exact_root)
    rng = np.random.default_rng(3)
    checked = 0
    for t in (4, 21, 40):
        flow, valid = read_flow(seq / "flow_2" / f"{t:06d}.png")
        depth = read_depth(seq / "depth_2" / f"{t:06d}.png")
        h, w = depth.shape
        to_t1 = np.linalg.inv(poses[t + 1]) @ poses[t]
        rows, cols = rng.integers(0, h, 400), rng.integers(0, w, 400)
        inside_count = valid_count = 0
        for r, c in zip(rows, cols, strict=True):
            z = float(depth[r, c])
            if z <= 0:  # sky or beyond the depth PNG's 256 m
                continue
            point = z * np.linalg.solve(k, [c, r, 1.0])
            moved = to_t1[:3, :3] @ point + to_t1[:3, 3]
            if moved[2] <= 0.1:
                assert not valid[r, c]
                continue
            x = k @ (moved / moved[2])
            if not (0 <= x[0] <= w - 1 and 0 <= x[1] <= h - 1):
                assert not valid[r, c], (t, r, c)
                continue
            inside_count += 1
            if valid[r, c]:
                valid_count += 1
                # depth_2 holds 1/256 m, flow_2 1/64 px: measured up to 0.06 px, median 0.004
                np.testing.assert_allclose(flow[r, c], x[:2] - [c, r], atol=0.1)
                checked += 1
        assert valid_count >= 0.85 * inside_count  # only occlusions are dropped
    assert checked > 300


def test_loader_and_cli_with_flow(tmp_path, capsys):
    from vsvio.cli import main
    from vsvio.data.kitti import KITTIOdometry

    root = tmp_path / "sim"
    code = main(["simulate", str(root), "--frames", "4", "--resolution", "16x48", "--flow"])
    assert code == 0, capsys.readouterr().err
    assert len(list((root / "sequences" / "00" / "flow_2").glob("*.png"))) == 3
    assert not (root / "sequences" / "00" / "depth_2").exists()  # flow needs no --depth
    assert len(KITTIOdometry(root)["00"]) == 4
