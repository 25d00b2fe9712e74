"""The README's "Your own robot" walk-through runs as written: bag → KITTI layout → `vsvio run`."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from vsvio.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


def robot_commands(block: int = 0) -> list[str]:
    """The lines of the section's first bash block (the walk-through), or of another."""
    section = README.read_text().split("### Your own robot", 1)[1].split("\n### ", 1)[0]
    text = re.findall(r"```bash\n(.*?)```", section, flags=re.S)[block]
    return [line.strip() for line in text.splitlines() if line.strip()]


def test_the_walk_through_is_the_five_steps() -> None:
    words = [shlex.split(line)[1] for line in robot_commands()]
    assert words == ["simulate", "export-bag", "import-bag", "data", "run"]


@pytest.mark.slow
def test_your_own_robot_runs_as_written(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)  # a fresh folder: every input comes from the steps before
    for line in robot_commands():
        args = shlex.split(line)
        assert args[0] == "vsvio"
        assert main(args[1:]) == 0, f"{line}\n{capsys.readouterr().err}"
    metrics = json.loads((tmp_path / "runs/robot/00_metrics.json").read_text())
    assert metrics and (tmp_path / "runs/robot/00_pred.txt").read_text().count("\n") == 80
    # the options of a real robot's import, on the walk-through's bag and calibration
    for line in robot_commands(block=1):
        assert main(shlex.split(line)[1:]) == 0, f"{line}\n{capsys.readouterr().err}"
    calib = (tmp_path / "data/robot5/sequences/05/calib.txt").read_text()
    assert "T_cam_imu" in calib and (tmp_path / "data/robot5/imus/05.mat").is_file()
