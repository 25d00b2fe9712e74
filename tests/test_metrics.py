"""The KITTI metric against the official devkit's numbers, and the other metrics."""

from __future__ import annotations

import numpy as np
import pytest

from vsvio import geometry
from vsvio.errors import MetricError
from vsvio.metrics import (
    ate_rmse,
    kitti_score,
    kitti_segment_errors,
    relative_pose_rmse,
    scale_factors,
    trajectory_metrics,
    visual_usage,
)
from vsvio.trajectory_io import read_kitti


@pytest.fixture(scope="module")
def seq09(shared_data):
    gt = read_kitti(shared_data / "kitti" / "poses" / "09.txt")
    est = read_kitti(shared_data / "reference" / "example_09_estimate.txt")
    devkit = np.loadtxt(shared_data / "reference" / "example_09_devkit_segment_errors.txt")
    return gt, est, devkit


def test_matches_devkit_totals(seq09):
    gt, est, _ = seq09
    score = kitti_score(kitti_segment_errors(gt, est))
    assert score.segments == 958
    assert score.t_rel == pytest.approx(2.606842, abs=5e-4)
    assert score.r_rel == pytest.approx(0.287710, abs=5e-4)
    # kitti-odom-eval's figures, to more digits
    assert score.t_rel == pytest.approx(2.6068429, abs=1e-6)
    assert score.r_rel == pytest.approx(0.2877072, abs=1e-6)


