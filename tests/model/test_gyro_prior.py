"""The gyro rotation prior: scipy for the maths, a noise-free drive for the physics."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from vsvio.model import build_model
from vsvio.model.gyro_prior import (
    CAMERA_FROM_VEHICLE,
    euler_from_matrix,
    gyro_euler,
    matrix_from_euler,
    rodrigues,
)

vectors = st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3)


@settings(max_examples=50, deadline=None)
@given(vectors)
def test_rodrigues_and_euler_agree_with_scipy(v):
    rotvec = torch.tensor(v, dtype=torch.float64)
    matrix = rodrigues(rotvec)
    np.testing.assert_allclose(matrix.numpy(), Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    # compare as rotations: near rx, rz = ±π the same rotation has two angle triples
    angles = euler_from_matrix(matrix).numpy()
    assert abs(angles[1]) <= np.pi / 2 + 1e-12
    back = Rotation.from_euler("xyz", angles).as_matrix()
    np.testing.assert_allclose(back, matrix.numpy(), atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(vectors)
def test_matrix_from_euler_agrees_with_scipy(v):
    angles = torch.tensor(v, dtype=torch.float64)
    expected = Rotation.from_euler("xyz", v).as_matrix()
    np.testing.assert_allclose(matrix_from_euler(angles).numpy(), expected, atol=1e-12)


def test_tiny_rotations_have_no_nan_gradient():
    rotvec = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    rodrigues(rotvec).sum().backward()
    assert torch.isfinite(rotvec.grad).all()


def test_mounting_matches_the_simulator_extrinsics():
    from vsvio.sim.extrinsics import T_CAM_IMU

    np.testing.assert_array_equal(np.asarray(CAMERA_FROM_VEHICLE), np.asarray(T_CAM_IMU)[:3, :3])


def test_a_constant_yaw_rate_turns_the_camera_about_its_y_axis():
    # 0.5 rad/s about vehicle z (left turn) for 0.1 s: the camera yaws about its -y axis
    window = torch.zeros(11, 6, dtype=torch.float64)
    window[:, 5] = 0.5
    expected = Rotation.from_rotvec([0.0, -0.05, 0.0]).as_euler("xyz")
    np.testing.assert_allclose(gyro_euler(window).numpy(), expected, atol=1e-12)


def test_noise_free_drive_integrates_to_the_true_relative_rotations(tmp_path):
    from vsvio.data.kitti import KITTIOdometry
    from vsvio.geometry import relative_poses
    from vsvio.sim import simulate

    simulate(tmp_path, names=["00"], frames=60, noise=False, seed=3)
    seq = KITTIOdometry(tmp_path, ["00"]).sequences["00"]
    windows = np.stack([seq.imu_window(k) for k in range(len(seq) - 1)])
    prior = gyro_euler(torch.from_numpy(windows)).numpy()
    truth = relative_poses(seq.poses)[:, :3]
    assert np.abs(truth).max() > 0.01  # the drive does turn
    assert np.abs(prior - truth).max() < 2e-4  # rad a frame gap


def test_the_prior_is_added_only_when_configured():
    torch.manual_seed(0)
    images = torch.zeros(1, 3, 3, 64, 208)
    imu = torch.zeros(1, 21, 6)
    imu[..., 5] = 0.5
    with_prior = build_model("tiny", rotation_prior="gyro", rotation_residual_scale=1.0).eval()
    without = build_model("tiny", rotation_prior="none").eval()
    without.load_state_dict(with_prior.state_dict())
    with torch.no_grad():
        a = with_prior(images, imu, selection="full").poses
        b = without(images, imu, selection="full").poses
    step = gyro_euler(imu[0, :11]).float()
    torch.testing.assert_close(a[..., :3] - b[..., :3], step.expand(1, 2, 3), atol=1e-6, rtol=0)
    torch.testing.assert_close(a[..., 3:], b[..., 3:])


def test_the_correction_is_scaled_before_the_prior_is_added():
    torch.manual_seed(0)
    images = torch.zeros(1, 3, 3, 64, 208)
    imu = torch.randn(1, 21, 6)
    scaled = build_model("tiny", rotation_residual_scale=0.01).eval()
    without = build_model("tiny", rotation_prior="none").eval()
    without.load_state_dict(scaled.state_dict())
    with torch.no_grad():
        a = scaled(images, imu, selection="full").poses
        raw = without(images, imu, selection="full").poses  # the regressor's own outputs
    prior = torch.stack([gyro_euler(imu[0, :11]), gyro_euler(imu[0, 10:])]).float()
    torch.testing.assert_close(a[0, :, :3], prior + 0.01 * raw[0, :, :3], atol=1e-6, rtol=0)
    torch.testing.assert_close(a[..., 3:], raw[..., 3:])


def test_the_full_gradient_variant_changes_the_gradient_not_the_value():
    torch.manual_seed(0)
    images = torch.zeros(1, 3, 3, 64, 208)
    imu = torch.randn(1, 21, 6)
    scaled = build_model("tiny", rotation_residual_scale=0.01)
    full = build_model("tiny", rotation_residual_scale=0.01, rotation_residual_full_gradient=True)
    full.load_state_dict(scaled.state_dict())
    poses, grads = [], []
    for model in (scaled.eval(), full.eval()):
        out = model(images, imu, selection="full").poses
        out[..., :3].sum().backward()
        poses.append(out.detach())
        grads.append(model.pose_net.regressor[-1].weight.grad[:3])
    torch.testing.assert_close(poses[1], poses[0])
    torch.testing.assert_close(grads[1], grads[0] / 0.01, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("scale", [0.0, -0.1, 1.5])
def test_a_scale_outside_0_1_is_refused(scale):
    from vsvio.errors import ModelError

    with pytest.raises(ModelError, match="rotation_residual_scale"):
        build_model("tiny", rotation_residual_scale=scale)


def test_checkpoints_without_the_scale_load_at_1():
    from vsvio.model.config import ModelConfig, preset_config

    old = preset_config("tiny").to_dict()
    del old["rotation_residual_scale"]
    assert ModelConfig.from_dict(old).rotation_residual_scale == 1.0


@pytest.mark.parametrize("preset, prior", [("paper", "none"), ("tiny", "gyro")])
def test_presets(preset, prior):
    from vsvio.model.config import preset_config

    assert preset_config(preset).rotation_prior == prior
    assert preset_config(preset).rotation_residual_scale == {"none": 1.0, "gyro": 0.01}[prior]
