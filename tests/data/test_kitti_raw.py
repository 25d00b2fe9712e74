"""KITTI raw OXTS → imus/NN.mat, round-tripped through a raw drive written from the simulator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from helpers.kitti_raw import DROPOUTS, write_raw_drive
from vsvio.cli import main
from vsvio.data.imu_io import read_imu_mat
from vsvio.data.kitti import KITTIOdometry
from vsvio.data.kitti_raw import ODOMETRY_DRIVES, build_kitti_imu, parse_timestamps
from vsvio.errors import DataError

TOLERANCE = np.array([2e-3, 2e-3, 2e-3, 2e-4, 2e-4, 2e-4])  # m/s², rad/s


def test_timestamps_parse_to_nanoseconds(tmp_path: Path) -> None:
    path = tmp_path / "timestamps.txt"
    path.write_text("2011-09-30 12:40:11.000000000\n2011-09-30 12:40:11.103607234\n")
    assert np.diff(parse_timestamps(path)).tolist() == [103_607_234]
    path.write_text("2011-09-30 12:40:11.0\nnot a time\n")
    with pytest.raises(DataError, match="timestamps.txt:2"):
        parse_timestamps(path)


def test_kitti_imu_round_trip_through_raw_format(
    sim04_exact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seq = KITTIOdometry(sim04_exact)["04"]
    drive, first, _ = ODOMETRY_DRIVES["04"]
    grid_t = np.arange(len(seq.imu)) * 0.01  # the simulator's IMU: sample 10k at frame k
    raw = tmp_path / "raw"
    write_raw_drive(raw, drive, seq.timestamps, grid_t, seq.imu, first=first)
    out = tmp_path / "imus"
    code = main(
        ["kitti-imu", "--raw-root", str(raw), "--out", str(out), "--sequences", "04", "--json"]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)[0]
    assert report["frames"] == 271 and report["samples"] == 2701
    assert report["dropped_nonincreasing"] == 1
    assert [d["missing_samples"] for d in report["dropouts"]] == [m for _, m in DROPOUTS]
    for d, (start, _) in zip(report["dropouts"], DROPOUTS, strict=True):
        assert abs(d["start_s"] - start) < 0.02
        assert d["frames"][0] == int(d["start_s"] / 0.1)

    built = read_imu_mat(out / "04.mat")
    assert built.shape == seq.imu.shape
    # linear resampling of a smooth 100 Hz signal: tiny errors, dropouts (≤ 90 ms) included,
    # while the same IMU shifted by one frame misses by orders of magnitude more
    assert (np.abs(built - seq.imu) < TOLERANCE).all(), np.abs(built - seq.imu).max(axis=0)
    shifted = np.abs(built[10:] - seq.imu[:-10]).max(axis=0)
    driving = [0, 1, 5]  # forward and lateral acceleration, yaw rate
    assert (shifted[driving] > 10 * TOLERANCE[driving]).all()


def test_sequence_frame_range_is_applied(sim04_exact: Path, tmp_path: Path) -> None:
    """An odometry sequence that starts at raw frame 30 (as 08 starts at 1100)."""
    seq = KITTIOdometry(sim04_exact)["04"]
    grid_t = np.arange(len(seq.imu)) * 0.01
    raw = tmp_path / "raw"
    drive = "2011_09_30_drive_0028"
    sub_t = seq.timestamps[30:130]
    write_raw_drive(raw, drive, seq.timestamps, grid_t, seq.imu, first=0, seed=2)
    reports = build_kitti_imu(raw, tmp_path / "imus", drives={"x8": (drive, 30, 129)})
    assert reports[0].frames == 100
    built = read_imu_mat(tmp_path / "imus/x8.mat")
    expected = seq.imu[300:1291]
    assert len(sub_t) == 100 and built.shape == expected.shape
    assert (np.abs(built - expected) < TOLERANCE).all()


def test_missing_drive_and_unknown_sequence(tmp_path: Path) -> None:
    (tmp_path / "raw").mkdir()
    with pytest.raises(DataError, match="drive_0067_extract.*not in the public"):
        build_kitti_imu(tmp_path / "raw", tmp_path / "imus", ["03"])
    with pytest.raises(DataError, match="'42'"):
        build_kitti_imu(tmp_path / "raw", tmp_path / "imus", ["42"])
    assert main(["kitti-imu", "--raw-root", str(tmp_path / "raw"), "--out", str(tmp_path)]) == 2
