"""Tests for vsvio.report.draw: the binning/averaging helpers and that every figure is drawn."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

import vsvio.report.draw as draw
import vsvio.report.draw_drive as draw_drive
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
    with Image.open(path) as image:
        assert image.format == "PNG"
        assert image.width >= min_size[0] and image.height >= min_size[1]


def test_trajectory_figure_draws_every_path_on_the_plane():
    gt = _path()
    est = gt.copy()
    est[:, 0, 3] += 2.0
    ax = draw.trajectory_figure({"a": est, "b": gt[:, :3, 3]}, gt, ("x", "z")).axes[0]
    lines = {line.get_label(): line for line in ax.lines}
    assert set(lines) == {"ground truth", "start", "a", "b"}
    np.testing.assert_array_equal(lines["ground truth"].get_xdata(), gt[:, 0, 3])
    np.testing.assert_array_equal(lines["ground truth"].get_ydata(), gt[:, 2, 3])  # z, not y
    np.testing.assert_array_equal(lines["a"].get_xdata(), gt[:, 0, 3] + 2.0)
    np.testing.assert_array_equal(lines["b"].get_ydata(), gt[:, 2, 3])  # (N, 3) positions too
    assert ax.dataLim.x1 == pytest.approx(gt[:, 0, 3].max() + 2.0)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(lines)
    none = draw.trajectory_figure({"a": est}, None).axes[0]
    assert [line.get_label() for line in none.lines] == ["a"]


def test_usage_heatmap_colours_each_gap_by_its_moving_average():
    poses = _path(7)
    decisions = np.array([1, 0, 0, 1, 1, 1])
    fig = draw.usage_heatmap_figure(poses, decisions, window=3)
    (lines,) = fig.axes[0].collections
    # centred window of 3 that shrinks at the ends, by hand
    expected = 100 * np.array([1 / 2, 1 / 3, 1 / 3, 2 / 3, 1, 1])
    np.testing.assert_allclose(lines.get_array(), expected)
    segments = lines.get_segments()
    assert len(segments) == 6
    np.testing.assert_allclose(segments[2], poses[2:4][:, [0, 2], 3])  # gap 2 joins frames 2, 3
    assert (lines.norm.vmin, lines.norm.vmax) == (0.0, 100.0)


def test_speed_heatmap_scale_starts_at_zero():
    speed = np.array([3.0, 5.0, 9.0, 4.0])
    (lines,) = draw.speed_heatmap_figure(_path(5), speed).axes[0].collections
    np.testing.assert_array_equal(lines.get_array(), speed)
    assert (lines.norm.vmin, lines.norm.vmax) == (0.0, 9.0)
    (flat,) = draw.speed_heatmap_figure(_path(5), np.zeros(4)).axes[0].collections
    assert (flat.norm.vmin, flat.norm.vmax) == (0.0, 1.0)  # standing still: a non-empty range


def test_usage_by_motion_bar_heights():
    omega = np.array([0.05, 0.05, 0.15, 0.15, 0.15, 0.35])  # rad/s: bins 0, 0, 1, 1, 1, 3
    speed = np.array([1.0, 3.0, 3.0, 5.0, 15.0, 15.0])  # m/s: bins 0, 1, 1, 2, 7, 7
    decisions = np.array([1, 0, 1, 1, 0, 1])
    fig = draw.usage_by_motion_figure({"a": (decisions, omega, speed)})
    angular, speeds = fig.axes[:2]
    heights = [bar.get_height() for bar in angular.patches]
    np.testing.assert_allclose(heights, [50, 200 / 3, 0, 100, 0, 0, 0])  # empty bins: 0
    heights = [bar.get_height() for bar in speeds.patches]
    np.testing.assert_allclose(heights, [100, 50, 100, 0, 0, 0, 0, 50])
    labels = [t.get_text() for t in angular.get_xticklabels()]
    assert labels[1] == "[0.1,0.2)\nn=3"


def test_decisions_figure_one_panel_per_segment():
    decisions = np.array([1, 1, 0, 0, 1, 0, 0, 0])
    probs = np.linspace(0.1, 0.8, 8)
    fig = draw_drive.decisions_figure(decisions, probs, [(0, 4), (4, 8)], ["turn", "straight"])
    first, second = fig.axes
    step, prob = first.lines
    np.testing.assert_array_equal(step.get_xdata(), [0, 1, 2, 3])
    np.testing.assert_array_equal(step.get_ydata(), [1, 1, 0, 0])
    np.testing.assert_allclose(prob.get_ydata(), probs[:4])
    np.testing.assert_array_equal(second.lines[0].get_ydata(), [1, 0, 0, 0])
    assert first.get_title(loc="left") == "frame gaps 0–3 · turn · usage 50 %"
    assert second.get_title(loc="left") == "frame gaps 4–7 · straight · usage 25 %"
    no_probs = draw_drive.decisions_figure(decisions, np.full(8, np.nan), [])
    (only,) = no_probs.axes
    assert [line.get_label() for line in only.lines] == ["decision $d_t$"]  # no p_t line


def test_every_figure_is_written_as_png(tmp_path):
    rng = np.random.default_rng(0)
    gt = _path()
    decisions = (rng.random(len(gt) - 1) < 0.4).astype(int)
    omega = np.abs(rng.normal(0.2, 0.2, len(gt) - 1))
    speed = np.abs(rng.normal(8, 4, len(gt) - 1))
    written = [
        draw.plot_trajectories(tmp_path / "traj.png", {"a": gt}, gt, title="t"),
        draw.plot_usage_heatmap(tmp_path / "usage.png", gt, decisions),
        draw.plot_speed_heatmap(tmp_path / "speed.png", gt, speed),
        draw.plot_usage_by_motion(tmp_path / "bins.png", {"a": (decisions, omega, speed)}),
        draw_drive.plot_decisions(tmp_path / "dec.png", decisions, rng.random(len(gt) - 1), []),
    ]
    for path in written:
        _check_png(path)
    assert not list(tmp_path.glob(".*"))  # atomic: no temporary files left


def test_heatmap_rejects_wrong_length(tmp_path):
    with pytest.raises(PlotError, match="one per frame gap"):
        draw.plot_speed_heatmap(tmp_path / "x.png", _path(10), np.ones(10))
    assert not (tmp_path / "x.png").exists()
