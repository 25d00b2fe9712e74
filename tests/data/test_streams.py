"""Sensor streams → frame grid: frame selection, gaps, ground truth with holes."""

from __future__ import annotations

import numpy as np
import pytest

from vsvio.data.streams import GroundTruth, SensorStreams, align, select_frames
from vsvio.errors import DataError

MS = 1_000_000


def ns(times_s) -> np.ndarray:
    return np.round(np.asarray(times_s) * 1e9).astype(np.int64)


def test_select_frames_to_a_lower_rate_keeps_a_dropped_frame_a_gap() -> None:
    t = np.arange(21) * 0.05  # 20 Hz, 1 s
    t = np.delete(t, 6)  # frame at 0.30 s is lost
    index = select_frames(ns(t), rate_hz=10)
    np.testing.assert_allclose(t[index], [0.0, 0.1, 0.2, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])


def test_select_frames_keeps_a_last_frame_that_comes_a_little_early() -> None:
    """The euroc_micro bag round trip lost its last frame: 4.6999995 s is the 4.7 s target."""
    t = np.arange(95) * 0.05  # 20 Hz, 4.7 s
    t[-1] -= 5e-7  # clock jitter (or float seconds of a 1.4e9 s epoch)
    index = select_frames(ns(t), rate_hz=10)
    assert len(index) == 48 and index[-1] == 94
    assert np.array_equal(index, np.arange(0, 95, 2))


def test_select_frames_window_and_rate() -> None:
    t = np.arange(61) * (1 / 30)  # 30 Hz, 2 s
    index = select_frames(ns(t), start_s=0.5, duration_s=1.0, rate_hz=10)
    np.testing.assert_allclose(t[index], 0.5 + np.arange(11) / 10, atol=1e-9)
    assert np.array_equal(select_frames(ns(t)), np.arange(61))


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"rate_hz": 40}, "at most the camera's 30 Hz"),
        ({"start_s": 5.0}, "holds 0 frame(s)"),
        ({"start_s": -1.0}, "must be ≥ 0"),
        ({"duration_s": 0.01}, "holds 1 frame(s)"),
    ],
)
def test_select_frames_refuses(kwargs: dict, words: str) -> None:
    with pytest.raises(DataError, match=words.replace("(", r"\(").replace(")", r"\)")):
        select_frames(ns(np.arange(61) / 30), **kwargs)


def _streams(gt: GroundTruth | None = None) -> SensorStreams:
    frames = ns(np.arange(31) * 0.1)  # 3 s at 10 Hz
    imu_t = np.arange(-5, 306) * 0.01
    imu = np.column_stack([imu_t, 2 * imu_t, 3 * imu_t, -imu_t, 0 * imu_t, 0 * imu_t + 1])
    return SensorStreams(frames, ns(imu_t), imu, gt, source="rec")


def _gt(times_s: np.ndarray) -> GroundTruth:
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(times_s), 1))
    return GroundTruth(ns(times_s), np.column_stack([times_s, 0 * times_s, 0 * times_s]), quat)


def test_align_crops_to_the_ground_truth_and_interpolates_it() -> None:
    aligned = align(_streams(_gt(np.arange(5, 280) / 100 + 0.003)), require_poses=True)
    assert aligned.report.first == 1 and aligned.report.last == 27  # 0.1 … 2.7 s
    np.testing.assert_allclose(aligned.gt_poses[:, 0, 3], np.arange(1, 28) * 0.1, atol=1e-12)
    np.testing.assert_allclose(aligned.imu[:, 0], 0.1 + np.arange(261) * 0.01, atol=1e-12)


def test_ground_truth_with_a_hole() -> None:
    t = np.arange(0, 301) / 100
    t = t[(t < 1.0) | (t > 1.8)]
    streams = _streams(_gt(t))
    aligned = align(streams)  # inference: the frames stay, the poses go
    assert aligned.gt_poses is None and len(aligned.frame_ns) == 31
    assert "stops for 0.820 s at 0.990 s" in aligned.report.gt_dropped  # 0.99 → 1.81
    with pytest.raises(DataError, match="ground truth stops for 0.820 s"):
        align(streams, require_poses=True)
    with pytest.raises(DataError, match="no ground truth"):
        align(_streams(), require_poses=True)


def test_report_counts_dropped_frames() -> None:
    streams = _streams()
    keep = np.ones(31, bool)
    keep[[4, 5, 6, 20]] = False
    aligned = align(streams.select_frames(np.flatnonzero(keep)))
    gaps = [(round(g.start_s, 3), g.missing) for g in aligned.report.dropped_frames]
    assert gaps == [(0.3, 3), (1.9, 1)]
    assert aligned.report.frame_period_s == pytest.approx(0.1)
    assert aligned.report.imu_period_s == pytest.approx(0.01)
