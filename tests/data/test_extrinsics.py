"""Camera-to-IMU extrinsics: calibration files, calib.txt, and the IMU in vehicle axes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vsvio.data.extrinsics import (
    imu_to_vehicle,
    read_rig_yaml,
    rotate_imu,
    vehicle_rotation,
)
from vsvio.data.registry import build_dataset
from vsvio.errors import DataError
from vsvio.geometry import make_pose
from vsvio.sim.extrinsics import T_CAM_IMU


def test_the_simulators_imu_is_already_in_vehicle_axes() -> None:
    np.testing.assert_allclose(vehicle_rotation(T_CAM_IMU), np.eye(3), atol=1e-15)


def test_rotate_imu_by_hand() -> None:
    # 90° about z: x → y, y → −x
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    out = rotate_imu(np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]]), rz)
    np.testing.assert_allclose(out, [[-2.0, 1.0, 3.0, -5.0, 4.0, 6.0]])


def test_turning_twice_changes_nothing_the_second_time() -> None:
    rng = np.random.default_rng(0)
    t_cam_imu = make_pose(Rotation.random(random_state=1).as_matrix(), rng.normal(size=3))
    imu = rng.normal(size=(21, 6))
    once, t_cam_vehicle = imu_to_vehicle(imu, t_cam_imu)
    twice, again = imu_to_vehicle(once, t_cam_vehicle)
    np.testing.assert_allclose(twice, once, atol=1e-12)
    np.testing.assert_allclose(again, t_cam_vehicle, atol=1e-12)
    np.testing.assert_allclose(t_cam_vehicle[:3, 3], t_cam_imu[:3, 3])  # same origin


def test_kalibr_camchain_picks_the_camera_of_the_topic(tmp_path: Path) -> None:
    path = tmp_path / "camchain-imucam.yaml"
    path.write_text(
        "cam0:\n  T_cam_imu:\n  - [1, 0, 0, 0.5]\n  - [0, 1, 0, 0]\n  - [0, 0, 1, 0]\n"
        "  - [0, 0, 0, 1]\n  intrinsics: [100, 101, 50, 40]\n  rostopic: /left\n"
        "cam1:\n  T_cam_imu:\n  - [0, -1, 0, 0]\n  - [1, 0, 0, 0]\n  - [0, 0, 1, 0.2]\n"
        "  - [0, 0, 0, 1]\n  intrinsics: [200, 201, 60, 30]\n  rostopic: /right\n"
    )
    left, right = read_rig_yaml(path), read_rig_yaml(path, image_topic="/right")
    assert left.t_cam_imu[0, 3] == 0.5 and left.camera_matrix[0, 0] == 100
    np.testing.assert_allclose(right.t_cam_imu[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert right.camera_matrix[1, 2] == 30
    # the ground truth of the IMU becomes camera poses through T_imu_cam = inv(T_cam_imu)
    np.testing.assert_allclose(right.t_gt_cam @ right.t_cam_imu, np.eye(4), atol=1e-15)


def test_asl_sensor_yaml_of_the_real_rig(shared_data: Path) -> None:
    rig = read_rig_yaml(shared_data / "euroc_micro/mav0/cam0/sensor.yaml")
    # T_BS = camera → body (the IMU on EuRoC); its first row is on the sheet
    np.testing.assert_allclose(rig.t_gt_cam[0], [0.0148655429818, -0.999880929698,
                               0.00414029679422, -0.0216401454975])  # fmt: skip
    np.testing.assert_allclose(rig.t_cam_imu @ rig.t_gt_cam, np.eye(4), atol=1e-12)
    assert rig.camera_matrix[0, 2] == pytest.approx(367.215)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("comment: nothing here\n", "no T_cam_imu"),
        ("T_cam_imu: [1, 2, 3]\n", "4×4"),
        ("T_cam_imu: [2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n", "not a rotation"),
        ("T_cam_imu: [[1, 0\n", "not valid YAML"),
    ],
)
def test_bad_calibration_files(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "calib.yaml"
    path.write_text(text)
    with pytest.raises(DataError, match=words):
        read_rig_yaml(path)
    with pytest.raises(DataError, match="does not exist"):
        read_rig_yaml(tmp_path / "missing.yaml")


def test_calib_txt_extrinsic_turns_a_kitti_layout_imu(kitti_root: Path) -> None:
    """An IMU mounted rolled 90° about the car's forward axis, declared in calib.txt."""
    plain = build_dataset("kitti", kitti_root, ["00"])["00"]  # vehicle axes (conftest drive)
    # sensor axes: x = vehicle x, y = vehicle z, z = −vehicle y (R_vehicle_sensor below)
    r_vs = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    sensor_imu = rotate_imu(plain.imu, r_vs.T)
    t_cam_sensor = T_CAM_IMU @ make_pose(r_vs, np.zeros(3))
    from vsvio.data.imu_io import write_imu_mat

    write_imu_mat(kitti_root / "imus/00.mat", sensor_imu)
    line = "T_cam_imu: " + " ".join(f"{v:.17g}" for v in t_cam_sensor[:3].reshape(-1))
    (kitti_root / "sequences/00/calib.txt").write_text(line + "\n")
    stored = build_dataset("kitti", kitti_root, ["00"])["00"]
    np.testing.assert_allclose(stored.imu[:, 1], plain.imu[:, 2])  # gravity on sensor y
    turned = build_dataset("kitti", kitti_root, ["00"], imu_frame="vehicle")["00"]
    np.testing.assert_allclose(turned.imu, plain.imu, atol=1e-12)
    # without an extrinsic, a KITTI-layout IMU is vehicle-frame already: nothing to turn
    other = build_dataset("kitti", kitti_root, ["01"], imu_frame="vehicle")["01"]
    np.testing.assert_array_equal(other.imu, build_dataset("kitti", kitti_root, ["01"])["01"].imu)
    with pytest.raises(DataError, match="unknown IMU frame 'sideways'"):
        build_dataset("kitti", kitti_root, ["00"], imu_frame="sideways")
