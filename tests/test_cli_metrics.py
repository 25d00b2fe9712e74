"""`vsvio metrics`, `--help`, `--version`, and the one-line error contract of the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from vsvio import __version__, geometry
from vsvio.cli import main
from vsvio.trajectory_io import write_kitti


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out
    assert main(["--help"]) == 0
    assert "metrics" in capsys.readouterr().out


def test_metrics_json_on_reference(shared_data, capsys):
    code = main(
        [
            "metrics",
            str(shared_data / "kitti" / "poses" / "09.txt"),
            str(shared_data / "reference" / "example_09_estimate.txt"),
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["t_rel"] == pytest.approx(2.6068, abs=5e-4)
    assert result["r_rel"] == pytest.approx(0.2877, abs=5e-4)
    assert result["segments"] == 958
    assert {"t_rmse", "r_rmse", "ate_rmse", "per_length"} <= result.keys()
    assert result["per_length"]["800"]["segments"] == 86


def test_metrics_table(shared_data, capsys):
    gt = shared_data / "kitti" / "poses" / "09.txt"
    assert main(["metrics", str(gt), str(gt)]) == 0
    out = capsys.readouterr().out
    assert "t_rel" in out and "958" in out


def test_the_ate_line_never_wraps(tmp_path):
    """At 80 columns the ATE figure stays on one line with its unit ("8.672 ↵ m" before)."""
    from rich.console import Console

    from vsvio.cli.metrics import metrics_table
    from vsvio.metrics import trajectory_metrics

    gt = geometry.accumulate(np.tile([0.02, 0.0, 0.0, 0.0, 0.0, 1.0], (300, 1)))
    est = geometry.accumulate(np.tile([0.025, 0.0, 0.0, 0.01, 0.0, 1.1], (300, 1)))
    result = trajectory_metrics(gt, est)
    console = Console(width=80, record=True, color_system=None)
    console.print(metrics_table(result, title="est vs gt"))
    lines = console.export_text().splitlines()
    ate = [line for line in lines if line.startswith("ATE (SE3):")]
    assert len(ate) == 1 and ate[0].endswith(f"{result['ate_sim3_rmse']:.3f} m"), lines
    assert f"{result['ate_rmse']:.3f} m · ATE (Sim3)" in ate[0]


def test_tum_is_read_as_evo_reads_it(tmp_path, capsys):
    """A TUM estimate (what ``vsvio run`` writes) against KITTI ground truth, and two TUM
    files paired by time (a comment line, an estimate at other times and rates)."""
    from evo.tools import file_interface

    from vsvio.trajectory_io import write_tum

    gt = geometry.accumulate(np.tile([0.001, 0.002, 0.0, 0.0, 0.05, 1.0], (1200, 1)))
    est = geometry.accumulate(np.tile([0.001, 0.002, 0.0, 0.001, 0.05, 1.02], (1200, 1)))
    write_kitti(tmp_path / "gt.txt", gt)
    write_kitti(tmp_path / "est.txt", est)
    times = np.arange(1201) * 0.1
    write_tum(tmp_path / "est.tum", est, times)
    assert main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--json"]) == 0
    kitti = json.loads(capsys.readouterr().out)
    assert main(["metrics", str(tmp_path / "gt.txt"), str(tmp_path / "est.tum"), "--json"]) == 0
    tum = json.loads(capsys.readouterr().out)
    assert tum["segments"] == kitti["segments"] > 0
    for key in ("t_rel", "t_rmse", "ate_rmse"):
        assert tum[key] == pytest.approx(kitti[key], rel=1e-6), key
    assert tum["r_rel"] == pytest.approx(kitti["r_rel"], abs=1e-3)  # 9-decimal quaternions
    # both TUM: the estimate at every other frame, 3 ms late, with a header
    write_tum(tmp_path / "gt.tum", gt, 1000.0 + times)
    lines = (tmp_path / "est.tum").read_text().splitlines()[::2]
    rows = [[float(x) for x in line.split()] for line in lines]
    text = "# timestamp tx ty tz qx qy qz qw\n" + "".join(
        " ".join([f"{1000.003 + r[0]:.6f}", *(f"{v:.9f}" for v in r[1:])]) + "\n" for r in rows
    )
    (tmp_path / "half.tum").write_text(text)
    assert main(["metrics", str(tmp_path / "gt.tum"), str(tmp_path / "half.tum"), "--json"]) == 0
    paired = json.loads(capsys.readouterr().out)
    # the independent reference: evo's own reader and association of the same files
    from evo.core import sync

    ref, est_evo = sync.associate_trajectories(
        file_interface.read_tum_trajectory_file(str(tmp_path / "gt.tum")),
        file_interface.read_tum_trajectory_file(str(tmp_path / "half.tum")),
        max_diff=0.01,
    )
    assert ref.num_poses == 601
    from vsvio.metrics import trajectory_metrics

    expected = trajectory_metrics(np.asarray(ref.poses_se3), np.asarray(est_evo.poses_se3))
    assert paired["t_rel"] == pytest.approx(expected["t_rel"], rel=1e-9)
    assert paired["ate_rmse"] == pytest.approx(expected["ate_rmse"], rel=1e-9)


def test_metrics_draws_its_plots_on_request(tmp_path, capsys):
    from PIL import Image

    gt = _pose_file(tmp_path, "gt.txt", 40)
    assert main(["metrics", str(gt), str(gt), "--plots", str(tmp_path / "plots")]) == 0
    for name in ("gt_trajectory.png", "gt_errors.png"):
        with Image.open(tmp_path / "plots" / name) as image:
            assert image.format == "PNG" and image.size[0] > 500
    assert "wrote" in capsys.readouterr().err


def _pose_file(tmp_path, name, n):
    poses = geometry.accumulate(np.tile([0, 0.01, 0, 0, 0, 1.0], (n - 1, 1)))
    write_kitti(tmp_path / name, poses)
    return tmp_path / name


BAD_FILES = {
    "nan": "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 nan 0 1 0 0 0 0 1 0\n",
    "columns": "1 0 0 0 0 1 0 0 0 0 1 0 5 6\n",
    "empty": "",
    "rotation": "1 0 0 0 0 1 0 0 0 0 1 0\n1 1 0 0 0 1 0 0 0 0 1 0\n",
}


@pytest.mark.parametrize("kind", [*BAD_FILES, "length"])
def test_bad_inputs_exit_2_with_one_line(tmp_path, capsys, kind):
    gt = _pose_file(tmp_path, "gt.txt", 30)
    if kind == "length":
        est = _pose_file(tmp_path, "est.txt", 29)
    else:
        est = tmp_path / "est.txt"
        est.write_text(BAD_FILES[kind])
    assert main(["metrics", str(gt), str(est)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "est.txt" in err and "Traceback" not in err


def test_console_script_prints_no_traceback(tmp_path):
    gt = _pose_file(tmp_path, "gt.txt", 30)
    est = tmp_path / "est.txt"
    est.write_text(BAD_FILES["nan"])
    proc = subprocess.run(
        [sys.executable, "-m", "vsvio", "metrics", str(gt), str(est)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0
    assert "est.txt:2: non-finite" in proc.stderr
