"""The README is the user's manual: every command in it must work as written.

Every ``vsvio …`` line in its shell blocks must parse against the real CLI (known commands,
known options, required arguments present); every ``make`` target must exist; the cheap
commands run for real, and the Python examples execute.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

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
