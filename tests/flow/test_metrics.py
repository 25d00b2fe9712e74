"""EPE statistics against numpy, and the zero-flow baseline."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vsvio.flow.metrics import EPEStats, FlowScores


def test_epe_and_outliers_are_pixel_means_over_valid_pixels():
    rng = np.random.default_rng(0)
    pred, target = rng.normal(0, 3, (2, 3, 2, 8, 9)).astype(np.float32)
    valid = rng.random((3, 8, 9)) > 0.4
    stats = EPEStats(threshold=3.0)
    for b in (slice(0, 1), slice(1, 3)):  # two batches add up like one
        stats.add(*(torch.from_numpy(a[b]) for a in (pred, target, valid)))
    epe = np.sqrt(((pred - target) ** 2).sum(axis=1))[valid]
    assert stats.epe == pytest.approx(epe.mean(), rel=1e-6)
    assert stats.outlier_fraction == pytest.approx((epe > 3.0).mean())
    assert stats.pixels == valid.sum() and stats.pairs == 3


def test_zero_flow_scores_the_mean_magnitude():
    target = torch.zeros(1, 2, 4, 4)
    target[0, 0, :2], target[0, 1, 2:] = 6.0, -1.0  # half the pixels move 6 px, half 1 px
    valid = torch.ones(1, 4, 4, dtype=torch.bool)
    scores = FlowScores.with_threshold(3.0)
    scores.add(target.clone(), target, valid)
    out = scores.to_dict("val_")
    assert out["val_epe"] == 0.0 and out["val_outliers"] == 0.0
    assert out["val_zero_epe"] == pytest.approx(3.5) and out["val_zero_outliers"] == 0.5


def test_empty_stats_are_nan():
    assert np.isnan(EPEStats().epe) and np.isnan(EPEStats().outlier_fraction)
