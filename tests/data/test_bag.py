"""`vsvio import-bag` / `export-bag`: bags written by rosbags' own writer round-trip.

The recording is a simulated robot: a car-like drive of the simulator, an IMU at 200 Hz in
axes of its own (rotated away from the vehicle's), a 20 Hz camera and 120 Hz ground truth of
the IMU, none of them on KITTI's 10/100 Hz grid. The truth to compare against comes from the
same continuous trajectory, evaluated where the import should have put each sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers.rosbag import STORAGES, TOPICS, bag_path, write_bag
from vsvio.cli import main
from vsvio.data.kitti import KITTIOdometry
from vsvio.data.registry import build_dataset
from vsvio.geometry import make_pose
from vsvio.sim.drives import Trajectory, random_drive
from vsvio.sim.extrinsics import T_CAM_IMU
from vsvio.sim.imu import synthesize_imu

NS0 = 1_700_000_000_123_456_789
R_VEHICLE_SENSOR = Rotation.from_euler("xyz", [0.4, -0.3, 2.0]).as_matrix()
T_VEHICLE_SENSOR = make_pose(R_VEHICLE_SENSOR, np.zeros(3))
T_CAM_SENSOR = T_CAM_IMU @ T_VEHICLE_SENSOR


@dataclass
class Recording:
    traj: Trajectory
    frame_t: np.ndarray  # s on the trajectory's clock
    frame_ns: np.ndarray
    images: list[np.ndarray]
    imu_ns: np.ndarray
    imu: np.ndarray  # sensor axes
    gt: tuple[np.ndarray, np.ndarray, np.ndarray]  # the sensor's pose

    def ns(self, t: np.ndarray) -> np.ndarray:
        return NS0 + np.round(np.asarray(t) * 1e9).astype(np.int64)


@pytest.fixture(scope="module")
def robot() -> Recording:
    traj, _, _ = random_drive(31, seed=5)  # 3 s of driving
    frame_t = 0.05 + np.arange(61) / 20.0
    imu_t = 0.0025 + np.arange(620) / 200.0  # 2.5 ms off the camera's clock ticks
    gt_t = 0.003 + np.arange(372) / 120.0  # off both other clocks: poses are interpolated
    imu = synthesize_imu(traj, imu_t) @ np.kron(np.eye(2), R_VEHICLE_SENSOR)  # a_S = R_SVᵀ…
    sensor_poses = traj.vehicle_poses(gt_t) @ T_VEHICLE_SENSOR
    quat = Rotation.from_matrix(sensor_poses[:, :3, :3]).as_quat()
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (12, 16), dtype=np.uint8) for _ in frame_t]
    rec = Recording(traj, frame_t, None, images, None, imu, None)
    rec.frame_ns, rec.imu_ns = rec.ns(frame_t), rec.ns(imu_t)
    rec.gt = (rec.ns(gt_t), sensor_poses[:, :3, 3], quat)
    return rec


def kalibr_yaml(path: Path, t_cam_imu: np.ndarray) -> Path:
    rows = "\n".join(f"  - [{', '.join(f'{v:.17g}' for v in row)}]" for row in t_cam_imu)
    path.write_text(
        "cam0:\n  T_cam_imu:\n" + rows + "\n  camera_model: pinhole\n"
        "  intrinsics: [20.0, 21.0, 8.0, 6.0]\n  resolution: [16, 12]\n"
        f"  rostopic: {TOPICS['image']}\n"
    )
    return path


def grid_times(frame_t: np.ndarray) -> np.ndarray:
    """10 samples a frame gap, worked out on its own: linspace over every gap."""
    inner = [np.linspace(a, b, 11)[:-1] for a, b in zip(frame_t[:-1], frame_t[1:], strict=True)]
    return np.concatenate([*inner, frame_t[-1:]])


def topic_args(gt: bool = True) -> list[str]:
    args = ["--image-topic", TOPICS["image"], "--imu-topic", TOPICS["imu"]]
    return args + (["--gt-topic", TOPICS["gt"]] if gt else [])


def write_robot_bag(tmp_path: Path, rec: Recording, storage: str = "mcap", **kwargs) -> Path:
    options = dict(gt=rec.gt)
    options.update(kwargs)
    return write_bag(
        bag_path(tmp_path, storage), storage, rec.frame_ns, rec.images, rec.imu_ns, rec.imu,
        **options,
    )  # fmt: skip


@pytest.mark.parametrize("storage", STORAGES)
def test_bag_round_trip_with_resampling(robot: Recording, tmp_path: Path, storage: str) -> None:
    bag = write_robot_bag(tmp_path, robot, storage)
    calib = kalibr_yaml(tmp_path / "camchain-imucam.yaml", T_CAM_SENSOR)
    out = tmp_path / "kitti"
    argv = ["import-bag", str(bag), "--out", str(out), *topic_args(), "--calib", str(calib)]
    argv += ["--frame-rate", "10", "--imu-frame", "vehicle", "--sequence-id", "03"]
    assert main(argv) == 0
    seq = KITTIOdometry(out)["03"]
    kept = np.arange(0, 61, 2)  # 20 Hz → 10 Hz keeps every other frame
    assert len(seq) == len(kept) == 31
    for i, k in enumerate(kept):
        np.testing.assert_array_equal(seq.load_image(i)[..., 1], robot.images[k])
    t = robot.frame_t[kept]
    np.testing.assert_allclose(seq.timestamps, t - t[0], atol=1e-9)
    # the IMU, in vehicle axes, where the frame grid puts it
    truth = synthesize_imu(robot.traj, grid_times(t))
    err = np.abs(seq.imu - truth)
    # linear interpolation of a 200 Hz stream: measured 1.9e-5 m/s² and < 1.3e-7 rad/s
    assert err[:, :3].max() < 2e-4 and err[:, 3:].max() < 1e-5, err.max(axis=0)
    assert np.abs(seq.imu[:, 2].mean() - 9.81) < 0.2  # gravity up on z, as KITTI's
    # camera poses from the sensor's pose and the extrinsic, frame 0 at the identity
    cams = robot.traj.camera_poses(t)
    expected = np.linalg.inv(cams[0]) @ cams
    # 120 Hz poses interpolated to the frames: measured 1.6e-5 m and 4e-6°
    assert np.abs(seq.poses[:, :3, 3] - expected[:, :3, 3]).max() < 1e-4
    rot_err = Rotation.from_matrix(seq.poses[:, :3, :3] @ expected[:, :3, :3].transpose(0, 2, 1))
    assert np.degrees(rot_err.magnitude()).max() < 1e-4
    # what calib.txt says: the intrinsics and the extrinsic of the axes imus/03.mat is in
    np.testing.assert_allclose(seq.calib["P2"][:, :3], [[20, 0, 8], [0, 21, 6], [0, 0, 1]])
    np.testing.assert_allclose(seq.calib["T_cam_imu"][:, :3], T_CAM_IMU[:3, :3], atol=1e-9)
    np.testing.assert_allclose(seq.calib["T_cam_imu"][:, 3], T_CAM_SENSOR[:3, 3], atol=1e-9)
    assert main(["data", "check", str(out)]) == 0


def test_imu_axes_are_kept_and_turned_at_load_time(robot: Recording, tmp_path: Path) -> None:
    bag = write_robot_bag(tmp_path, robot, "ros1")
    calib = kalibr_yaml(tmp_path / "camchain.yaml", T_CAM_SENSOR)
    out = tmp_path / "kitti"
    argv = ["import-bag", str(bag), "--out", str(out), *topic_args(), "--calib", str(calib)]
    assert main(argv) == 0
    stored = KITTIOdometry(out)["00"]
    truth = synthesize_imu(robot.traj, grid_times(robot.frame_t))
    sensor = truth @ np.kron(np.eye(2), R_VEHICLE_SENSOR)
    assert np.abs(stored.imu - sensor).max() < 2e-4
    turned = build_dataset("kitti", out, imu_frame="vehicle")["00"]
    assert np.abs(turned.imu - truth).max() < 2e-4
    # turning is a rotation: magnitudes do not change
    np.testing.assert_allclose(
        np.linalg.norm(turned.imu[:, :3], axis=1), np.linalg.norm(stored.imu[:, :3], axis=1)
    )


@pytest.mark.parametrize("storage", STORAGES)
def test_export_import_round_trip_of_a_rendered_drive(
    sim_root: Path, tmp_path: Path, storage: str
) -> None:
    bag = tmp_path / ("sim.bag" if storage == "ros1" else "sim_bag")
    assert main(["export-bag", "--data", str(sim_root), "--sequence", "00", "--out", str(bag),
                 "--storage", storage]) == 0  # fmt: skip
    out = tmp_path / "back"
    argv = ["import-bag", str(bag), "--out", str(out), "--image-topic", "/camera/image_raw"]
    argv += ["--imu-topic", "/imu/data", "--gt-topic", "/ground_truth/pose", "--gt-frame", "camera"]
    assert main(argv) == 0
    src, back = KITTIOdometry(sim_root)["00"], KITTIOdometry(out)["00"]
    assert len(back) == len(src) == 40
    np.testing.assert_array_equal(back.imu, src.imu)  # the grid times are the grid times
    np.testing.assert_allclose(back.timestamps, src.timestamps - src.timestamps[0], atol=1e-9)
    np.testing.assert_allclose(back.poses, np.linalg.inv(src.poses[0]) @ src.poses, atol=1e-9)
    for i in (0, 17, 39):
        np.testing.assert_array_equal(back.load_image(i), src.load_image(i))
    # no --calib: the calibration is unknown, and calib.txt (optional) is not written empty
    assert not (out / "sequences" / "00" / "calib.txt").exists()


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "bgra8", "mono16", "png", "jpeg"])
def test_image_encodings(tmp_path: Path, encoding: str) -> None:
    rng = np.random.default_rng(1)
    frame_ns = NS0 + np.arange(4) * 100_000_000
    imu_ns = NS0 + np.arange(31) * 10_000_000
    imu = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.1], (31, 1))
    if encoding == "mono16":
        images = [rng.integers(0, 65536, (6, 8), dtype=np.uint16) for _ in frame_ns]
        expected = [(im >> 8).astype(np.uint8) for im in images]
    elif encoding == "jpeg":  # lossy: a smooth picture, so that the error is small
        ramp = np.add.outer(np.arange(6) * 15, np.arange(8) * 10)[..., None] + [[[0, 30, 60]]]
        images = [(ramp + 5 * k).astype(np.uint8) for k in range(4)]
        expected = images
    else:
        images = [rng.integers(0, 256, (6, 8, 3), dtype=np.uint8) for _ in frame_ns]
        expected = images
    bag = write_bag(bag_path(tmp_path, "mcap"), "mcap", frame_ns, images, imu_ns, imu,
                    encoding=encoding)  # fmt: skip
    out = tmp_path / "kitti"
    assert main(["import-bag", str(bag), "--out", str(out), *topic_args(gt=False)]) == 0
    seq = KITTIOdometry(out)["00"]
    for i, want in enumerate(expected):
        got = seq.load_image(i)
        want = want if want.ndim == 3 else np.repeat(want[..., None], 3, axis=2)
        if encoding == "jpeg":
            assert np.abs(got.astype(int) - want).mean() < 2
        else:
            np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(seq.imu, np.tile(imu[0], (31, 1)))


@pytest.mark.parametrize(
    "gt_type",
    [
        "geometry_msgs/msg/TransformStamped",
        "nav_msgs/msg/Odometry",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
    ],
)
def test_ground_truth_message_types(robot: Recording, tmp_path: Path, gt_type: str) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = write_robot_bag(tmp_path / "a", robot, "mcap")
    other = write_robot_bag(tmp_path / "b", robot, "mcap", gt_type=gt_type)
    args = [*topic_args(), "--gt-frame", "camera"]
    assert main(["import-bag", str(first), "--out", str(tmp_path / "ka"), *args]) == 0
    assert main(["import-bag", str(other), "--out", str(tmp_path / "kb"), *args]) == 0
    a, b = KITTIOdometry(tmp_path / "ka")["00"], KITTIOdometry(tmp_path / "kb")["00"]
    np.testing.assert_allclose(b.poses, a.poses, atol=1e-12)


def test_euroc_bag_round_trip_keeps_every_frame_import_asl_keeps(
    sim_root: Path, tmp_path: Path
) -> None:
    """A 20 Hz EuRoC recording exported as a bag and imported at 10 Hz keeps the frames
    that ``import-asl`` keeps from the recording itself (the bag lost the last one: its
    times, float seconds of a 1.4e9 s epoch, put the last frame a few 1e-7 s early)."""
    import dataclasses

    from helpers.euroc import write_euroc

    src = KITTIOdometry(sim_root)["00"]
    # 39 frames at 20 Hz (1.9 s: the last frame falls on a 10 Hz target), IMU at 200 Hz,
    # from euroc_micro's epoch
    n = 39
    fast = dataclasses.replace(src, image_paths=src.image_paths[:n], imu=src.imu[: 10 * n - 9],
                               timestamps=np.arange(n) * 0.05, poses=None)  # fmt: skip
    write_euroc(tmp_path / "euroc" / "E00", fast, with_gt=False, start_ns=1403715273262142976)
    bag = tmp_path / "e.bag"
    argv = ["export-bag", "--data", str(tmp_path / "euroc"), "--dataset", "euroc"]
    assert main([*argv, "--sequence", "E00", "--out", str(bag)]) == 0
    topics = ["--image-topic", "/camera/image_raw", "--imu-topic", "/imu/data"]
    rate = ["--frame-rate", "10"]
    assert main(["import-bag", str(bag), "--out", str(tmp_path / "bag10"), *topics, *rate]) == 0
    asl = ["import-asl", str(tmp_path / "euroc" / "E00"), "--out", str(tmp_path / "asl10")]
    assert main([*asl, *rate]) == 0
    from_bag = KITTIOdometry(tmp_path / "bag10")["00"]
    from_asl = KITTIOdometry(tmp_path / "asl10")["00"]
    assert len(from_bag) == len(from_asl) == 20  # frames 0, 2, … 38 of 39
    np.testing.assert_allclose(from_bag.timestamps, from_asl.timestamps, atol=1e-6)
    np.testing.assert_array_equal(from_bag.load_image(19), from_asl.load_image(19))
