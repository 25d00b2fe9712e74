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
