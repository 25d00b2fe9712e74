"""``vsvio export-asl``: a KITTI-layout sequence written as a EuRoC folder reads back the same."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from PIL import Image

from vsvio.cli import main
from vsvio.data.registry import build_dataset


def test_a_simulated_drive_reads_back_as_euroc(sim_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "asl" / "drive"
    argv = ["export-asl", "--data", str(sim_root), "--sequence", "00", "--out", str(out)]
    assert main(argv) == 0
    source = build_dataset("kitti", sim_root, ["00"])["00"]
    back = build_dataset("euroc", tmp_path / "asl", ["drive"])["drive"]
    assert len(back) == len(source) == 40
    assert np.allclose(back.timestamps - back.timestamps[0], source.timestamps, atol=1e-9)
    assert np.allclose(back.imu, source.imu, atol=1e-12)  # the IMU as stored, on the same grid
    assert np.allclose(back.poses, source.poses, atol=1e-9)  # camera poses through T_BS
    # cam0 is grey, as EuRoC's: ITU-R 601 luma of the source frame, repeated on 3 channels
    luma = np.array(Image.fromarray(source.load_image(7)).convert("L"))
    assert np.array_equal(back.load_image(7)[..., 0], luma)
    # The camera sits in the sim's vehicle-frame IMU as KITTI's does: turning the IMU into the
    # vehicle frame through the written extrinsic changes nothing.
    vehicle = build_dataset("euroc", tmp_path / "asl", ["drive"], imu_frame="vehicle")["drive"]
    assert np.allclose(vehicle.imu, source.imu, atol=1e-9)


def test_a_recorded_extrinsic_is_written_as_t_bs(sim_root: Path, tmp_path: Path) -> None:
    from scipy.spatial.transform import Rotation

    from vsvio.data.asl_export import export_asl
    from vsvio.geometry import make_pose

    source = build_dataset("kitti", sim_root, ["00"])["00"]
    t_cam_imu = make_pose(Rotation.from_euler("xyz", [0.2, -1.1, 1.4]).as_matrix(),
                          np.array([0.05, -0.1, 0.3]))  # fmt: skip
    rig = dataclasses.replace(source, calib={**source.calib, "T_cam_imu": t_cam_imu[:3]})
    export_asl(rig, tmp_path / "asl" / "rig")
    back = build_dataset("euroc", tmp_path / "asl", ["rig"])["rig"]
    assert np.allclose(back.calib["T_cam_imu"][:3], t_cam_imu[:3], atol=1e-9)
    assert np.allclose(back.poses, source.poses, atol=1e-9)
    body = (tmp_path / "asl/rig/mav0/state_groundtruth_estimate0/data.csv").read_text()
    first = [float(v) for v in body.splitlines()[1].split(",")[1:4]]
    assert np.allclose(first, (source.poses[0] @ t_cam_imu)[:3, 3], atol=1e-9)  # the IMU's


def test_an_existing_folder_is_kept_without_force(sim_root: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "asl"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    argv = ["export-asl", "--data", str(sim_root), "--sequence", "00", "--out", str(out)]
    assert main(argv) == 2
    assert "already exists; pass --force" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    assert main([*argv, "--force"]) == 0 and (out / "mav0" / "imu0" / "data.csv").is_file()


def test_import_asl_of_an_export_gives_the_kitti_sequence(sim_root: Path, tmp_path: Path) -> None:
    """simulate → export-asl → import-asl returns the drive it started from."""
    asl = tmp_path / "asl" / "d"
    assert main(["export-asl", "--data", str(sim_root), "--sequence", "00", "--out", str(asl)]) == 0
    argv = ["import-asl", str(asl), "--out", str(tmp_path / "kitti"), "--imu-frame", "vehicle"]
    assert main(argv) == 0
    source = build_dataset("kitti", sim_root, ["00"])["00"]
    back = build_dataset("kitti", tmp_path / "kitti", ["00"])["00"]
    assert len(back) == len(source)
    assert np.allclose(back.imu, source.imu, atol=1e-6)
    assert np.allclose(back.poses, source.poses, atol=1e-6)
