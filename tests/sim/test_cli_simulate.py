"""``vsvio simulate`` end to end through ``vsvio.cli.main``."""

from __future__ import annotations

import numpy as np
import scipy.io
import yaml

from vsvio.cli import main
from vsvio.trajectory_io import read_kitti, write_kitti


def test_count_writes_sequences_and_refuses_to_overwrite(tmp_path, capsys):
    root = tmp_path / "sim"
    args = ["simulate", str(root), "--count", "2", "--frames", "5", "--resolution", "16x32"]
    assert main([*args, "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "sequences/00" in out and "sequences/01" in out and "sim.yaml" in out
    assert len(read_kitti(root / "poses" / "01.txt")) == 5
    assert yaml.safe_load((root / "sim.yaml").read_text())["seed"] == 3

    assert main(args) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--force" in err
    assert main([*args, "--force", "--no-noise", "--diversity"]) == 0
    config = yaml.safe_load((root / "sim.yaml").read_text())
    assert config["noise"] is False and config["diversity"] is True
    assert config["sequences"]["01"]["style"]["camera"]["vignetting"] == 0.0  # noise off
    assert config["sequences"]["01"]["style"]["light"]["sun_elevation_deg"] is not None


def test_sequence_id_depth_and_real_trajectory(tmp_path, shared_data, capsys):
    root = tmp_path / "sim"
    kitti = shared_data / "kitti"
    code = main(
        [
            "simulate", str(root), "--sequence-id", "04", "--frames", "8", "--resolution",
            "16x48", "--trajectory", str(kitti / "poses" / "04.txt"), "--imu",
            str(kitti / "imus" / "04.mat"), "--depth",
        ]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert len(list((root / "sequences" / "04" / "depth_2").glob("*.png"))) == 8
    imu = scipy.io.loadmat(root / "imus" / "04.mat")["imu_data_interp"]
    assert imu.shape == (71, 6)


def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys):
    root = str(tmp_path / "sim")
    cases = [
        (["--resolution", "64by208"], "HEIGHTxWIDTH"),
        (["--count", "2", "--sequence-id", "05"], "either --count or --sequence-id"),
        (["--count", "0"], "at least 1"),
        (["--frames", "1"], "at least 2"),
        (["--imu", "x.mat"], "needs --trajectory"),
        (["--trajectory", str(tmp_path / "none.txt")], "no such pose file"),
        (["--speed", "2"], "needs --trajectory"),
    ]
    for extra, message in cases:
        assert main(["simulate", root, "--resolution", "16x32", *extra]) == 2
        err = capsys.readouterr().err
        assert message in err, (extra, err)
        assert err.strip().count("\n") == 0


def test_a_trajectory_run_is_named_after_its_pose_file(tmp_path, capsys):
    poses = np.tile(np.eye(4), (6, 1, 1))
    poses[:, 2, 3] = np.arange(6.0)  # 1 m a frame straight ahead (camera z)
    write_kitti(tmp_path / "07.txt", poses)
    root = tmp_path / "sim"
    trajectory = str(tmp_path / "07.txt")
    args = ["simulate", str(root), "--trajectory", trajectory, "--resolution", "16x32"]
    assert main(args) == 0, capsys.readouterr().err
    assert [p.name for p in (root / "sequences").iterdir()] == ["07"]
    assert len(read_kitti(root / "poses" / "07.txt")) == 6
    assert main([*args, "--speed", "2", "--force"]) == 0, capsys.readouterr().err
    assert len(read_kitti(root / "poses" / "07.txt")) == 3  # the same 5 m, twice as fast
