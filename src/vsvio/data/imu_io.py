"""IMU files in the KITTI odometry layout: ``imus/NN.mat``, read and written in one place.

The format is the one the original Visual-Selective-VIO release ships: a MATLAB 5 file with
one float64 variable ``imu_data_interp`` of shape ``(10(N-1)+1, 6)`` (``ax ay az`` in m/s²,
``wx wy wz`` in rad/s, sample ``10k`` on frame ``k``). The KITTI loader, the KITTI-raw
converter and the simulator all go through :func:`read_imu_mat` and :func:`write_imu_mat`.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from vsvio.errors import DataError

IMU_KEY = "imu_data_interp"

# savemat stamps the creation time into the 116-byte header text; a fixed text keeps the
# file byte-identical across runs (the simulator promises that for a given seed).
_MAT_HEADER = b"MATLAB 5.0 MAT-file, written by vsvio"


def read_imu_mat(path: str | os.PathLike) -> np.ndarray:
    """Read an ``imus/NN.mat`` file.

    Returns:
        ``(M, 6)`` float64: ``ax ay az`` (m/s², vehicle frame) and ``wx wy wz`` (rad/s).

    Raises:
        DataError: naming the file when it is missing, unreadable, lacks the key, has the
            wrong shape or holds non-finite values.
    """
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such IMU file")
    try:
        content = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises a zoo of types for a damaged file
        raise DataError(f"{path}: not a readable MATLAB file ({exc})") from None
    if IMU_KEY not in content:
        keys = sorted(k for k in content if not k.startswith("__"))
        raise DataError(f"{path}: no variable {IMU_KEY!r} (found {keys})")
    raw = content[IMU_KEY]
    if not isinstance(raw, np.ndarray) or raw.dtype.kind not in "fiub":
        # complex, string, cell or struct arrays would convert (or fail) unpredictably
        kind = raw.dtype if isinstance(raw, np.ndarray) else type(raw).__name__
        raise DataError(f"{path}: {IMU_KEY} holds {kind} values, not real numbers")
    imu = raw.astype(np.float64)
    if imu.ndim != 2 or imu.shape[1] != 6:
        raise DataError(f"{path}: {IMU_KEY} has shape {imu.shape}, expected (M, 6)")
    bad = np.flatnonzero(~np.isfinite(imu).all(axis=1))
    if bad.size:
        raise DataError(f"{path}: non-finite IMU value in row {int(bad[0])}")
    return imu


def write_imu_mat(path: str | os.PathLike, imu: np.ndarray) -> None:
    """Write ``(M, 6)`` ``imu`` in the shipped format (MAT 5, one uncompressed float64
    variable) atomically; the same array always gives the same bytes."""
    import scipy.io

    from vsvio.atomic import atomic_path

    buffer = io.BytesIO()
    scipy.io.savemat(
        buffer,
        {IMU_KEY: np.ascontiguousarray(imu, dtype=np.float64)},
        format="5",
        do_compression=False,
    )
    data = bytearray(buffer.getvalue())
    data[:116] = _MAT_HEADER.ljust(116, b" ")
    with atomic_path(path) as tmp:
        tmp.write_bytes(bytes(data))
