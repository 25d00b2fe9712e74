"""`vsvio data check`: the summary, JSON output, and exit code 2 on corrupted data."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vsvio.cli import main
from vsvio.data.imu_io import read_imu_mat, write_imu_mat
from vsvio.data.registry import DATASETS, build_dataset
from vsvio.errors import DataError


def _check_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["data", "check", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_registry() -> None:
    assert set(DATASETS) == {"kitti", "euroc", "tumvi"}
    with pytest.raises(DataError, match="choose one of: euroc, kitti, tumvi"):
        build_dataset("tum", Path("."))


def test_euroc_micro(shared_data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _check_json(capsys, str(shared_data / "euroc_micro"), "--dataset", "euroc")
    row = out["sequences"]["euroc_micro"]
    assert row["frames"] == 95 and row["has_gt"] is False and row["image_size"] == [480, 752]
    assert row["imu_samples"] == 941 and row["path_length_m"] is None


def test_simulator_output_passes(sim_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    row = _check_json(capsys, str(sim_root))["sequences"]["00"]
    assert row["frames"] == 40 and row["imu_samples"] == 391 and row["has_gt"] is True
    assert row["image_size"] == [64, 208]
    positions = np.loadtxt(sim_root / "poses/00.txt")[:, [3, 7, 11]]  # KITTI's t column
    length = np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()
    assert row["path_length_m"] == pytest.approx(length, abs=1e-3) and length > 0
    assert main(["data", "check", str(sim_root), "--sequences", "00"]) == 0
    table = capsys.readouterr().out
    assert "00" in table and "64×208" in table


def test_euroc_with_ground_truth(kitti_root: Path, tmp_path: Path, capsys) -> None:
    from helpers.euroc import write_euroc
    from vsvio.data.kitti import KITTIOdometry

    src = KITTIOdometry(kitti_root)["01"]
    write_euroc(tmp_path / "MH_09", src)
    row = _check_json(capsys, str(tmp_path), "--dataset", "euroc")["sequences"]["MH_09"]
    assert row["has_gt"] is True and row["frames"] == len(src)
    positions = np.loadtxt(kitti_root / "poses/01.txt")[:, [3, 7, 11]]
    length = np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()
    assert row["path_length_m"] == pytest.approx(length, abs=1e-3) and length > 0


def _corrupt(root: Path, damage: str) -> str:
    images = root / "sequences/00/image_2"
    imu_path = root / "imus/00.mat"
    if damage == "deleted image":
        (images / "000013.png").unlink()
        return "image_2"
    if damage == "truncated png":
        path = images / "000021.png"
        path.write_bytes(path.read_bytes()[:-300])
        return "000021.png"
    imu = read_imu_mat(imu_path)
    if damage == "imu one row short":
        write_imu_mat(imu_path, imu[:-1])
    else:
        imu[77, 4] = np.nan
        import scipy.io

        scipy.io.savemat(imu_path, {"imu_data_interp": imu})
    return "00.mat"


@pytest.mark.parametrize("damage", ["deleted image", "truncated png", "imu one row short", "nan"])
def test_corrupted_copy_fails_with_code_2(
    sim_root: Path, tmp_path: Path, damage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "copy"
    shutil.copytree(sim_root, root)
    where = _corrupt(root, damage)
    assert main(["data", "check", str(root)]) == 2
    captured = capsys.readouterr()
    message = captured.err.strip()
    assert message.startswith("error:") and where in message and "\n" not in message
    assert captured.out == ""


def test_unknown_dataset_and_missing_root(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["data", "check", str(tmp_path), "--dataset", "nope"]) == 2
    assert "choose one of" in capsys.readouterr().err
    assert main(["data", "check", str(tmp_path / "absent")]) == 2
