"""How vsvio draws: figures from plain numpy arrays into PNG files, with matplotlib.

Only the ``vsvio.report.draw*`` modules and :mod:`vsvio.report.canvas` import matplotlib
(which figures a report holds, and of what, is :mod:`vsvio.evaluate.figures`). They never
touch pyplot's global state: every figure is a :class:`matplotlib.figure.Figure` drawn on
an Agg canvas, so plots work headless, in threads and in tests. Each figure has a
``*_figure`` function that draws it and returns the :class:`~matplotlib.figure.Figure`
(what the tests inspect), and a ``plot_*`` function that draws it into one PNG,
atomically, and returns the path.

Figures:

- :func:`plot_trajectories`: ground truth against every method in a top view (x–z for
  KITTI camera poses, x–y for EuRoC world poses).
- :func:`plot_usage_heatmap`: visual usage along the path, moving average over 31 frames.
- :func:`plot_speed_heatmap`: speed along the path.
- :func:`plot_usage_by_motion`: usage in angular-velocity and speed bins (paper Fig. 6).

The figures along one drive's time axis (decisions, errors) are in
:mod:`vsvio.report.draw_drive`, the policy anatomy in :mod:`vsvio.report.draw_anatomy`, and
the figure and file helpers they share in :mod:`vsvio.report.canvas`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from vsvio.errors import PlotError
from vsvio.report.canvas import figure, line_colors, plane_xy, save_png, style_top_view

#: Bin edges of the paper's Figure 6: [0, 0.1) … [0.6, 0.7) rad/s and [0, 2) … [14, 16) m/s.
ANGULAR_VELOCITY_EDGES = np.round(np.arange(0.0, 0.75, 0.1), 2)
SPEED_EDGES = np.arange(0.0, 17.0, 2.0)
USAGE_WINDOW = 31  # frames, as in the paper's usage heatmaps


def moving_average(values: np.ndarray, window: int = USAGE_WINDOW) -> np.ndarray:
    """Centred moving average of a ``(T,)`` series; the window shrinks at the ends.

    Shrinking (rather than zero-padding) keeps a constant series constant up to its ends,
    so a method that always uses vision reads 100 % everywhere.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if values.size == 0:
        return values
    window = max(1, min(int(window), values.size))
    kernel = np.ones(window)
    sums = np.convolve(values, kernel, mode="same")
    counts = np.convolve(np.ones_like(values), kernel, mode="same")
    return sums / counts


def usage_in_bins(
    decisions: np.ndarray, values: np.ndarray, edges: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Visual usage (%) of the frame gaps whose ``values`` fall into each bin ``[e_i, e_i+1)``.

    Args:
        decisions: ``(T,)`` 0/1 decisions per frame gap.
        values: ``(T,)`` the binned quantity per gap (rad/s or m/s).
        edges: ``(B+1,)`` increasing bin edges; values outside ``[edges[0], edges[-1])`` are
            left out, as in the paper's figure.

    Returns:
        ``(usage (B,) in %, NaN for an empty bin; counts (B,) gaps per bin)``.
    """
    decisions = np.asarray(decisions, dtype=np.float64).reshape(-1)
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    edges = np.asarray(edges, dtype=np.float64)
    if decisions.shape != values.shape:
        raise PlotError(f"{decisions.shape[0]} decisions but {values.shape[0]} binned values")
    index = np.searchsorted(edges, values, side="right") - 1
    inside = (index >= 0) & (index < len(edges) - 1)
    counts = np.bincount(index[inside], minlength=len(edges) - 1)
    used = np.bincount(index[inside], weights=decisions[inside], minlength=len(edges) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        usage = np.where(counts > 0, 100.0 * used / np.maximum(counts, 1), np.nan)
    return usage, counts


def plot_trajectories(
    path: str | os.PathLike,
    estimates: Mapping[str, np.ndarray],
    ground_truth: np.ndarray | None = None,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
) -> Path:
    """:func:`trajectory_figure` as a PNG at ``path``."""
    return save_png(trajectory_figure(estimates, ground_truth, plane, title), path)


def trajectory_figure(
    estimates: Mapping[str, np.ndarray],
    ground_truth: np.ndarray | None = None,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
):
    """Top view of ground truth and every method's trajectory.

    Args:
        estimates: method name → ``(N, 4, 4)`` poses (or ``(N, 3)`` positions), in metres.
        ground_truth: ``(N, 4, 4)`` reference poses, drawn dashed black; optional.
        plane: the two world axes to show, e.g. ``("x", "z")`` for KITTI camera poses.
    """
    fig = figure(6.4, 5.6)
    ax = fig.add_subplot()
    if ground_truth is not None:
        gt = plane_xy(ground_truth, plane)
        ax.plot(gt[:, 0], gt[:, 1], "k--", lw=2.0, label="ground truth", zorder=1)
        ax.plot(gt[0, 0], gt[0, 1], "ko", ms=6, label="start", zorder=6)
    colors = line_colors(len(estimates))
    for (name, poses), color in zip(estimates.items(), colors, strict=True):
        xy = plane_xy(poses, plane)
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.4, label=name)
    style_top_view(ax, plane)
    ax.set_title(title or "trajectory (top view)")
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    return fig


def _path_heatmap(
    poses: np.ndarray,
    values: np.ndarray,
    label: str,
    title: str,
    plane: tuple[str, str],
    cmap: str,
    vmin: float | None,
    vmax: float | None,
) -> Path:
    """A path coloured per frame gap: segment ``t`` joins frames ``t`` and ``t+1``."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    xy = plane_xy(poses, plane)
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) != len(xy) - 1:
        raise PlotError(f"{len(values)} values for {len(xy)} poses; need one per frame gap")
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    vmin = float(np.nanmin(values)) if vmin is None else vmin
    vmax = float(np.nanmax(values)) if vmax is None else vmax
    if vmax <= vmin:  # a constant series still needs a non-empty colour range
        vmax = vmin + 1.0
    fig = figure(6.4, 5.6)
    ax = fig.add_subplot()
    lines = LineCollection(
        segments, cmap=cmap, norm=Normalize(vmin, vmax), linewidths=3.0, capstyle="round"
    )
    lines.set_array(values)
    ax.add_collection(lines)
    ax.plot(xy[0, 0], xy[0, 1], "ko", ms=6, label="start")
    ax.autoscale_view()
    style_top_view(ax, plane)
    ax.legend(loc="best", fontsize=8)
    fig.colorbar(lines, ax=ax, label=label, shrink=0.85)
    ax.set_title(title)
    return fig


