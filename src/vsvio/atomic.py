"""Atomic writers: a reader never sees a half-written file or folder.

Every file vsvio writes goes through these helpers, because runs can be killed at any
moment (SIGKILL in resume tests, sensor-fault trials, cluster pre-emption). The pattern is
always the same: write beside the target under a temporary name, flush to disk, rename.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    Use it for writers that want a file name rather than a handle (``torch.save``,
    ``scipy.io.savemat``, ``PIL.Image.save``). On an exception the temporary file is removed
    and ``path`` is left untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
    try:
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def _umask() -> int:
    mask = os.umask(0)  # reading the umask means setting it; put it straight back
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; rename it onto ``path`` when the block ends.

    An interrupted block leaves only a hidden ``.NAME.partial-*`` folder, never something
    that looks finished. With ``overwrite`` an existing ``path`` is replaced at the end.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    # mkdtemp makes 0700, and the rename keeps it: give what mkdir() would, so that others
    # on a shared machine can read the output as the user's umask allows
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
        if target.exists():
            if not overwrite:
                raise FileExistsError(target)
            shutil.rmtree(target)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def unwritable_reason(path: str | os.PathLike) -> str | None:
    """Why ``path`` (a folder to create or fill) cannot be written, or ``None`` if it can.

    Checked before long work starts, so that an hour of rendering or training does not end
    in a refused write. The nearest existing ancestor must be a writable folder.
    """
    target = Path(path).absolute()
    for folder in (target, *target.parents):
        if folder.exists():
            if not folder.is_dir():
                return f"{folder} is a file, not a folder"
            if not os.access(folder, os.W_OK | os.X_OK):
                return f"{folder} is not writable"
            return None
    return None
