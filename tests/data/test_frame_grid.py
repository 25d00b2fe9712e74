"""The frame grid (10 IMU samples a frame gap) and KITTI raw's resampling onto it, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from vsvio.data.frame_grid import frame_grid
from vsvio.data.kitti_raw import resample_imu
from vsvio.errors import DataError


def test_grid_in_seconds_and_in_nanoseconds():
    np.testing.assert_allclose(
        frame_grid(np.array([0.0, 0.1, 0.3])),
        [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09,
         0.1, 0.12, 0.14, 0.16, 0.18, 0.2, 0.22, 0.24, 0.26, 0.28, 0.3],
        atol=1e-15,
    )  # fmt: skip
    ns = np.array([10**18, 10**18 + 33], dtype=np.int64)  # 33 ns: steps of 3.3 ns, floored
    grid = frame_grid(ns)
    assert grid.dtype == np.int64
    assert (grid - 10**18).tolist() == [0, 3, 6, 9, 13, 16, 19, 23, 26, 29, 33]


def test_resampling_a_linear_stream_is_exact_and_reports_the_gap():
    t = np.arange(0.0, 1.0001, 0.01)  # 100 Hz
    t = np.delete(t, np.arange(40, 45))  # 5 samples missing after 0.39 s
    signal = np.column_stack([2 * t + 1, -t])
    frames = np.array([0.05, 0.25, 0.47, 0.65])
    out, dropouts, nominal, dropped = resample_imu(t, signal, frames)
    grid = frame_grid(frames)
    np.testing.assert_allclose(out, np.column_stack([2 * grid + 1, -grid]), atol=1e-12)
    assert nominal == pytest.approx(0.01) and dropped == 0
    (gap,) = dropouts
    assert gap.missing_samples == 5 and gap.duration_s == pytest.approx(0.06)
    assert gap.start_s == pytest.approx(0.39 - 0.05) and gap.frames == (1, 1)


def test_frames_beyond_the_stream_are_an_error():
    t = np.arange(0.0, 1.0, 0.01)
    with pytest.raises(DataError, match="images span"):
        resample_imu(t, np.zeros((len(t), 6)), np.array([0.5, 1.5]), where="x.csv")
