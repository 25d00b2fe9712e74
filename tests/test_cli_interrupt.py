"""Ctrl-C in any command: exit 130 and one ``interrupted:`` line, never a traceback.

The long commands (train, simulate, evaluate, pretrain-flow) get real SIGINTs in
``test_faults.py``; here the interrupt is raised inside cheap commands, and every command
the app registers, in every group, is checked to go through the same handling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vsvio.cli import _load_commands, app, main
from vsvio.trajectory_io import write_kitti


def _commands(typer_app, prefix: str = "") -> list[tuple[str, object]]:
    out = [
        (prefix + (c.name or c.callback.__name__.replace("_", "-")), c.callback)
        for c in typer_app.registered_commands
    ]
    for group in typer_app.registered_groups:
        out += _commands(group.typer_instance, f"{prefix}{group.name} ")
    return out


def test_every_command_handles_ctrl_c():
    _load_commands()
    commands = _commands(app)
    names = {name for name, _ in commands}
    assert {"train", "simulate", "evaluate", "pretrain-flow", "metrics", "data check"} <= names
    unwrapped = [name for name, callback in commands if not hasattr(callback, "_interruptible")]
    assert not unwrapped


def _interrupt(*args, **kwargs):
    raise KeyboardInterrupt


def _poses(path: Path) -> Path:
    poses = np.tile(np.eye(4), (5, 1, 1))
    poses[:, 0, 3] = np.arange(5.0)
    write_kitti(path, poses)
    return path


@pytest.mark.parametrize(
    ("patch", "argv"),
    [
        ("vsvio.trajectory_io.read_kitti", ["metrics", "GT", "GT"]),
        ("vsvio.data.check.check_dataset", ["data", "check", "ROOT"]),
    ],
    ids=["metrics", "data-check"],
)
def test_ctrl_c_inside_a_command_is_one_line_and_exit_130(
    patch, argv, tmp_path, monkeypatch, capsys
):
    gt = _poses(tmp_path / "gt.txt")
    argv = [str(gt) if a == "GT" else str(tmp_path) if a == "ROOT" else a for a in argv]
    module, name = patch.rsplit(".", 1)
    monkeypatch.setattr(f"{module}.{name}", _interrupt)
    code = main(argv)
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 130
    assert "Traceback" not in captured.err + captured.out
    assert lines == ["interrupted: stopped by Ctrl-C; nothing was left half-written"]
