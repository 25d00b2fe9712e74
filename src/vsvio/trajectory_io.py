"""Pose files: KITTI (12 columns, or 13 with a leading frame index) and TUM, read and write."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vsvio.atomic import atomic_write_text
from vsvio.errors import TrajectoryFormatError
from vsvio.geometry import make_pose, rotation_error

ROTATION_TOLERANCE = 1e-3  # KITTI files store 6 significant digits; real drift is far larger


def _pose_text(path: Path) -> str:
    """A pose file's text, or one error line naming it."""
    try:
        return path.read_text()
    except FileNotFoundError:
        raise TrajectoryFormatError(f"{path}: no such pose file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryFormatError(f"{path}: cannot read pose file ({exc})") from None


def read_kitti(path: str | os.PathLike, check_rotation: bool = True) -> np.ndarray:
    """Read a KITTI pose file.

    Each line holds the row-major top 3×4 of a pose (12 numbers), optionally preceded by a
    frame index (13 numbers). Blank lines are skipped.

    Returns:
        ``(N, 4, 4)`` float64 poses.

    Raises:
        TrajectoryFormatError: naming the file and line for a wrong column count, a number
            that does not parse or is not finite, or a rotation block that is not a rotation;
            naming the file when it is empty or missing.
    """
    path = Path(path)
    text = _pose_text(path)
    rows: list[list[float]] = []
    columns: int | None = None
    for line_no, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        where = f"{path}:{line_no}"
        if len(fields) not in (12, 13):
            raise TrajectoryFormatError(
                f"{where}: expected 12 numbers (or 13 with a frame index), found {len(fields)}"
            )
        if columns is not None and len(fields) != columns:
            raise TrajectoryFormatError(
                f"{where}: {len(fields)} columns, but earlier lines have {columns}"
            )
        columns = len(fields)
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise TrajectoryFormatError(f"{where}: not a number in {line.strip()!r}") from None
        if not np.all(np.isfinite(values)):
            raise TrajectoryFormatError(f"{where}: non-finite value (nan or inf)")
        rows.append(values[-12:])
    if not rows:
        raise TrajectoryFormatError(f"{path}: empty pose file (no poses)")
    mats = np.asarray(rows).reshape(-1, 3, 4)
    poses = make_pose(mats[:, :, :3], mats[:, :, 3])
    if check_rotation:
        err = rotation_error(poses[:, :3, :3])
        bad = np.flatnonzero(err > ROTATION_TOLERANCE)
        if bad.size:
            line_no = _line_of_pose(text, int(bad[0]))
            raise TrajectoryFormatError(
                f"{path}:{line_no}: the 3×3 block is not a rotation "
                f"(orthonormality/determinant error {err[bad[0]]:.3g})"
            )
    return poses


def _line_of_pose(text: str, index: int) -> int:
    """1-based line number of the ``index``-th non-blank line."""
    count = -1
    for line_no, line in enumerate(text.splitlines(), start=1):
        if line.strip():
            count += 1
            if count == index:
                return line_no
    return index + 1


def format_kitti(poses: np.ndarray) -> str:
    """KITTI text for ``(N, 4, 4)`` poses: 12 numbers a line, ``%e`` like the devkit."""
    poses = np.asarray(poses, dtype=np.float64)
    buf = io.StringIO()
    np.savetxt(buf, poses[:, :3, :].reshape(-1, 12), fmt="%.9e")
    return buf.getvalue()


def write_kitti(path: str | os.PathLike, poses: np.ndarray) -> None:
    """Write ``(N, 4, 4)`` poses as a KITTI 12-column file, atomically."""
    atomic_write_text(path, format_kitti(poses))


def write_tum(path: str | os.PathLike, poses: np.ndarray, timestamps: np.ndarray) -> None:
    """Write TUM lines ``t x y z qx qy qz qw`` for ``(N, 4, 4)`` poses and ``(N,)`` seconds."""
    poses = np.asarray(poses, dtype=np.float64)
    timestamps = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    if len(timestamps) != len(poses):
        raise TrajectoryFormatError(f"{path}: {len(timestamps)} timestamps for {len(poses)} poses")
    quat = Rotation.from_matrix(poses[:, :3, :3]).as_quat()  # scipy order: x, y, z, w
    table = np.column_stack([timestamps, poses[:, :3, 3], quat])
    buf = io.StringIO()
    np.savetxt(buf, table, fmt="%.9f")
    atomic_write_text(path, buf.getvalue())


def read_tum(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file (``t x y z qx qy qz qw`` a line; ``#`` comments and blank lines skipped).

    Returns:
        ``(timestamps (N,), poses (N, 4, 4))``.

    Raises:
        TrajectoryFormatError: naming the file and line of a wrong column count, a value
            that is not a finite number, or a quaternion of zero length.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise TrajectoryFormatError(f"{path}: no such TUM file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryFormatError(f"{path}: cannot read TUM file ({exc})") from None
    rows = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        fields = line.split("#", 1)[0].split()
        if not fields:
            continue
        where = f"{path}:{line_no}"
        if len(fields) != 8:
            raise TrajectoryFormatError(
                f"{where}: expected 8 numbers 't x y z qx qy qz qw', found {len(fields)}"
            )
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise TrajectoryFormatError(f"{where}: not a number in {line.strip()[:60]!r}") from None
        if not np.all(np.isfinite(values)):
            raise TrajectoryFormatError(f"{where}: non-finite value (nan or inf)")
        if not np.linalg.norm(values[4:8]) > 1e-9:
            raise TrajectoryFormatError(f"{where}: the quaternion has zero length")
        rows.append(values)
    if not rows:
        raise TrajectoryFormatError(f"{path}: empty TUM file (no poses)")
    table = np.asarray(rows)
    rots = Rotation.from_quat(table[:, 4:8]).as_matrix()
    return table[:, 0], make_pose(rots, table[:, 1:4])


def read_trajectory(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None, str]:
    """Read a KITTI or a TUM pose file, told apart by its first line's column count.

    Returns:
        ``(poses (N, 4, 4), timestamps (N,) or None, "kitti" | "tum")``.

    Raises:
        TrajectoryFormatError: neither layout, or what :func:`read_kitti` /
            :func:`read_tum` refuse.
    """
    path = Path(path)
    text = _pose_text(path)
    for line in text.splitlines():
        fields = line.split("#", 1)[0].split()
        if fields:
            break
    else:
        raise TrajectoryFormatError(f"{path}: empty pose file (no poses)")
    if len(fields) == 8:
        timestamps, poses = read_tum(path)
        return poses, timestamps, "tum"
    if len(fields) in (12, 13):
        return read_kitti(path), None, "kitti"
    raise TrajectoryFormatError(
        f"{path}: {len(fields)} numbers on the first line; expected KITTI (12, or 13 with a "
        "frame index) or TUM (8: t x y z qx qy qz qw)"
    )
