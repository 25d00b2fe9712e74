"""The figures of one streamed run (``vsvio run``) and of one scored pair (``vsvio metrics``).

The same drawings as an evaluation's (:mod:`vsvio.evaluate.figures`), for one trajectory:
its top view against the ground truth, the error by segment length, and, for a run, where
and when the visual encoder ran.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plane(dataset: str) -> tuple[str, str]:
    """World axes of a top view: EuRoC/TUM-VI worlds are z-up, KITTI camera poses y-down."""
    return ("x", "y") if dataset in ("euroc", "tumvi") else ("x", "z")


def plot_pair(
    out_dir: Path,
    name: str,
    gt: np.ndarray | None,
    est: np.ndarray,
    metrics: dict | None,
    dataset: str = "kitti",
    label: str = "estimate",
) -> dict[str, Path]:
    """``NAME_trajectory.png`` and, with metrics, ``NAME_errors.png`` in ``out_dir``.

    Args:
        gt: ``(N, 4, 4)`` ground truth or ``None``; est: ``(N, 4, 4)`` estimate.
        metrics: :func:`vsvio.metrics.trajectory_metrics` output, or ``None``.

    Returns:
        kind (``trajectory``, ``errors``; ``decision_plot``, ``usage_plot`` for a run) → path.
    """
    import vsvio.report.draw as draw
    import vsvio.report.draw_drive as draw_drive

    plane = _plane(dataset)
    if gt is not None:  # drawn from the ground truth's first pose (a run starts there)
        est = gt[0] @ np.linalg.inv(est[0]) @ est
    paths = {
        "trajectory": draw.plot_trajectories(
            out_dir / f"{name}_trajectory.png", {label: est}, gt, plane, f"{name}: top view"
        )
    }
    if metrics is not None and gt is not None:
        paths["errors"] = draw_drive.plot_errors(
            out_dir / f"{name}_errors.png", gt, est, metrics["per_length"], f"{name}: errors"
        )
    return paths


def plot_run(run, sequence, out_dir: Path, dataset: str = "kitti") -> dict[str, Path]:
    """:func:`plot_pair` of a :class:`~vsvio.evaluate.stream.SequenceRun`, plus its decision
    plot and usage heatmap (``NN_decisions.png``, ``NN_usage.png``)."""
    import vsvio.report.draw as draw
    import vsvio.report.draw_drive as draw_drive
    from vsvio.evaluate.figures import choose_segments, gap_angular_velocity

    name = run.sequence
    paths = plot_pair(out_dir, name, sequence.poses, run.poses, run.metrics, dataset,
                      label=run.selection)  # fmt: skip
    segments = choose_segments(gap_angular_velocity(sequence.imu))
    paths["decision_plot"] = draw_drive.plot_decisions(
        out_dir / f"{name}_decisions.png", run.decisions, run.probs,
        [s for s, _ in segments], [c for _, c in segments],
        title=f"{run.selection} on sequence {name}",
    )  # fmt: skip
    reference = sequence.poses if sequence.poses is not None else run.poses
    paths["usage_plot"] = draw.plot_usage_heatmap(
        out_dir / f"{name}_usage.png", reference, run.decisions, plane=_plane(dataset),
        title=f"{run.selection} on {name}: usage {run.usage:.1f} %",
    )  # fmt: skip
    return paths