def test_matches_devkit_per_segment(seq09):
    gt, est, devkit = seq09
    seg = kitti_segment_errors(gt, est)
    assert len(seg) == len(devkit)
    np.testing.assert_array_equal(seg.first_frame, devkit[:, 0])
    np.testing.assert_array_equal(seg.length, devkit[:, 3])
    # the devkit prints 6 significant digits
    np.testing.assert_allclose(seg.r_err, devkit[:, 1], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(seg.t_err, devkit[:, 2], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(seg.speed, devkit[:, 4], rtol=1e-5)


def test_per_length_pools_back_to_total(seq09):
    gt, est, _ = seq09
    score = kitti_score(kitti_segment_errors(gt, est))
    assert sorted(score.per_length) == [100, 200, 300, 400, 500, 600, 700, 800]
    counts = np.array([v["segments"] for v in score.per_length.values()])
    t_rels = np.array([v["t_rel"] for v in score.per_length.values()])
    assert counts.sum() == score.segments
    assert np.sum(counts * t_rels) / counts.sum() == pytest.approx(score.t_rel, rel=1e-12)


def test_pooling_across_sequences_is_a_mean_over_all_segments(seq09):
    gt, est, _ = seq09
    a = kitti_segment_errors(gt[:800], est[:800])
    b = kitti_segment_errors(gt[800:], est[800:])
    pooled = kitti_score([a, b])
    manual = 100 * np.mean(np.concatenate([a.t_err, b.t_err]))
    assert pooled.segments == len(a) + len(b)
    assert pooled.t_rel == pytest.approx(manual, rel=1e-12)


def drive(n=1200, speed=1.0, yaw_rate=0.01):
    rel = np.tile([0.0, yaw_rate, 0.0, 0.0, 0.0, speed], (n - 1, 1))
    return geometry.accumulate(rel)


def test_perfect_estimate_scores_zero():
    gt = drive()
    result = trajectory_metrics(gt, gt.copy())
    assert result["t_rel"] == pytest.approx(0, abs=1e-9)
    assert result["r_rel"] == pytest.approx(0, abs=1e-6)
    assert result["t_rmse"] == pytest.approx(0, abs=1e-12)
    assert result["ate_rmse"] == pytest.approx(0, abs=1e-9)


def test_scale_error_gives_known_t_rel():
    # An estimate that travels 2 % further on a straight line at 1 m/frame. The devkit ends
    # a segment of length L at the first frame *beyond* L, i.e. L+1 m later, so each segment
    # carries 0.02·(L+1) m of error over L.
    gt = drive(yaw_rate=0.0)
    est = drive(speed=1.02, yaw_rate=0.0)
    result = trajectory_metrics(gt, est)
    seg = kitti_segment_errors(gt, est)
    expected = 100 * np.mean(0.02 * (seg.length + 1) / seg.length)
    assert result["t_rel"] == pytest.approx(expected, rel=1e-9)
    assert 2.0 < result["t_rel"] < 2.03
    assert result["t_rmse"] == pytest.approx(0.02, rel=1e-9)


def test_sim3_alignment_removes_scale_error():
    gt = drive(n=300, yaw_rate=0.02)
    est = drive(n=300, speed=1.05, yaw_rate=0.02)
    assert ate_rmse(gt, est, "sim3") == pytest.approx(0.0, abs=1e-6)
    assert ate_rmse(gt, est, "se3") > 0.5
    assert ate_rmse(gt, est, "none") > ate_rmse(gt, est, "se3")


def test_scale_factors_of_an_estimate_five_percent_long():
    # the same curve driven 5 % further: every position is 1.05× the true one about the
    # start, so Sim(3) shrinks it by 1/1.05 and the path is 1.05× as long
    gt = drive(n=300, yaw_rate=0.02)
    est = drive(n=300, speed=1.05, yaw_rate=0.02)
    factors = scale_factors(gt, est)
    assert factors["scale"] == pytest.approx(1 / 1.05, rel=1e-9)
    assert factors["path_ratio"] == pytest.approx(1.05, rel=1e-9)
    result = trajectory_metrics(gt, est)
    assert result["scale"] == factors["scale"] and result["path_ratio"] == factors["path_ratio"]
    straight = drive(yaw_rate=0.0)  # collinear: no Sim(3) scale, the path ratio still exists
    line = scale_factors(straight, drive(speed=0.9, yaw_rate=0.0))
    assert np.isnan(line["scale"]) and line["path_ratio"] == pytest.approx(0.9)


def test_ate_on_a_straight_line_is_null_not_another_alignment():
    # Umeyama is degenerate for collinear positions: the SE(3) figure does not exist, and the
    # origin-aligned one is reported under its own name
    gt = drive(yaw_rate=0.0)
    est = gt.copy()
    est[:, 0, 3] += 1.0
    assert np.isnan(ate_rmse(gt, est, "se3")) and np.isnan(ate_rmse(gt, est, "sim3"))
    assert ate_rmse(gt, est, "origin") == pytest.approx(0.0, abs=1e-9)
    result = trajectory_metrics(gt, est)
    assert result["ate_rmse"] is None and result["ate_origin_rmse"] == pytest.approx(0, abs=1e-9)
    curved = drive(n=300, yaw_rate=0.02)
    shifted = curved.copy()
    shifted[:, 0, 3] += 2.0
    assert ate_rmse(curved, shifted, "none") == pytest.approx(2.0)
    assert ate_rmse(curved, shifted, "origin") == pytest.approx(0.0, abs=1e-9)


def test_rotation_rmse_in_degrees():
    gt = drive(n=50)
    rel = geometry.relative_poses(gt)
    rel[:, 1] += np.radians(0.5)
    t_rmse, r_rmse = relative_pose_rmse(gt, geometry.accumulate(rel))
    assert r_rmse == pytest.approx(0.5, rel=1e-6)
    assert t_rmse == pytest.approx(0.0, abs=1e-9)


def test_short_trajectory_has_no_segments():
    gt = drive(n=50)
    result = trajectory_metrics(gt, gt)
    assert result["segments"] == 0 and result["t_rel"] is None


def test_length_mismatch_is_an_error():
    with pytest.raises(MetricError, match="poses"):
        kitti_segment_errors(drive(n=20), drive(n=21))
    with pytest.raises(MetricError):
        ate_rmse(drive(n=20), drive(n=20), alignment="affine")


def test_visual_usage():
    assert visual_usage(np.array([1, 0, 0, 1])) == 50.0
    with pytest.raises(MetricError):
        visual_usage(np.array([]))
