"""KITTIOdometry: layout, validation errors that name the file, the shipped IMU format."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from helpers.kitti import planar_drive
from vsvio.data.imu_io import IMU_KEY, read_imu_mat, write_imu_mat
from vsvio.data.kitti import KITTIOdometry, read_times
from vsvio.errors import DataError
from vsvio.trajectory_io import read_kitti, write_kitti


def test_loads_layout(kitti_root: Path) -> None:
    ds = KITTIOdometry(kitti_root)
    assert list(ds.sequences) == ["00", "01"] and len(ds) == 2
    seq = ds["00"]
    assert len(seq) == 24 and seq.imu.shape == (231, 6)
    poses, imu = planar_drive(24, seed=0)  # what the fixture wrote (poses with 9 decimals)
    np.testing.assert_allclose(seq.poses, poses, atol=1e-9)
    np.testing.assert_array_equal(seq.imu, imu)
    np.testing.assert_allclose(seq.timestamps, 0.1 * np.arange(24))
    assert list(KITTIOdometry(kitti_root, sequences=["01"]).sequences) == ["01"]
    with pytest.raises(DataError, match="'07'"):
        ds["07"]


def test_missing_pose_file_is_inference_data(kitti_root: Path) -> None:
    (kitti_root / "poses/01.txt").unlink()
    seq = KITTIOdometry(kitti_root)["01"]
    assert seq.poses is None and not seq.has_gt and seq.path_length() is None
    with pytest.raises(DataError, match="01.txt"):
        KITTIOdometry(kitti_root, require_poses=True)


def test_calib_is_read(kitti_root: Path) -> None:
    rows = [f"P{i}: " + " ".join(str(float(v)) for v in range(12)) for i in range(4)]
    (kitti_root / "sequences/00/calib.txt").write_text("\n".join(rows + ["Tr: " + "1 " * 12]))
    seq = KITTIOdometry(kitti_root)["00"]
    assert seq.times_measured
    assert set(seq.calib) == {"P0", "P1", "P2", "P3", "Tr"}
    np.testing.assert_array_equal(seq.calib["P2"], np.arange(12.0).reshape(3, 4))


def test_a_repeated_calib_key_names_both_lines(kitti_root: Path) -> None:
    row = "P2: " + " ".join(["1.0"] * 12)
    (kitti_root / "sequences/00/calib.txt").write_text(f"{row}\n\nP0: {'0 ' * 12}\n{row}\n")
    with pytest.raises(DataError, match=r"calib.txt:4: P2 is given twice \(first on line 1\)"):
        KITTIOdometry(kitti_root, sequences=["00"])


def test_missing_times_is_an_error_not_an_invented_clock(kitti_root: Path) -> None:
    (kitti_root / "sequences/00/times.txt").unlink()
    with pytest.raises(DataError, match="00/times.txt: missing"):
        KITTIOdometry(kitti_root, sequences=["00"])


@pytest.mark.parametrize(
    ("times", "message"),
    [
        ([0.0, 0.1, 0.2, 0.4, 0.5], "frame 3 comes 0.2 s after frame 2"),  # a dropped frame
        ([0.0, 0.1, 0.12, 0.22, 0.32], "frame 2 comes 0.02 s after frame 1"),
        ([0.0, 0.1, 0.1, 0.2, 0.3], r"times.txt:3: timestamps do not increase"),
    ],
)
def test_uneven_frame_times_name_the_frame(tmp_path: Path, times, message) -> None:
    path = tmp_path / "times.txt"
    path.write_text("".join(f"{t}\n" for t in times))
    with pytest.raises(DataError, match=message):
        read_times(path)


def test_small_jitter_in_frame_times_is_accepted(tmp_path: Path) -> None:
    times = 0.1036 * np.arange(50) + np.random.default_rng(0).uniform(-0.004, 0.004, 50)
    path = tmp_path / "times.txt"
    path.write_text("".join(f"{t:.6e}\n" for t in times))
    np.testing.assert_allclose(read_times(path), times, atol=1e-6)


def test_unknown_sequence_lists_the_ones_that_exist(kitti_root: Path) -> None:
    with pytest.raises(DataError, match="no sequence '07'; the dataset has 00, 01"):
        KITTIOdometry(kitti_root, sequences=["00", "07"])


def test_a_hidden_partial_folder_is_not_a_sequence(kitti_root: Path) -> None:
    (kitti_root / "sequences/.02.partial-x1y2").mkdir()
    assert list(KITTIOdometry(kitti_root).sequences) == ["00", "01"]


@pytest.mark.parametrize(
    ("damage", "where"),
    [
        ("delete_image", "image_2"),
        ("short_imu", "00.mat"),
        ("nan_imu", "00.mat"),
        ("short_poses", "00.txt"),
        ("nan_pose", "00.txt"),
        ("short_times", "times.txt"),
        ("missing_imu", "00.mat"),
        ("bad_calib", "calib.txt"),
    ],
)
def test_inconsistent_data_names_the_file(kitti_root: Path, damage: str, where: str) -> None:
    seq_dir = kitti_root / "sequences/00"
    imu_path, pose_path = kitti_root / "imus/00.mat", kitti_root / "poses/00.txt"
    if damage == "delete_image":
        (seq_dir / "image_2/000007.png").unlink()
    elif damage == "short_imu":
        write_imu_mat(imu_path, read_imu_mat(imu_path)[:-1])
    elif damage == "nan_imu":
        imu = read_imu_mat(imu_path)
        imu[50, 3] = np.nan
        scipy.io.savemat(imu_path, {IMU_KEY: imu})
    elif damage == "short_poses":
        write_kitti(pose_path, read_kitti(pose_path)[:-1])
    elif damage == "nan_pose":
        lines = pose_path.read_text().splitlines()
        lines[3] = " ".join(["nan"] + lines[3].split()[1:])
        pose_path.write_text("\n".join(lines) + "\n")
    elif damage == "short_times":
        (seq_dir / "times.txt").write_text("0.0\n0.1\n")
    elif damage == "missing_imu":
        imu_path.unlink()
    elif damage == "bad_calib":
        (seq_dir / "calib.txt").write_text("P0: 1 2 3\n")
    with pytest.raises(DataError, match=where):
        KITTIOdometry(kitti_root, sequences=["00"])


def test_imu_file_matches_shipped_format(tmp_path: Path, shared_data: Path) -> None:
    shipped_path = shared_data / "kitti/imus/04.mat"
    shipped = scipy.io.loadmat(shipped_path)
    imu = read_imu_mat(shipped_path)
    write_imu_mat(tmp_path / "04.mat", imu)
    ours = scipy.io.loadmat(tmp_path / "04.mat")
    assert [k for k in ours if not k.startswith("__")] == [IMU_KEY]
    assert ours["__version__"] == shipped["__version__"] == "1.0"
    assert ours[IMU_KEY].dtype == shipped[IMU_KEY].dtype == np.float64
    np.testing.assert_array_equal(ours[IMU_KEY], shipped[IMU_KEY])
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_pose_and_imu_only_reference_data(shared_data: Path, tmp_path: Path) -> None:
    root = tmp_path / "kitti"
    for sub in ("poses/04.txt", "imus/04.mat"):
        (root / sub).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(shared_data / "kitti" / sub, root / sub)
    with pytest.raises(DataError, match="image folder is missing"):
        KITTIOdometry(root)
    seq = KITTIOdometry(root, require_images=False)["04"]
    assert len(seq) == 271 and seq.imu.shape == (2701, 6) and not seq.has_images
    assert not seq.times_measured  # no times.txt: assumed, and said so


def test_verify_images_catches_a_truncated_png(kitti_root: Path) -> None:
    path = kitti_root / "sequences/01/image_2/000004.png"
    path.write_bytes(path.read_bytes()[:-200])
    KITTIOdometry(kitti_root)  # counts and headers are fine
    with pytest.raises(DataError, match="01/image_2/000004.png"):
        KITTIOdometry(kitti_root, verify_images=True)
