"""How vsvio draws: figures from plain numpy arrays into PNG files, with matplotlib.

This is the only vsvio module that imports matplotlib (which figures a report holds, and
of what, is :mod:`vsvio.evaluate.figures`). It never touches pyplot's global
state: every figure is a :class:`matplotlib.figure.Figure` drawn on an Agg canvas, so plots
work headless, in threads and in tests. Each figure has a ``*_figure`` function that draws
it and returns the :class:`~matplotlib.figure.Figure` (what the tests inspect), and a
``plot_*`` function that draws it into one PNG, atomically, and returns the path.

Figures:

- :func:`plot_trajectories`: ground truth against every method in a top view (x–z for
  KITTI camera poses, x–y for EuRoC world poses).
- :func:`plot_usage_heatmap`: visual usage along the path, moving average over 31 frames.
- :func:`plot_speed_heatmap`: speed along the path.
- :func:`plot_usage_by_motion`: usage in angular-velocity and speed bins (paper Fig. 6).
- :func:`plot_decisions`: decision pulses d_t and probabilities p_t over segments (Fig. 5).
- :func:`plot_errors`: position error along the drive, t_rel and r_rel by segment length.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vsvio.atomic import atomic_path
from vsvio.errors import PlotError

#: Bin edges of the paper's Figure 6: [0, 0.1) … [0.6, 0.7) rad/s and [0, 2) … [14, 16) m/s.
ANGULAR_VELOCITY_EDGES = np.round(np.arange(0.0, 0.75, 0.1), 2)
SPEED_EDGES = np.arange(0.0, 17.0, 2.0)
USAGE_WINDOW = 31  # frames, as in the paper's usage heatmaps

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_DPI = 120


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


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)
    return path


def _plane(poses_or_positions: np.ndarray, plane: tuple[str, str]) -> np.ndarray:
    """``(N, 2)`` coordinates of ``(N, 4, 4)`` poses or ``(N, 3)`` positions on ``plane``."""
    arr = np.asarray(poses_or_positions, dtype=np.float64)
    positions = arr[:, :3, 3] if arr.ndim == 3 else arr[:, :3]
    return positions[:, [_AXIS_INDEX[plane[0]], _AXIS_INDEX[plane[1]]]]


def _style_top_view(ax, plane: tuple[str, str]) -> None:
    ax.set_xlabel(f"{plane[0]} (m)")
    ax.set_ylabel(f"{plane[1]} (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def plot_trajectories(
    path: str | os.PathLike,
    estimates: Mapping[str, np.ndarray],
    ground_truth: np.ndarray | None = None,
    plane: tuple[str, str] = ("x", "z"),
    title: str = "",
) -> Path:
    """:func:`trajectory_figure` as a PNG at ``path``."""
    return _save(trajectory_figure(estimates, ground_truth, plane, title), path)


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
    fig = _figure(6.4, 5.6)
    ax = fig.add_subplot()
    if ground_truth is not None:
        gt = _plane(ground_truth, plane)
        ax.plot(gt[:, 0], gt[:, 1], "k--", lw=2.0, label="ground truth", zorder=1)
        ax.plot(gt[0, 0], gt[0, 1], "ko", ms=6, label="start", zorder=6)
    colors = _colors(len(estimates))
    for (name, poses), color in zip(estimates.items(), colors, strict=True):
        xy = _plane(poses, plane)
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.4, label=name)
    _style_top_view(ax, plane)
    ax.set_title(title or "trajectory (top view)")
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    return fig


def _colors(count: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(count)]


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

    xy = _plane(poses, plane)
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) != len(xy) - 1:
        raise PlotError(f"{len(values)} values for {len(xy)} poses; need one per frame gap")
    segments = np.stack([xy[:-1], xy[1:]], axis=1)
    vmin = float(np.nanmin(values)) if vmin is None else vmin
    vmax = float(np.nanmax(values)) if vmax is None else vmax
    if vmax <= vmin:  # a constant series still needs a non-empty colour range
        vmax = vmin + 1.0
    fig = _figure(6.4, 5.6)
    ax = fig.add_subplot()
    lines = LineCollection(
        segments, cmap=cmap, norm=Normalize(vmin, vmax), linewidths=3.0, capstyle="round"
    )
    lines.set_array(values)
    ax.add_collection(lines)
    ax.plot(xy[0, 0], xy[0, 1], "ko", ms=6, label="start")
    ax.autoscale_view()
    _style_top_view(ax, plane)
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
    return _save(usage_heatmap_figure(poses, decisions, window, plane, title), path)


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
    return _save(speed_heatmap_figure(poses, speed, plane, title), path)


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
    return _save(usage_by_motion_figure(methods, angular_edges, speed_edges, title), path)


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
    fig = _figure(10.0, 4.2)
    axes = fig.subplots(1, 2)
    panels = (
        (axes[0], 1, np.asarray(angular_edges), "angular velocity (rad/s)", "{:.1f}"),
        (axes[1], 2, np.asarray(speed_edges), "speed (m/s)", "{:.0f}"),
    )
    colors = _colors(len(methods))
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


def plot_decisions(
    path: str | os.PathLike,
    decisions: np.ndarray,
    probs: np.ndarray,
    segments: Sequence[tuple[int, int]],
    labels: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """:func:`decisions_figure` as a PNG at ``path``."""
    return _save(decisions_figure(decisions, probs, segments, labels, title), path)


def decisions_figure(
    decisions: np.ndarray,
    probs: np.ndarray,
    segments: Sequence[tuple[int, int]],
    labels: Sequence[str] | None = None,
    title: str = "",
):
    """Decision pulses d_t and policy probabilities p_t over segments (the paper's Figure 5).

    Args:
        decisions: ``(T,)`` 0/1 per frame gap.
        probs: ``(T,)`` probability of using vision per gap; NaN where the strategy has none.
        segments: ``[(start, stop), ...]`` gap ranges to show, one panel each.
        labels: a caption per segment (e.g. "sharpest turn").
    """
    decisions = np.asarray(decisions, dtype=np.float64).reshape(-1)
    probs = np.asarray(probs, dtype=np.float64).reshape(-1)
    if not segments:
        segments = [(0, len(decisions))]
    fig = _figure(9.0, 1.0 + 1.9 * len(segments))
    axes = np.atleast_1d(fig.subplots(len(segments), 1, squeeze=False)[:, 0])
    for i, (ax, (start, stop)) in enumerate(zip(axes, segments, strict=True)):
        frames = np.arange(start, stop)
        d = decisions[start:stop]
        ax.fill_between(frames, d, step="post", color="tab:blue", alpha=0.35, lw=0)
        ax.step(frames, d, where="post", color="tab:blue", lw=1.0, label="decision $d_t$")
        p = probs[start:stop]
        if np.isfinite(p).any():
            ax.plot(
                frames, p, color="tab:orange", lw=1.4, marker=".", ms=3, label="probability $p_t$"
            )
        ax.set_ylim(-0.05, 1.1)
        ax.set_xlim(start, max(stop - 1, start + 1))
        ax.set_ylabel("use vision")
        caption = labels[i] if labels is not None and i < len(labels) else ""
        usage = 100.0 * d.mean() if d.size else float("nan")
        caption = f" · {caption}" if caption else ""
        ax.set_title(
            f"frame gaps {start}–{stop - 1}{caption} · usage {usage:.0f} %",
            fontsize=9,
            loc="left",
        )
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("frame gap t")
    axes[0].legend(loc="upper right", fontsize=8, ncols=2)
    if title:
        fig.suptitle(title)
    return fig


def plot_errors(
    path: str | os.PathLike,
    ground_truth: np.ndarray,
    estimate: np.ndarray,
    per_length: Mapping,
    title: str = "",
) -> Path:
    """:func:`errors_figure` as a PNG at ``path``."""
    return _save(errors_figure(ground_truth, estimate, per_length, title), path)


def errors_figure(
    ground_truth: np.ndarray, estimate: np.ndarray, per_length: Mapping, title: str = ""
):
    """Position error along the drive, and t_rel / r_rel by segment length (the devkit's).

    Args:
        ground_truth, estimate: ``(N, 4, 4)`` poses in one frame (the estimate starts at the
            ground truth's first pose, as vsvio's runs do).
        per_length: ``{length_m: {"t_rel", "r_rel", "segments"}}`` of
            :func:`vsvio.metrics.trajectory_metrics`; lengths without a segment are left out.
    """
    gt = np.asarray(ground_truth, dtype=np.float64)[:, :3, 3]
    est = np.asarray(estimate, dtype=np.float64)[:, :3, 3]
    distance = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt, axis=0), axis=1))])
    fig = _figure(12.0, 3.4)
    axes = fig.subplots(1, 3)
    axes[0].plot(distance, np.linalg.norm(est - gt, axis=1), color="tab:red", lw=1.2)
    axes[0].set_xlabel("distance travelled (m)")
    axes[0].set_ylabel("position error (m)")
    axes[0].set_ylim(bottom=0)
    axes[0].grid(True, alpha=0.3)
    rows = sorted(
        (int(k), v) for k, v in per_length.items() if v.get("segments") and v["t_rel"] is not None
    )
    for ax, key, label in (
        (axes[1], "t_rel", "translation error (%)"),
        (axes[2], "r_rel", "rotation error (deg/100 m)"),
    ):
        if not rows:
            ax.text(0.5, 0.5, f"{label}:\nno KITTI segment\n(the drive is under 100 m)",
                    ha="center", va="center", transform=ax.transAxes)  # fmt: skip
            ax.set_axis_off()
            continue
        ax.plot([k for k, _ in rows], [v[key] for _, v in rows], "o-", color="tab:blue")
        ax.set_xlabel("segment length (m)")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or "errors")
    return fig
