"""Tests for vsvio.evaluate.anatomy on hand-made decisions, probabilities and poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsvio.errors import MetricError
from vsvio.evaluate.anatomy import (
    SINCE_BINS,
    frames_since_visual,
    gap_motion,
    policy_anatomy,
    pool_since,
)
from vsvio.geometry import accumulate

# Eight gaps; gap 0 is the forced visual one (no probability). Every p is distinct, so the
# ranks below are plain integers.
DECISIONS = np.array([1, 0, 0, 1, 0, 1, 1, 0])
PROBS = np.array([np.nan, 0.1, 0.3, 0.6, 0.2, 0.5, 0.15, 0.25])
# Ranks of p over gaps 1…7: [1, 5, 7, 3, 6, 2, 4]. Speeds (m/s) with ranks
# [2, 5, 7, 3, 6, 1, 4] differ by one place twice: rho = 1 - 6·2/(7·48) = 27/28.
SPEED = np.array([9.0, 2.0, 5.0, 7.0, 3.0, 6.0, 1.0, 4.0])
# Angular speeds (rad/s) with ranks [4, 1, 6, 2, 7, 3, 5]: sum of d² = 30, rho = 1 - 180/336.
ANGULAR = np.array([0.0, 0.4, 0.1, 0.6, 0.2, 0.7, 0.3, 0.5])


def _poses(speed: np.ndarray, angular: np.ndarray) -> np.ndarray:
    """A drive forward along the camera's z axis, turning about its y axis, at 10 Hz."""
    rel = np.zeros((len(speed), 6))
    rel[:, 1] = angular * 0.1
    rel[:, 5] = speed * 0.1
    return accumulate(rel)


def test_frames_since_the_last_visual_gap():
    assert frames_since_visual(DECISIONS).tolist() == [0, 1, 2, 3, 1, 2, 1, 1]
    assert frames_since_visual([0, 0, 1, 0]).tolist() == [0, 0, 0, 1]  # none before gap 3


def test_gap_motion_recovers_speed_and_angular_speed():
    speed, angular = gap_motion(_poses(SPEED, ANGULAR))
    np.testing.assert_allclose(speed, SPEED, atol=1e-9)
    np.testing.assert_allclose(angular, ANGULAR, atol=1e-6)  # arccos near 1 is coarse


def test_policy_anatomy_by_hand():
    out = policy_anatomy(DECISIONS, PROBS, _poses(SPEED, ANGULAR))
    # right after a visual gap: gaps 1, 4, 6, 7; right after a skip: gaps 2, 3, 5
    assert out["p_after_used"] == pytest.approx((0.1 + 0.2 + 0.15 + 0.25) / 4)
    assert out["p_after_skipped"] == pytest.approx((0.3 + 0.6 + 0.5) / 3)
    assert out["p_ratio"] == pytest.approx(0.175 / (1.4 / 3))
    assert out["p_mean"] == pytest.approx(2.1 / 7)
    assert out["p_std"] == pytest.approx(math.sqrt(0.835 / 7 - 0.3**2))
    assert out["spearman_speed"] == pytest.approx(27 / 28)
    assert out["spearman_angular_speed"] == pytest.approx(1 - 180 / 336)
    since = out["since_last_visual"]
    assert since["n"] == [4, 2, 1, 0, 0, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(since["mean"][:3], [0.175, 0.4, 0.6])
    assert all(math.isnan(v) for v in since["mean"][3:])


def test_the_last_bin_holds_ten_frames_and_more():
    decisions = np.array([1] + [0] * 14)  # gap t lies t gaps after the visual gap 0
    probs = np.concatenate([[np.nan], np.arange(1, 15) / 100])
    since = policy_anatomy(decisions, probs)["since_last_visual"]
    assert since["n"] == [1] * 9 + [5] and SINCE_BINS[-1] == "10+"
    assert since["mean"][-1] == pytest.approx(np.mean([0.10, 0.11, 0.12, 0.13, 0.14]))


def test_undefined_figures_are_nan():
    flat = policy_anatomy([1, 1, 1, 1], [np.nan, 0.2, 0.2, 0.2], _poses(SPEED[:4], ANGULAR[:4]))
    assert flat["p_std"] == pytest.approx(0.0, abs=1e-12) and flat["p_after_used"] == pytest.approx(
        0.2
    )
    assert math.isnan(flat["p_after_skipped"]) and math.isnan(flat["p_ratio"])
    assert math.isnan(flat["spearman_speed"])  # a constant p has no rank correlation
    none = policy_anatomy([1, 0, 1], [np.nan] * 3)  # a fixed schedule: no probabilities
    assert all(math.isnan(none[k]) for k in ("p_mean", "p_std", "spearman_speed"))
    with pytest.raises(MetricError, match="3 decisions but 2"):
        policy_anatomy([1, 0, 1], [np.nan, 0.5])
    with pytest.raises(MetricError, match="need 4 poses"):
        policy_anatomy([1, 0, 1], [np.nan, 0.5, 0.5], np.repeat(np.eye(4)[None], 3, 0))


def test_pooling_weights_each_bin_by_its_gaps():
    a = {"mean": [0.2, 0.4] + [None] * 8, "n": [3, 1] + [0] * 8}
    b = {"mean": [0.6] + [None] * 9, "n": [1] + [0] * 9}
    pooled = pool_since([a, b])
    assert pooled["bins"] == list(SINCE_BINS) and pooled["n"][:3] == [4, 1, 0]
    assert pooled["mean"][:2] == pytest.approx([(3 * 0.2 + 0.6) / 4, 0.4])
    assert math.isnan(pooled["mean"][2])
