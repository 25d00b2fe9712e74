"""imus/NN.mat: scipy reads back what we write, the bytes are stable, bad files name themselves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from vsvio.data.imu_io import read_imu_mat, write_imu_mat
from vsvio.errors import DataError


def test_written_file_is_plain_matlab_with_one_variable(tmp_path: Path) -> None:
    imu = np.arange(66, dtype=np.float64).reshape(11, 6) / 7
    write_imu_mat(tmp_path / "00.mat", imu)
    content = scipy.io.loadmat(tmp_path / "00.mat")  # the reader MATLAB users would use
    assert [k for k in content if not k.startswith("__")] == ["imu_data_interp"]
    np.testing.assert_array_equal(content["imu_data_interp"], imu)
    np.testing.assert_array_equal(read_imu_mat(tmp_path / "00.mat"), imu)


def test_imu_file_is_byte_stable(tmp_path: Path) -> None:
    imu = np.arange(66, dtype=np.float64).reshape(11, 6)
    write_imu_mat(tmp_path / "a.mat", imu)
    write_imu_mat(tmp_path / "b.mat", imu)
    header = (tmp_path / "a.mat").read_bytes()[:116]
    assert (tmp_path / "a.mat").read_bytes() == (tmp_path / "b.mat").read_bytes()
    assert b"vsvio" in header and b"Created on" not in header  # no clock in the file


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no such IMU file"),
        (b"not a mat file", "not a readable MATLAB file"),
        ({"imu": np.zeros((3, 6))}, "no variable 'imu_data_interp'"),
        ({"imu_data_interp": np.zeros((3, 5))}, r"shape \(3, 5\)"),
        ({"imu_data_interp": np.array([[0.0] * 6, [np.nan] + [0.0] * 5])}, "row 1"),
    ],
)
def test_bad_files_name_the_file(tmp_path: Path, content, message: str) -> None:
    path = tmp_path / "07.mat"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        scipy.io.savemat(path, content)
    with pytest.raises(DataError, match=message) as info:
        read_imu_mat(path)
    assert "07.mat" in str(info.value)
