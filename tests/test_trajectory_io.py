"""KITTI and TUM pose files: round trips and the errors a user sees."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vsvio import geometry
from vsvio.errors import TrajectoryFormatError
from vsvio.trajectory_io import read_kitti, read_tum, write_kitti, write_tum


def some_poses(n: int = 6) -> np.ndarray:
    rots = Rotation.random(n, random_state=3).as_matrix()
    return geometry.make_pose(rots, np.arange(3 * n, dtype=float).reshape(n, 3))


def test_kitti_round_trip(tmp_path):
    poses = some_poses()
    write_kitti(tmp_path / "p.txt", poses)
    np.testing.assert_allclose(read_kitti(tmp_path / "p.txt"), poses, atol=1e-8)
    assert not list(tmp_path.glob(".*tmp"))  # the atomic writer left nothing behind


def test_reads_13_column_variant_with_frame_index(tmp_path):
    poses = some_poses(3)
    rows = np.column_stack([np.arange(3), poses[:, :3, :].reshape(3, 12)])
    np.savetxt(tmp_path / "p.txt", rows)
    np.testing.assert_allclose(read_kitti(tmp_path / "p.txt"), poses, atol=1e-12)


def test_reads_real_kitti_file(shared_data):
    poses = read_kitti(shared_data / "kitti" / "poses" / "04.txt")
    assert poses.shape == (271, 4, 4)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-6)


def test_tum_round_trip(tmp_path):
    poses = some_poses()
    stamps = np.arange(len(poses)) * 0.1 + 1000.0
    write_tum(tmp_path / "p.tum", poses, stamps)
    back_stamps, back = read_tum(tmp_path / "p.tum")
    np.testing.assert_allclose(back_stamps, stamps, atol=1e-9)
    np.testing.assert_allclose(back, poses, atol=1e-8)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("1 0 0 0 0 1 0 0 0 0 1\n", r"p\.txt:1: expected 12 numbers"),
        ("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 nan\n", r"p\.txt:2: non-finite"),
        ("1 0 0 0 0 1 0 0 0 0 1 x\n", r"p\.txt:1: not a number"),
        ("", r"p\.txt: empty pose file"),
        ("\n\n", r"p\.txt: empty pose file"),
        ("1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n", r"p\.txt:2: .*not a rotation"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, content, message):
    path = tmp_path / "p.txt"
    path.write_text(content)
    with pytest.raises(TrajectoryFormatError, match=message):
        read_kitti(path)


def test_missing_file(tmp_path):
    with pytest.raises(TrajectoryFormatError, match="no such pose file"):
        read_kitti(tmp_path / "nope.txt")
