"""The README is the user's manual: every command in it must work as written.

Every ``vsvio …`` line in its shell blocks must parse against the real CLI (known commands,
known options, required arguments present); every ``make`` target must exist; the cheap
commands run for real, and the Python examples execute.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import typer

from vsvio.cli import _load_commands, app, main

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"

# Commands cheap enough to run in the suite (prefix match on the parsed words).
CHEAP = (
    ("--version",),
    ("--help",),
    ("metrics",),
    ("info",),
    ("config", "show"),
    ("data", "check"),
)


def _blocks(language: str) -> list[str]:
    text = README.read_text()
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def shell_commands() -> list[str]:
    """Logical lines of the README's bash blocks, continuations joined, comments dropped."""
    lines: list[str] = []
    for block in _blocks("bash"):
        pending = ""
        for raw in block.splitlines():
            line = raw.split(" #", 1)[0].rstrip() if not raw.lstrip().startswith("#") else ""
            if line.endswith("\\"):
                pending += line[:-1] + " "
                continue
            line = (pending + line).strip()
            pending = ""
            if line:
                lines.append(line)
    return lines


def vsvio_argv(line: str) -> list[str] | None:
    """The arguments after ``vsvio`` (also inside ``torchrun … -m vsvio …``), else None."""
    words = shlex.split(line)
    for i, word in enumerate(words):
        if word == "vsvio" and (i == 0 or words[i - 1] in ("-m", "exec")):
            return words[i + 1 :]
    return None


VSVIO_LINES = [line for line in shell_commands() if vsvio_argv(line) is not None]


def test_readme_has_the_two_setup_commands():
    commands = shell_commands()
    assert "make demo" in commands and "make test" in commands


@pytest.mark.parametrize("line", [c for c in shell_commands() if c.startswith("make ")])
def test_make_targets_exist(line):
    targets = re.findall(r"^([A-Za-z][\w-]*):", (REPO / "Makefile").read_text(), flags=re.M)
    for target in shlex.split(line)[1:]:
        if "=" not in target:
            assert target in targets, f"README runs `{line}` but the Makefile has no {target}"


def parse_cli(args: list[str]) -> None:
    """Parse ``vsvio ARGS`` level by level without running anything; raise on a bad line."""
    _load_commands()
    command, name, parent = typer.main.get_command(app), "vsvio", None
    while True:
        ctx = command.make_context(name, list(args), parent=parent)
        if not hasattr(command, "resolve_command"):
            return
        rest = [*getattr(ctx, "_protected_args", []), *ctx.args]
        name, command, args = command.resolve_command(ctx, rest)
        assert command is not None, f"unknown command {name!r}"
        parent = ctx


@pytest.mark.parametrize("line", VSVIO_LINES)
def test_every_vsvio_command_parses(line):
    args = vsvio_argv(line)
    if args and args[0] in ("--help", "--version"):
        assert main(args) == 0
        return
    parse_cli(args)


def test_the_parser_check_can_fail():
    with pytest.raises(Exception, match="No such option"):
        parse_cli(["metrics", "a.txt", "b.txt", "--jsn"])
    with pytest.raises(Exception, match="Missing parameter"):
        parse_cli(["metrics", "a.txt"])


def _is_cheap(args: list[str]) -> bool:
    return any(tuple(args[: len(prefix)]) == prefix for prefix in CHEAP)


def _missing_paths(args: list[str]) -> list[str]:
    """Path arguments that do not exist (outputs of earlier, expensive README steps)."""
    paths = [a for a in args if "/" in a and not a.startswith("-") and "=" not in a]
    return [p for p in paths if not (REPO / p).exists()]


@pytest.mark.parametrize("line", [c for c in VSVIO_LINES if _is_cheap(vsvio_argv(c))])
def test_cheap_commands_run(line, monkeypatch, capsys):
    args = vsvio_argv(line)
    missing = _missing_paths(args)
    if missing:
        if any("../shared" in p for p in missing):
            pytest.skip("needs ../shared/data")
        pytest.skip(f"needs the output of an earlier README step: {missing}")
    monkeypatch.chdir(REPO)
    assert main(args) == 0, capsys.readouterr().err


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_examples_run(index, monkeypatch, tmp_path):
    monkeypatch.chdir(REPO)
    code = _blocks("python")[index]
    exec(compile(code, f"README.md python block {index}", "exec"), {"__name__": "__readme__"})


