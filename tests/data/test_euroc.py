"""EuRoC ASL format: the real micro slice loads; write_euroc → EuRoC round-trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers.euroc import write_euroc
from vsvio.data.euroc import EuRoC
from vsvio.data.frame_grid import frame_grid
from vsvio.data.kitti import KITTIOdometry
from vsvio.errors import DataError
from vsvio.geometry import make_pose

K = np.arange(10)  # the 10 IMU samples of a frame gap
T_BS = make_pose(
    Rotation.from_euler("xyz", [0.3, -1.2, 1.5]).as_matrix(), np.array([0.1, -0.05, 0.02])
)


def test_real_micro_slice_loads(shared_data: Path) -> None:
    root = shared_data / "euroc_micro"
    seq = EuRoC(root)["euroc_micro"]
    assert len(seq) == 95 and seq.poses is None and seq.imu.shape == (941, 6)
    image = seq.load_image(0)
    assert image.shape == (480, 752, 3)
    np.testing.assert_array_equal(image[..., 0], image[..., 2])  # grey repeated
    np.testing.assert_allclose(np.diff(seq.timestamps), 0.05, atol=1e-3)  # 20 Hz
    # frame 0 and the first IMU row share a timestamp: sample 0 is that row, reordered a, w
    first = np.array(
        (root / "mav0/imu0/data.csv").read_text().splitlines()[1].split(","), dtype=float
    )
    np.testing.assert_allclose(seq.imu[0], np.r_[first[4:7], first[1:4]])
    assert seq.calib["K"][0, 0] == pytest.approx(458.654)
    assert seq.calib["T_BS_cam0"][0, 1] == pytest.approx(-0.999880929698)
    assert 9.0 < seq.imu[:, 0].mean() < 9.9  # the IMU frame's x points up on this rig


def test_imu_is_resampled_onto_the_frame_grid(tmp_path: Path) -> None:
    """A 200 Hz stream that is linear in time resamples exactly at 10 samples per gap."""
    root = tmp_path / "seq"
    cam = root / "mav0/cam0"
    (cam / "data").mkdir(parents=True)
    frame_ns = 10**18 + np.array([0, 50, 100, 151, 200]) * 10**6  # one late frame
    from PIL import Image

    lines = ["#timestamp [ns],filename"]
    for ns in frame_ns:
        Image.fromarray(np.zeros((4, 6), np.uint8)).save(cam / "data" / f"{ns}.png")
        lines.append(f"{ns},{ns}.png")
    (cam / "data.csv").write_text("\n".join(lines) + "\n")
    imu_ns = 10**18 - 10**7 + np.arange(60) * 5 * 10**6
    t = (imu_ns - 10**18) * 1e-9
    rows = ["#timestamp,wx,wy,wz,ax,ay,az"]
    rows += [
        f"{n},{x},{2 * x},{3 * x},{4 * x},{5 * x},{6 * x}" for n, x in zip(imu_ns, t, strict=True)
    ]
    (root / "mav0/imu0").mkdir()
    (root / "mav0/imu0/data.csv").write_text("\n".join(rows) + "\n")
    seq = EuRoC(root)["seq"]
    # 10 samples a gap, by hand: gaps of 50, 50, 51 and 49 ms
    grid = 1e-3 * np.concatenate([0 + 5.0 * K, 50 + 5.0 * K, 100 + 5.1 * K, 151 + 4.9 * K, [200.0]])
    np.testing.assert_allclose(frame_grid(frame_ns - frame_ns[0]), grid * 1e9, atol=1)
    np.testing.assert_allclose(seq.imu, grid[:, None] * [4, 5, 6, 1, 2, 3], atol=1e-12)


def test_write_read_round_trip_with_ground_truth(kitti_root: Path, tmp_path: Path) -> None:
    src = KITTIOdometry(kitti_root)["00"]
    root = write_euroc(tmp_path / "MH_00", src, t_bs_cam=T_BS, grey=False)
    seq = EuRoC(tmp_path)["MH_00"]
    assert len(seq) == len(src)
    np.testing.assert_allclose(seq.poses, src.poses, atol=1e-9)
    np.testing.assert_allclose(seq.imu, src.imu, atol=1e-9)
    np.testing.assert_allclose(seq.timestamps - seq.timestamps[0], src.timestamps, atol=1e-6)
    np.testing.assert_array_equal(seq.load_image(5), src.load_image(5))
    np.testing.assert_allclose(seq.calib["T_BS_cam0"], T_BS, atol=1e-11)
    np.testing.assert_allclose(seq.relative_poses(), src.relative_poses(), atol=1e-9)
    with pytest.raises(DataError, match="already exists"):
        write_euroc(root, src)
    # ground-truth is optional, and grey images come back as three equal channels
    write_euroc(tmp_path / "V1_00", src, with_gt=False)
    grey = EuRoC(tmp_path / "V1_00")["V1_00"]
    assert grey.poses is None and grey.load_image(0).shape[2] == 3
    with pytest.raises(DataError, match="ground truth"):
        EuRoC(tmp_path / "V1_00", require_poses=True)


def test_frames_outside_the_ground_truth_are_dropped(kitti_root: Path, tmp_path: Path) -> None:
    src = KITTIOdometry(kitti_root)["00"]
    root = write_euroc(tmp_path / "seq", src)
    gt = root / "mav0/state_groundtruth_estimate0/data.csv"
    lines = gt.read_text().splitlines()
    gt.write_text("\n".join(lines[:1] + lines[3:]) + "\n")  # GT starts at frame 2
    seq = EuRoC(root)["seq"]
    assert len(seq) == len(src) - 2
    np.testing.assert_allclose(seq.poses, src.poses[2:], atol=1e-9)
    np.testing.assert_allclose(seq.imu, src.imu[20:], atol=1e-9)


def test_bad_folders(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="no EuRoC sequence"):
        EuRoC(tmp_path)
    (tmp_path / "s/mav0/cam0").mkdir(parents=True)
    with pytest.raises(DataError, match="data.csv"):
        EuRoC(tmp_path)


# A few rows in the real ASL format, written by hand. The ground truth's quaternion is
# q_RS_w, q_RS_x, q_RS_y, q_RS_z (w first); cam0's T_BS maps camera to body coordinates.
T0 = 1403636579_000000000  # ns, 19 digits like the real files
GT_ROWS = """#timestamp,p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z [],v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1],b_w_RS_S_z [rad s^-1],b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]
1403636579000000000,0.0,0.0,0.0,1.0,0.0,0.0,0.0,20.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0
1403636579100000000,2.0,0.0,0.0,0.7071067811865476,0.7071067811865476,0.0,0.0,20.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0
"""  # noqa: E501
CAM_YAML = """%YAML:1.0
sensor_type: camera
comment: hand-written; 90 deg about z, then 1 m along the body's x
T_BS:
  cols: 4
  rows: 4
  data: [0.0, -1.0, 0.0, 1.0,
         1.0, 0.0, 0.0, 0.0,
         0.0, 0.0, 1.0, 0.0,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [6, 4]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""


def test_hand_written_ground_truth_rows(tmp_path: Path) -> None:
    from PIL import Image

    mav = tmp_path / "MH_hand" / "mav0"
    (mav / "cam0" / "data").mkdir(parents=True)
    lines = ["#timestamp [ns],filename"]
    for k in range(3):  # 20 Hz: 0, 50, 100 ms
        ns = T0 + 50_000_000 * k
        Image.fromarray(np.full((4, 6), 40 * k, np.uint8)).save(mav / "cam0" / "data" / f"{ns}.png")
        lines.append(f"{ns},{ns}.png")
    (mav / "cam0" / "data.csv").write_text("\n".join(lines) + "\n")
    (mav / "cam0" / "sensor.yaml").write_text(CAM_YAML)
    (mav / "imu0").mkdir()
    rows = ["#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
            "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"]  # fmt: skip
    rows += [f"{T0 + 5_000_000 * i},0.1,0.2,0.3,9.8,0.0,-0.1" for i in range(21)]  # 200 Hz
    (mav / "imu0" / "data.csv").write_text("\n".join(rows) + "\n")
    (mav / "state_groundtruth_estimate0").mkdir()
    (mav / "state_groundtruth_estimate0" / "data.csv").write_text(GT_ROWS)

    seq = EuRoC(tmp_path / "MH_hand")["MH_hand"]
    assert len(seq) == 3 and seq.imu.shape == (21, 6)
    np.testing.assert_allclose(seq.imu, np.tile([9.8, 0.0, -0.1, 0.1, 0.2, 0.3], (21, 1)))
    # Worked out on paper. Body rotation: identity at 0 ms, 90° about x at 100 ms (q = w, x),
    # so 45° at 50 ms (slerp); position 0 → 2 m along x. Camera pose = T_WB · T_BS with
    # T_BS = Rz(90°) and offset (1, 0, 0):
    #   0 ms:   R = Rz(90)            = [[0,-1,0],[1,0,0],[0,0,1]],    t = (1, 0, 0)
    #   50 ms:  R = Rx(45) Rz(90)     = [[0,-1,0],[c,0,-s],[s,0,c]],   t = (2, 0, 0)
    #   100 ms: R = Rx(90) Rz(90)     = [[0,-1,0],[0,0,-1],[1,0,0]],   t = (3, 0, 0)
    c = s = np.sqrt(0.5)
    expected = np.array([
        [[0, -1, 0, 1], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
        [[0, -1, 0, 2], [c, 0, -s, 0], [s, 0, c, 0], [0, 0, 0, 1]],
        [[0, -1, 0, 3], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]],
    ])  # fmt: skip
    np.testing.assert_allclose(seq.poses, expected, atol=1e-12)
    # seconds since 1970 in float64 resolve 0.24 µs at 1.4e9 s
    np.testing.assert_allclose(seq.timestamps - seq.timestamps[0], [0.0, 0.05, 0.1], atol=5e-7)
    assert seq.calib["K"][0, 0] == pytest.approx(458.654)


def tiny_euroc(root: Path, frames: int = 6) -> Path:
    """A 20 Hz camera list and a 200 Hz IMU spanning it (no ground truth)."""
    from PIL import Image

    cam = root / "mav0/cam0"
    (cam / "data").mkdir(parents=True)
    frame_ns = 10**18 + np.arange(frames) * 50 * 10**6
    lines = ["#timestamp [ns],filename"]
    for ns in frame_ns:
        Image.fromarray(np.zeros((4, 6), np.uint8)).save(cam / "data" / f"{ns}.png")
        lines.append(f"{ns},{ns}.png")
    (cam / "data.csv").write_text("\n".join(lines) + "\n")
    imu_ns = 10**18 + np.arange(10 * frames) * 5 * 10**6
    (root / "mav0/imu0").mkdir()
    rows = ["#timestamp,wx,wy,wz,ax,ay,az"] + [f"{n},0,0,0,0,0,9.81" for n in imu_ns]
    (root / "mav0/imu0/data.csv").write_text("\n".join(rows) + "\n")
    return root


def edit_camera_list(root: Path, edit) -> None:
    csv = root / "mav0/cam0/data.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(edit(lines)) + "\n")


def test_a_file_name_that_disagrees_with_its_timestamp_names_the_line(tmp_path: Path) -> None:
    root = tiny_euroc(tmp_path / "seq")
    assert len(EuRoC(root)["seq"]) == 6

    def swap(lines):  # rows 2 and 3 point at each other's images
        a, b = lines[2].split(","), lines[3].split(",")
        lines[2], lines[3] = f"{a[0]},{b[1]}", f"{b[0]},{a[1]}"
        return lines

    edit_camera_list(root, swap)
    with pytest.raises(DataError, match=r"data.csv:3: file '\d+.png' is not named by its times"):
        EuRoC(root)


def test_a_frame_listed_twice_names_both_lines(tmp_path: Path) -> None:
    root = tiny_euroc(tmp_path / "seq")
    edit_camera_list(root, lambda lines: [*lines[:4], lines[3], *lines[4:]])
    with pytest.raises(DataError, match=r"data.csv:5: frame \d+ is listed twice \(first on line 4"):
        EuRoC(root)


def test_a_frame_of_another_size_is_refused(tmp_path: Path) -> None:
    from PIL import Image

    root = tiny_euroc(tmp_path / "seq")
    first = sorted((root / "mav0/cam0/data").iterdir())[2]
    Image.fromarray(np.zeros((4, 7), np.uint8)).save(first)
    with pytest.raises(DataError, match=f"{first.name}: 7×4 L, but"):
        EuRoC(root)


def test_a_dropped_frame_is_warned_about_with_its_index(tmp_path: Path, caplog) -> None:
    root = tiny_euroc(tmp_path / "seq", frames=8)
    edit_camera_list(root, lambda lines: [*lines[:4], *lines[5:]])  # frame 3 of 8 is gone
    with caplog.at_level("WARNING", logger="vsvio.data.euroc"):
        seq = EuRoC(root)["seq"]
    assert len(seq) == 7
    assert "frame 3 comes 0.1 s after frame 2" in caplog.text
