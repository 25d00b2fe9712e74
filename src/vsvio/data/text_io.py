"""The small text files of a dataset (``calib.txt``, ``times.txt``, EuRoC CSVs), read with
errors that name the file and what it was meant to hold."""

from __future__ import annotations

import os
from pathlib import Path

from vsvio.errors import DataError


def read_text(path: str | os.PathLike, what: str) -> str:
    """The UTF-8 text of ``path``; a missing, unreadable or non-UTF-8 file is a
    :class:`DataError` such as ``"…/calib.txt: calibration file is missing"``.

    Args:
        path: the file.
        what: what the file holds, for the message (``"timestamps"``, ``"csv"``, …).
    """
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(f"{path}: {what} file is missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise DataError(f"{path}: cannot read {what} ({reason})") from None