def test_install_lines_work_from_a_clone():
    """vsvio is not on PyPI: an extra is installed from the clone, ``pip install -e ".[X]"``."""
    import tomllib

    text = README.read_text()
    assert "vsvio[" not in text, "a `pip install vsvio[...]` line cannot work from a clone"
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    for extra in re.findall(r'pip install -e "\.\[(\w+)\]"', text):
        assert extra in extras["optional-dependencies"], extra


def test_no_example_needs_data_a_clone_lacks():
    """A clone has no ../shared/data: the examples use data that vsvio makes itself, and the
    README names where each real dataset and set of weights is published."""
    text = README.read_text()
    assert "../shared" not in text
    for source in ("cvlibs.net/datasets/kitti", "projects.asl.ethz.ch", "cvg.cit.tum.de",
                   "ClementPinard/FlowNetPytorch", "mingyuyng/Visual-Selective-VIO"):  # fmt: skip
        assert source in text, source


# --- every input exists on a clone: made by an earlier command, or a named download ---------

#: Options whose value a command writes (the rest of its path arguments are inputs).
OUTPUT_OPTIONS = ("--out", "--plots", "--rerun")


def _section(title: str) -> str:
    text = README.read_text()
    return text.split(title, 1)[1].split("\n#", 1)[0]


def downloads() -> set[str]:
    """What the sources table says to download: its ``data/…`` folders and weight files."""
    rows = [line for line in _section("### Where the data and the weights come from").splitlines()
            if line.startswith("| ") and not line.startswith("| what")]  # fmt: skip
    names = set()
    for row in rows:
        cells = row.split(" | ")
        names.update(re.findall(r"`([^`\s]+)`", cells[2]) + re.findall(r"into `(data/[^`]+)`", row))
    return {n.rstrip("/") for n in names if n.startswith("data/") or n.endswith((".tar", ".model"))}


def _paths(args: list[str]) -> tuple[list[str], list[str]]:
    """``(inputs, outputs)``: the path-like arguments of one vsvio command line."""
    inputs, outputs = [], []
    command = [a for a in args if not a.startswith("-")][:1]
    for i, arg in enumerate(args):
        value = arg.split("=", 1)[1] if "=" in arg else arg
        if arg.startswith("-") or not ("/" in value or value.endswith((".tar", ".model"))):
            continue
        if i and args[i - 1].endswith("-topic"):  # a ROS topic, not a path
            continue
        if i and args[i - 1] == "--calibration":  # ROOT[:SEQS]: the folder is the input
            value = value.split(":", 1)[0]
        if i and args[i - 1] in OUTPUT_OPTIONS or (command == ["simulate"] and i == 1):
            outputs.append(value)
        else:
            inputs.append(value)
    return inputs, outputs


def test_every_input_is_made_by_an_earlier_command_or_downloaded():
    """Run in order on a clone, each README command finds its inputs: written by an earlier
    command, shipped in the repository, or named in the sources table as a download."""
    made = set(downloads())
    assert {"data/kitti", "data/V1_01_easy", "flownets_bn_EPE2.459.pth.tar"} <= made, made
    missing = []
    for line in VSVIO_LINES:
        inputs, outputs = _paths(vsvio_argv(line))
        for path in inputs:
            known = any(path == m or path.startswith(m + "/") for m in made)
            if not known and not (REPO / path).exists():
                missing.append(f"{path} in `{line[:70]}…`")
        made.update(p.rstrip("/") for p in outputs)
    assert not missing, "\n".join(missing)


def test_the_input_check_can_fail():
    inputs, outputs = _paths(["run", "--data", "data/nowhere", "--out", "runs/x"])
    assert inputs == ["data/nowhere"] and outputs == ["runs/x"]
    inputs, _ = _paths(["export", "--int8", "--calibration", "data/sim:00,01", "--out", "r/x"])
    assert inputs == ["data/sim"]
    assert "data/nowhere" not in downloads()


# --- the sources table's commands, on stand-ins written in each download's format ----------


WEIGHT_COMMANDS = ("vsvio import-flownet", "vsvio import-original")


