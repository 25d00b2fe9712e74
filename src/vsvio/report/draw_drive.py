"""Figures along one drive's time axis: the decisions (the paper's Figure 5) and the errors.

Each has a ``*_figure`` function that returns the figure and a ``plot_*`` function that
writes it into one PNG (see :mod:`vsvio.report.draw`).

- :func:`plot_decisions`: decision pulses d_t and probabilities p_t over segments (Fig. 5).
- :func:`plot_errors`: position error along the drive, t_rel and r_rel by segment length.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vsvio.report.canvas import figure, save_png


def plot_decisions(
    path: str | os.PathLike,
    decisions: np.ndarray,
    probs: np.ndarray,
    segments: Sequence[tuple[int, int]],
    labels: Sequence[str] | None = None,
    title: str = "",
) -> Path:
    """:func:`decisions_figure` as a PNG at ``path``."""
    return save_png(decisions_figure(decisions, probs, segments, labels, title), path)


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
    fig = figure(9.0, 1.0 + 1.9 * len(segments))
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
    return save_png(errors_figure(ground_truth, estimate, per_length, title), path)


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
    fig = figure(12.0, 3.4)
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
