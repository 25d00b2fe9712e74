"""Frame files on disk: the numbered listing of an image folder and its headers.

A folder of frames pairs image ``k`` with IMU window ``k`` and pose ``k`` by position, so a
file that is missing, renamed or stray silently shifts every later pairing. The listing is
therefore strict: files ``0…N-1`` with one number width and one suffix spelling
(``000000.png``, ``000001.png`` …), nothing else but hidden files. The header check
catches a frame whose size or colour mode differs from the others, which would otherwise be
quietly resized into the model input.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from pathlib import Path

from vsvio.errors import DataError

_FRAME_NAME = re.compile(r"^(\d+)(\.[A-Za-z0-9]+)$")


def list_frames(folder: str | os.PathLike, suffix: str = ".png") -> list[Path]:
    """The frame files of ``folder`` in frame order, checked to be numbered ``0…N-1``.

    Args:
        folder: an image folder such as ``sequences/00/image_2``.
        suffix: the frame files' suffix, matched case-insensitively; every file must spell
            it the same way.

    Returns:
        ``N`` paths, ``folder/000000.png`` … in frame order.

    Raises:
        DataError: naming the folder when it is missing, unreadable or empty, and naming
            the first file that is stray (not a number), numbered with another width,
            spelled with another suffix, or missing from the run ``0…N-1``.
    """
    folder = Path(folder)
    try:
        with os.scandir(folder) as entries:
            names = sorted(e.name for e in entries if not e.name.startswith("."))
    except FileNotFoundError:
        raise DataError(f"{folder}: image folder is missing") from None
    except NotADirectoryError:
        raise DataError(f"{folder}: is a file, not an image folder") from None
    except OSError as exc:
        raise DataError(f"{folder}: cannot list the image folder ({exc.strerror})") from None
    if not names:
        raise DataError(f"{folder}: no {suffix.lstrip('.').upper()} images")
    parsed: list[tuple[str, str, str]] = []  # (name, digits, suffix as spelled)
    for name in names:
        match = _FRAME_NAME.match(name)
        if match is None or match.group(2).lower() != suffix.lower():
            raise DataError(
                f"{folder / name}: not a frame file; frames are named by number, "
                f"e.g. 000000{suffix}, and nothing else may lie in {folder.name}/"
            )
        parsed.append((name, match.group(1), match.group(2)))
    spelling = Counter(s for _, _, s in parsed).most_common(1)[0][0]
    odd = next((name for name, _, s in parsed if s != spelling), None)
    if odd is not None:
        raise DataError(
            f"{folder / odd}: suffix differs from the other frames' {spelling!r}; "
            "rename it so that every frame is spelled the same way"
        )
    width = Counter(len(d) for _, d, _ in parsed).most_common(1)[0][0]
    odd = next((name for name, d, _ in parsed if len(d) != width), None)
    if odd is not None:
        raise DataError(
            f"{folder / odd}: numbered with a different width than the other frames "
            f"({width} digits, e.g. {0:0{width}d}{spelling}); frames sort by name"
        )
    by_number = sorted((int(d), name) for name, d, _ in parsed)
    n = len(by_number)
    for k, (number, _) in enumerate(by_number):
        if number != k:
            # numbers are unique (one width), so a gap below n means one number beyond it
            extra = next(name for num, name in by_number if num >= n)
            raise DataError(
                f"{folder / f'{k:0{width}d}{spelling}'}: frame {k} is missing, but {extra} "
                f"exists; frames must be numbered 0…{n - 1} without gaps"
            )
    return [folder / name for _, name in by_number]


def image_header(path: str | os.PathLike) -> tuple[int, int, str]:
    """``(H, W, mode)`` of an image from its header only (no decode).

    Raises:
        DataError: naming the file when it is missing or not an image.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as img:
            width, height = img.size
            mode = img.mode
    except FileNotFoundError:
        raise DataError(f"{path}: image file is missing") from None
    except (OSError, SyntaxError, ValueError, UnidentifiedImageError) as exc:
        raise DataError(f"{path}: cannot read image header ({exc})") from None
    return height, width, mode


def check_headers(paths: list[Path]) -> tuple[int, int, str] | None:
    """Check that every image has the first one's size and colour mode.

    Args:
        paths: the frames of one sequence.

    Returns:
        ``(H, W, mode)`` of the frames, ``None`` for an empty list.

    Raises:
        DataError: naming the first frame whose header cannot be read or differs.
    """
    if not paths:
        return None
    first = image_header(paths[0])
    for path in paths[1:]:
        header = image_header(path)
        if header != first:
            raise DataError(
                f"{path}: {_describe(header)}, but {Path(paths[0]).name} is "
                f"{_describe(first)}; every frame of a sequence must have one size and mode"
            )
    return first


def _describe(header: tuple[int, int, str]) -> str:
    height, width, mode = header
    return f"{width}×{height} {mode}"


def check_files(paths: list[Path]) -> None:
    """Check that every image file is whole, without decoding the pixels.

    Pillow's ``verify`` reads each file through and checks its chunk checksums: a
    truncated or damaged PNG fails here in about a millisecond, where a full decode costs
    tens of milliseconds a KITTI frame. Training runs this before its run folder is
    written, so that a bad frame cannot strand a half-started run.

    Raises:
        DataError: naming the first file that is missing or damaged.
    """
    from PIL import Image, UnidentifiedImageError

    for path in paths:
        try:
            with Image.open(path) as img:
                img.verify()
        except FileNotFoundError:
            raise DataError(f"{path}: image file is missing") from None
        except (OSError, SyntaxError, ValueError, UnidentifiedImageError) as exc:
            raise DataError(f"{path}: damaged image file ({exc})") from None
