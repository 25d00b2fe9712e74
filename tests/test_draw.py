"""Tests for vsvio.draw: the binning/averaging helpers and that every figure is drawn."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

import vsvio.draw as draw
from vsvio.errors import PlotError


@given(
    st.lists(st.integers(0, 1), min_size=1, max_size=200),
    st.integers(1, 61),
)
@settings(max_examples=50, deadline=None)
def test_moving_average_stays_within_range_and_keeps_constants(values, window):
    values = np.array(values, dtype=float)
    avg = draw.moving_average(values, window)
    assert avg.shape == values.shape
    assert np.all(avg >= -1e-12) and np.all(avg <= 1 + 1e-12)
    assert np.allclose(draw.moving_average(np.ones_like(values), window), 1.0)


def test_moving_average_centred_window():
    x = np.zeros(61)
    x[30] = 1.0
    avg = draw.moving_average(x, 31)
    assert avg[30] == pytest.approx(1 / 31)
    assert avg[15] == pytest.approx(1 / 31) and avg[14] == 0.0


def test_usage_in_bins_counts_and_percentages():
    edges = draw.ANGULAR_VELOCITY_EDGES
    assert len(edges) == 8 and edges[-1] == pytest.approx(0.7)
    assert len(draw.SPEED_EDGES) == 9 and draw.SPEED_EDGES[-1] == 16.0
    values = np.array([0.05, 0.05, 0.15, 0.65, 0.7, -0.1, 0.1])
    decisions = np.array([1, 0, 1, 1, 1, 1, 0])
    usage, counts = draw.usage_in_bins(decisions, values, edges)
    assert counts.tolist() == [2, 2, 0, 0, 0, 0, 1]  # 0.7 and -0.1 fall outside, 0.1 → bin 1
    assert usage[0] == 50.0 and usage[1] == 50.0 and usage[6] == 100.0
    assert np.isnan(usage[2])
    with pytest.raises(PlotError, match="3 decisions but"):
        draw.usage_in_bins(decisions[:3], values, edges)


def _path(n: int = 120) -> np.ndarray:
    heading = np.cumsum(np.full(n, 0.02))
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, 0, 3] = np.cumsum(np.sin(heading))
    poses[:, 2, 3] = np.cumsum(np.cos(heading))
    return poses


def _check_png(path, min_size=(300, 200)):
    assert path.stat().st_size > 5000
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.width >= min_size[0] and image.height >= min_size[1]


def test_every_figure_is_written(tmp_path):
    rng = np.random.default_rng(0)
    gt = _path()
    est = gt.copy()
    est[:, :3, 3] += np.cumsum(rng.normal(0, 0.05, (len(gt), 3)), axis=0)
    decisions = (rng.random(len(gt) - 1) < 0.4).astype(int)
    probs = rng.random(len(gt) - 1)
    omega = np.abs(rng.normal(0.2, 0.2, len(gt) - 1))
    speed = np.abs(rng.normal(8, 4, len(gt) - 1))
    written = [
        draw.plot_trajectories(tmp_path / "traj.png", {"a": est, "b": gt}, gt, title="t"),
        draw.plot_trajectories(tmp_path / "traj_nogt.png", {"a": est[:, :3, 3]}, None),
        draw.plot_usage_heatmap(tmp_path / "usage.png", gt, decisions),
        draw.plot_usage_heatmap(tmp_path / "usage_const.png", gt, np.ones(len(gt) - 1)),
        draw.plot_speed_heatmap(tmp_path / "speed.png", gt, speed),
        draw.plot_usage_by_motion(
            tmp_path / "bins.png",
            {"a": (decisions, omega, speed), "b": (1 - decisions, omega, speed)},
        ),
        draw.plot_decisions(
            tmp_path / "dec.png", decisions, probs, [(0, 50), (60, 110)], ["turn", "straight"]
        ),
        draw.plot_decisions(
            tmp_path / "dec_noprob.png", decisions, np.full_like(probs, np.nan), []
        ),
    ]
    for path in written:
        _check_png(path)
    assert not list(tmp_path.glob(".*"))  # atomic: no temporary files left


def test_heatmap_rejects_wrong_length(tmp_path):
    with pytest.raises(PlotError, match="one per frame gap"):
        draw.plot_speed_heatmap(tmp_path / "x.png", _path(10), np.ones(10))
    assert not (tmp_path / "x.png").exists()
