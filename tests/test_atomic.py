"""Atomic writers leave either the old content or the new one, never a partial file."""

from __future__ import annotations

import pytest

from vsvio.atomic import atomic_directory, atomic_path, atomic_write_text


def test_atomic_write_replaces_whole_file(tmp_path):
    target = tmp_path / "a" / "f.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert [p.name for p in target.parent.iterdir()] == ["f.txt"]


def test_failed_write_keeps_old_content(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_atomic_directory(tmp_path):
    target = tmp_path / "seq"
    with pytest.raises(RuntimeError), atomic_directory(target) as tmp:
        (tmp / "x").write_text("partial")
        raise RuntimeError("interrupted")
    assert not target.exists() and not list(tmp_path.iterdir())
    with atomic_directory(target) as tmp:
        (tmp / "x").write_text("done")
    assert (target / "x").read_text() == "done"
    with pytest.raises(FileExistsError), atomic_directory(target) as tmp:
        pass
    with atomic_directory(target, overwrite=True) as tmp:
        (tmp / "y").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["y"]


def test_atomic_files_get_normal_permissions(tmp_path):
    import os

    target = tmp_path / "f.txt"
    atomic_write_text(target, "x")
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_atomic_directory_respects_the_umask(tmp_path, umask):
    """mkdtemp makes 0700 folders; what atomic_directory leaves must be what mkdir makes."""
    import os

    before = os.umask(umask)
    try:
        with atomic_directory(tmp_path / "out") as tmp:
            (tmp / "inner").mkdir()
            atomic_write_text(tmp / "inner" / "f.txt", "x")
        (tmp_path / "plain").mkdir()  # the independent reference: what mkdir gives here
    finally:
        os.umask(before)
    expected = (tmp_path / "plain").stat().st_mode & 0o777
    assert expected == 0o777 & ~umask
    assert (tmp_path / "out").stat().st_mode & 0o777 == expected
    assert (tmp_path / "out" / "inner").stat().st_mode & 0o777 == expected
    assert (tmp_path / "out" / "inner" / "f.txt").stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.slow  # six commands end to end, the ONNX export among them: about a minute
def test_command_outputs_are_readable_by_others_under_umask_022(tmp_path, capsys):
    """simulate, run, evaluate, export-bag, import-bag and export (ONNX) as a user runs
    them, umask 022:
    every folder they write is 0755 and every file 0644 (was 0700 for sequences, runs and
    evaluations)."""
    import os

    import torch

    from vsvio.cli import main
    from vsvio.model import build_model, save_checkpoint

    before = os.umask(0o022)
    try:
        torch.manual_seed(0)
        save_checkpoint(tmp_path / "tiny.pt", build_model("tiny"))
        data, ckpt = tmp_path / "data", str(tmp_path / "tiny.pt")
        commands = [
            ["simulate", str(data), "--count", "2", "--frames", "12", "--resolution", "32x64"],
            ["run", "--checkpoint", ckpt, "--data", str(data), "--sequence", "01",
             "--selection", "full", "--out", str(tmp_path / "run")],
            ["evaluate", "--data", str(data), "--sequences", "01", "--seeds", "1",
             "--method", f"a={ckpt}:full", "--out", str(tmp_path / "eval"), "--no-matched"],
            ["export-bag", "--data", str(data), "--sequence", "00",
             "--out", str(tmp_path / "s.bag")],
            ["import-bag", str(tmp_path / "s.bag"), "--out", str(tmp_path / "back"),
             "--image-topic", "/camera/image_raw", "--imu-topic", "/imu/data"],
            ["export", "--checkpoint", ckpt, "--out", str(tmp_path / "onnx")],
        ]  # fmt: skip
        for argv in commands:
            assert main(argv) == 0, (argv, capsys.readouterr().err)
    finally:
        os.umask(before)
    written = [p for p in tmp_path.rglob("*") if p.name != "tiny.pt"]
    folders = {str(p.relative_to(tmp_path)) for p in written if p.is_dir()}
    assert {
        "data/sequences/00",
        "run",
        "eval",
        "eval/plots",
        "back/sequences/00",
        "onnx",
    } <= folders
    modes = {str(p.relative_to(tmp_path)): p.stat().st_mode & 0o777 for p in written}
    wrong = {k: oct(m) for k, m in modes.items() if m != (0o755 if k in folders else 0o644)}
    assert not wrong