def plot_usage_heatmap(
    path: str | os.PathLike,
    poses: np.ndarray,
    decisions: np.ndarray,
    window: int = USAGE_WINDOW,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
) -> Path:
    """:func:`usage_heatmap_figure` as a PNG at ``path``."""
    return save_png(usage_heatmap_figure(poses, decisions, window, plane, title), path)


def usage_heatmap_figure(
    poses: np.ndarray,
    decisions: np.ndarray,
    window: int = USAGE_WINDOW,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
):
    """Visual usage along the path: moving average of ``(N-1,)`` decisions, in %.

    Args:
        poses: ``(N, 4, 4)`` poses to draw the path with (ground truth where there is one).
        decisions: ``(N-1,)`` 0/1 per frame gap.
        window: moving-average length in frames (31 in the paper).
    """
    usage = 100.0 * moving_average(decisions, window)
    return _path_heatmap(
        poses,
        usage,
        label=f"visual usage (%), moving average over {window} frames",
        title=title or "visual usage along the path",
        plane=plane,
        cmap="viridis",
        vmin=0.0,
        vmax=100.0,
    )


def plot_speed_heatmap(
    path: str | os.PathLike,
    poses: np.ndarray,
    speed: np.ndarray,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
) -> Path:
    """:func:`speed_heatmap_figure` as a PNG at ``path``."""
    return save_png(speed_heatmap_figure(poses, speed, plane, title), path)


def speed_heatmap_figure(
    poses: np.ndarray,
    speed: np.ndarray,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
):
    """Speed along the path; ``speed`` is ``(N-1,)`` in m/s, one value per frame gap."""
    return _path_heatmap(
        poses,
        speed,
        label="speed (m/s)",
        title=title or "speed along the path",
        plane=plane,
        cmap="plasma",
        vmin=0.0,
        vmax=None,
    )


def plot_usage_by_motion(
    path: str | os.PathLike,
    methods: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    angular_edges: np.ndarray = ANGULAR_VELOCITY_EDGES,
    speed_edges: np.ndarray = SPEED_EDGES,
    title: str = "",
) -> Path:
    """:func:`usage_by_motion_figure` as a PNG at ``path``."""
    return save_png(usage_by_motion_figure(methods, angular_edges, speed_edges, title), path)


def usage_by_motion_figure(
    methods: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    angular_edges: np.ndarray = ANGULAR_VELOCITY_EDGES,
    speed_edges: np.ndarray = SPEED_EDGES,
    title: str = "",
):
    """Usage against angular-velocity bins and speed bins (the paper's Figure 6).

    Args:
        methods: name → ``(decisions (T,), angular velocity (T,) rad/s, speed (T,) m/s)``,
            one entry per frame gap, pooled over sequences.
    """
    fig = figure(10.0, 4.2)
    axes = fig.subplots(1, 2)
    panels = (
        (axes[0], 1, np.asarray(angular_edges), "angular velocity (rad/s)", "{:.1f}"),
        (axes[1], 2, np.asarray(speed_edges), "speed (m/s)", "{:.0f}"),
    )
    colors = line_colors(len(methods))
    width = 0.8 / max(1, len(methods))
    for ax, column, edges, xlabel, fmt in panels:
        centers = np.arange(len(edges) - 1)
        totals = np.zeros(len(edges) - 1, dtype=int)
        for k, ((name, arrays), color) in enumerate(zip(methods.items(), colors, strict=True)):
            usage, counts = usage_in_bins(arrays[0], arrays[column], edges)
            totals = np.maximum(totals, counts)
            offset = (k - (len(methods) - 1) / 2) * width
            ax.bar(centers + offset, np.nan_to_num(usage), width, color=color, label=name)
        ax.set_xticks(centers)
        # Sample counts under each bin: a 100 % bar over 3 gaps means little.
        ax.set_xticklabels(
            [
                f"[{fmt.format(a)},{fmt.format(b)})\nn={n}"
                for a, b, n in zip(edges[:-1], edges[1:], totals, strict=True)
            ],
            fontsize=7,
        )
        ax.set_xlabel(xlabel)
        ax.set_ylabel("visual usage (%)")
        ax.set_ylim(0, 105)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_title("usage vs angular velocity")
    axes[1].set_title("usage vs speed")
    axes[1].legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig
