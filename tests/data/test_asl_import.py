"""EuRoC as an ASL folder and as a bag give the same KITTI layout; TUM-VI loads.

The bags here are made from the ASL files by reading them directly (csv rows, PNG pixels)
and writing them with rosbags, as a robotics user's recording of the same sensors would be.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io
from PIL import Image
from scipy.spatial.transform import Rotation

from helpers.euroc import T_CAM_IMU, write_euroc, write_tumvi
from helpers.rosbag import TOPICS, write_bag
from vsvio.cli import main
from vsvio.data.kitti import KITTIOdometry
from vsvio.data.registry import build_dataset
from vsvio.errors import DataError
from vsvio.geometry import make_pose

T_BS = make_pose(
    Rotation.from_euler("xyz", [0.3, -1.2, 1.5]).as_matrix(), np.array([0.1, -0.05, 0.02])
)


def _csv(path: Path) -> tuple[np.ndarray, list[list[str]]]:
    rows = [r.split(",") for r in path.read_text().splitlines() if r and not r.startswith("#")]
    return np.array([int(r[0]) for r in rows], dtype=np.int64), [r[1:] for r in rows]


def asl_to_bag(seq_dir: Path, bag: Path, storage: str, frames: int | None = None) -> Path:
    """The cam0 frames (mono8; the first ``frames``), imu0 and ground truth of an ASL folder."""
    mav = seq_dir / "mav0"
    frame_ns, names = _csv(mav / "cam0/data.csv")
    frame_ns, names = frame_ns[:frames], names[:frames]
    images = [np.array(Image.open(mav / "cam0/data" / n[0].strip())) for n in names]
    imu_ns, rows = _csv(mav / "imu0/data.csv")
    near = imu_ns <= frame_ns[-1] + 500_000_000  # the micro slice's IMU runs on for minutes
    imu_ns, wa = imu_ns[near], np.array(rows, dtype=np.float64)[near]
    gt = None
    gt_csv = mav / "state_groundtruth_estimate0/data.csv"
    if gt_csv.exists():
        gt_ns, rows = _csv(gt_csv)
        values = np.array(rows, dtype=np.float64)
        gt = (gt_ns, values[:, :3], values[:, [4, 5, 6, 3]])  # q_wxyz → ROS x, y, z, w
    return write_bag(bag, storage, frame_ns, images, imu_ns, wa[:, [3, 4, 5, 0, 1, 2]], gt=gt)


def assert_same_layout(a: Path, b: Path, name: str = "00") -> None:
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    for rel in files_a:
        if rel.name == "import.yaml":
            continue  # names the source
        if rel.suffix == ".mat":  # the MAT header holds its creation time
            np.testing.assert_array_equal(
                scipy.io.loadmat(a / rel)["imu_data_interp"],
                scipy.io.loadmat(b / rel)["imu_data_interp"],
            )
        else:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_real_euroc_folder_and_bag_give_the_same_layout(shared_data: Path, tmp_path: Path) -> None:
    micro = shared_data / "euroc_micro"
    bag = asl_to_bag(micro, tmp_path / "micro.bag", "ros1", frames=45)
    from_folder, from_bag = tmp_path / "folder", tmp_path / "bag"
    cut = ["--frame-rate", "10", "--start", "0.5", "--duration", "1.5"]
    assert main(["import-asl", str(micro), "--out", str(from_folder), *cut]) == 0
    calib = micro / "mav0/cam0/sensor.yaml"
    argv = ["import-bag", str(bag), "--out", str(from_bag), "--image-topic", TOPICS["image"]]
    argv += ["--imu-topic", TOPICS["imu"], "--calib", str(calib), *cut]
    assert main(argv) == 0
    assert_same_layout(from_folder, from_bag)
    seq = KITTIOdometry(from_bag)["00"]
    assert len(seq) == 16  # 20 Hz frames 10, 12, … 40: 1.5 s at 10 Hz
    np.testing.assert_allclose(np.diff(seq.timestamps), 0.1, atol=2e-3)
    # the loader's own IMU at those frames, on the 10 Hz grid: the same numbers
    loader = build_dataset("euroc", micro)["euroc_micro"]
    np.testing.assert_array_equal(seq.imu[::10], loader.imu[100:401:20])
    assert seq.calib["P2"][0, 0] == pytest.approx(458.654)
    assert main(["data", "check", str(from_bag)]) == 0


def test_euroc_with_ground_truth_folder_and_bag(kitti_root: Path, tmp_path: Path) -> None:
    src = KITTIOdometry(kitti_root)["00"]
    asl = write_euroc(tmp_path / "MH_00", src, t_bs_cam=T_BS)
    bag = asl_to_bag(asl, tmp_path / "mh_sqlite3", "sqlite3")
    from_folder, from_bag = tmp_path / "folder", tmp_path / "bag"
    assert main(["import-asl", str(asl), "--out", str(from_folder), "--sequence-id", "07"]) == 0
    argv = ["import-bag", str(bag), "--out", str(from_bag), "--image-topic", TOPICS["image"]]
    argv += ["--imu-topic", TOPICS["imu"], "--gt-topic", TOPICS["gt"], "--sequence-id", "07"]
    argv += ["--calib", str(asl / "mav0/cam0/sensor.yaml")]
    assert main(argv) == 0
    assert_same_layout(from_folder, from_bag, "07")
    seq = KITTIOdometry(from_bag)["07"]
    np.testing.assert_allclose(seq.poses, np.linalg.inv(src.poses[0]) @ src.poses, atol=1e-9)
    np.testing.assert_allclose(seq.imu, src.imu, atol=1e-12)
    np.testing.assert_allclose(seq.relative_poses(), src.relative_poses(), atol=1e-9)


def test_euroc_imu_in_vehicle_axes(shared_data: Path, tmp_path: Path) -> None:
    """cam0 of the real rig: x ≈ body y, y ≈ −body x, z ≈ body z (its sensor.yaml, on paper).

    Forward (camera z) is then body z, left (−camera x) is −body y, up (−camera y) is body
    x, so the vehicle IMU reads about ``(a_z, −a_y, a_x)`` of the body IMU.
    """
    micro = shared_data / "euroc_micro"
    body = build_dataset("euroc", micro)["euroc_micro"]
    vehicle = build_dataset("euroc", micro, imu_frame="vehicle")["euroc_micro"]
    by_hand = body.imu[:, [2, 1, 0, 5, 4, 3]] * [1, -1, 1, 1, -1, 1]
    # the rig is 1.5° off those axes: 0.026·|g| on the accelerometer
    assert np.abs(vehicle.imu[:, :3] - by_hand[:, :3]).max() < 0.3
    assert np.abs(vehicle.imu[:, 3:] - by_hand[:, 3:]).max() < 0.03 * np.abs(body.imu[:, 3:]).max()
    assert vehicle.imu[:, 2].mean() > 8.5  # gravity reads up on z, as on KITTI
    np.testing.assert_allclose(
        np.linalg.norm(vehicle.imu[:, :3], axis=1), np.linalg.norm(body.imu[:, :3], axis=1)
    )
    # importing with --imu-frame vehicle writes the same IMU, and loading it turned again
    # changes nothing (its T_cam_imu is now the vehicle axes')
    out = tmp_path / "kitti"
    cut = ["--duration", "0.5", "--imu-frame", "vehicle"]  # 11 frames are enough
    assert main(["import-asl", str(micro), "--out", str(out), *cut]) == 0
    imported = build_dataset("kitti", out)["00"]
    np.testing.assert_allclose(imported.imu, vehicle.imu[:101], atol=1e-12)
    again = build_dataset("kitti", out, imu_frame="vehicle")["00"]
    np.testing.assert_allclose(again.imu, vehicle.imu[:101], atol=1e-12)


# --- TUM-VI -----------------------------------------------------------------------------


def test_tumvi_loads_with_its_extrinsic_and_16_bit_frames(tmp_path: Path) -> None:
    root = write_tumvi(tmp_path / "dataset-room1_512_16")
    seq = build_dataset("tumvi", root, require_poses=True)["dataset-room1_512_16"]
    assert len(seq) == 8 and seq.imu.shape == (71, 6)
    np.testing.assert_allclose(seq.imu[0], [1.0, 2.0, 9.81, 0.1, 0.2, 0.3])  # a first, then w
    image = seq.load_image(3)
    expected = ((np.arange(64).reshape(8, 8) * 1000 + 3 * 256) >> 8).astype(np.uint8)
    np.testing.assert_array_equal(image[..., 0], expected)
    # camera pose = IMU pose · inv(T_cam_imu): rotation [[0,0,1],[-1,0,0],[0,-1,0]] and the
    # camera 0.1 m behind the IMU along x
    np.testing.assert_allclose(seq.poses[:, :3, :3], [[[0, 0, 1], [-1, 0, 0], [0, -1, 0]]] * 8)
    t = 0.05 * np.arange(8)  # (the loader's times are absolute: 1.5e9 s)
    np.testing.assert_allclose(seq.poses[:, :3, 3], np.column_stack([t - 0.1, 0 * t, 0 * t]),
                               atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(seq.calib["T_cam_imu"], T_CAM_IMU[:3])
    assert seq.calib["K"][0, 0] == pytest.approx(190.9)
    # the IMU already has vehicle axes on this rig: turning it changes nothing
    turned = build_dataset("tumvi", root, imu_frame="vehicle")["dataset-room1_512_16"]
    np.testing.assert_allclose(turned.imu, seq.imu, atol=1e-12)
    assert main(["data", "check", str(root), "--dataset", "tumvi"]) == 0


def test_tumvi_mocap_with_a_hole(tmp_path: Path) -> None:
    root = write_tumvi(tmp_path / "dataset-corridor1_512_16", frames=40, hole=(0.3, 1.2))
    seq = build_dataset("tumvi", root)["dataset-corridor1_512_16"]
    assert seq.poses is None and len(seq) == 40  # usable for inference
    with pytest.raises(DataError, match="ground truth stops for 0.9"):
        build_dataset("tumvi", root, require_poses=True)


def test_tumvi_import_asl(tmp_path: Path) -> None:
    root = write_tumvi(tmp_path / "room")
    out = tmp_path / "kitti"
    assert main(["import-asl", str(root), "--dataset", "tumvi", "--out", str(out)]) == 0
    seq = KITTIOdometry(out)["00"]
    assert len(seq) == 8 and seq.poses is not None
    np.testing.assert_allclose(
        seq.poses[:, :3, 3], [[0, 0, 0.05 * k] for k in range(8)], atol=1e-9
    )  # fmt: skip  (forward is the camera's z)