def source_commands() -> list[str]:
    """The ``vsvio …`` commands of the sources table, in its order."""
    rows = [line for line in _section("### Where the data and the weights come from").splitlines()
            if line.startswith("| ")]  # fmt: skip
    return [c for row in rows for c in re.findall(r"`(vsvio [\w-]+ [^`]+)`", row)]


def _run_source(command: str, capsys) -> None:
    assert main(shlex.split(command)[1:]) == 0, f"{command}\n{capsys.readouterr().err}"


@pytest.mark.slow
def test_the_sources_tables_dataset_commands_run_on_stand_ins(tmp_path, monkeypatch, capsys):
    """KITTI raw → ``kitti-imu`` → ``data check`` of the odometry layout; a 20 Hz EuRoC folder
    and a TUM-VI export → ``import-asl``: each table command as written, in a fresh folder."""
    import dataclasses
    import shutil

    from helpers.euroc import write_tumvi
    from helpers.kitti_raw import write_raw_drive
    from vsvio.data.asl_export import export_asl
    from vsvio.data.kitti import KITTIOdometry
    from vsvio.data.kitti_raw import ODOMETRY_DRIVES
    from vsvio.data.registry import build_dataset
    from vsvio.sim import simulate

    commands = [c for c in source_commands() if not c.startswith(WEIGHT_COMMANDS)]
    assert len(commands) == 4, commands
    monkeypatch.chdir(tmp_path)
    simulate(tmp_path / "sim", names=["04"], frames=271, resolution=(16, 32), seed=1, noise=False)
    drive = KITTIOdometry(tmp_path / "sim")["04"]
    # KITTI odometry without its IMU, and the raw drive that sequence 04 comes from
    shutil.copytree(tmp_path / "sim" / "sequences", "data/kitti/sequences")
    shutil.copytree(tmp_path / "sim" / "poses", "data/kitti/poses")
    name, first, _ = ODOMETRY_DRIVES["04"]
    write_raw_drive(Path("data/kitti_raw"), name, drive.timestamps,
                    np.arange(len(drive.imu)) * 0.01, drive.imu, first=first)  # fmt: skip
    # EuRoC's 20 Hz camera and 200 Hz IMU: the same drive on a clock twice as fast
    fast = dataclasses.replace(drive, timestamps=drive.timestamps / 2)
    export_asl(fast, "data/V1_01_easy")
    write_tumvi(Path("data/dataset-room1_512_16"))

    check, imu, euroc, tumvi = commands  # the table order; the IMU is built first
    assert imu.startswith("vsvio kitti-imu") and check.startswith("vsvio data check")
    for command in (imu, check, euroc, tumvi):
        _run_source(command, capsys)
    assert np.abs(build_dataset("kitti", "data/kitti", ["04"])["04"].imu - drive.imu).max() < 2e-3
    assert len(build_dataset("kitti", "data/euroc10", ["00"])["00"]) == 136  # every other frame
    assert len(build_dataset("kitti", "data/room1", ["00"])["00"]) == 8


@pytest.mark.slow
def test_the_sources_tables_weight_commands_run_on_the_published_layouts(
    shared_data, tmp_path, monkeypatch, capsys
):
    """``import-flownet`` and ``import-original`` as written, on files of the published
    layouts (synthetic weights: the files themselves cannot be downloaded here)."""
    import torch

    from helpers.layouts import read_layout, synthetic

    commands = [c for c in source_commands() if c.startswith(WEIGHT_COMMANDS)]
    assert len(commands) == 2, commands
    monkeypatch.chdir(tmp_path)
    layouts = shared_data / "layouts"
    flownet = synthetic(read_layout(layouts / "flownets_bn_checkpoint.txt"))
    torch.save({"epoch": 300, "arch": "flownets_bn", "state_dict": flownet, "best_EPE": 2.459,
                "div_flow": 20}, "flownets_bn_EPE2.459.pth.tar")  # fmt: skip
    original = synthetic(read_layout(layouts / "visual_selective_vio_checkpoint.txt"))
    torch.save(original, "vf_512_if_256_3e-05.model")
    for command in commands:
        _run_source(command, capsys)
    assert Path("paper_flownet_init.pt").is_file() and Path("paper_original.pt").is_file()
