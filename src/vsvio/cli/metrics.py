"""``vsvio metrics``: score an estimated trajectory against ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer
from rich.console import Group
from rich.table import Table
from rich.text import Text

from vsvio.cli._app import app, console, err_console


@app.command()
def metrics(
    gt_poses: Path = typer.Argument(..., help="Ground-truth pose file (KITTI or TUM)."),
    est_poses: Path = typer.Argument(..., help="Estimated pose file (KITTI or TUM)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    plots: Path | None = typer.Option(
        None, "--plots", help="Also draw the top view and the error by segment length here."
    ),
    max_diff: float = typer.Option(
        0.01, "--max-diff", help="Two TUM files: the largest time difference of a pair (s)."
    ),
) -> None:
    """KITTI t_rel / r_rel (devkit-exact), relative-pose RMSE and ATE of one trajectory.

    Each file is KITTI (12 numbers a line) or TUM (t x y z qx qy qz qw), told apart by its
    columns. Two TUM files are paired by time, as evo does; otherwise the estimate needs one
    pose per ground-truth pose.
    """
    from vsvio.metrics import trajectory_metrics

    gt, est = read_pair(gt_poses, est_poses, max_diff)
    result = trajectory_metrics(gt, est)
    if plots is not None:
        from vsvio.atomic import unwritable_reason
        from vsvio.errors import MetricError
        from vsvio.evaluate.run_figures import plot_pair

        problem = unwritable_reason(plots)
        if problem:
            raise MetricError(f"--plots {plots}: cannot write the plots here: {problem}")
        paths = plot_pair(plots, est_poses.stem, gt, est, result)
    if as_json:
        typer.echo(json.dumps(result, indent=2))
    else:
        console.print(metrics_table(result, title=f"{est_poses.name} vs {gt_poses.name}"))
    if plots is not None:
        for path in paths.values():
            err_console.print(f"wrote {path}", highlight=False)


def read_pair(gt_path: Path, est_path: Path, max_diff: float = 0.01):
    """The ground truth and the estimate, pose for pose: ``(gt (N, 4, 4), est (N, 4, 4))``.

    Two TUM files are associated by nearest timestamps within ``max_diff`` seconds
    (evo's ``associate_trajectories``); any other pair must have one pose per frame.

    Raises:
        MetricError: different lengths, too few poses, or no pairs in time.
    """
    from vsvio.errors import MetricError
    from vsvio.trajectory_io import read_trajectory

    gt, gt_t, _ = read_trajectory(gt_path)
    est, est_t, _ = read_trajectory(est_path)
    if gt_t is not None and est_t is not None:
        gt, est = _associate(gt, gt_t, est, est_t, max_diff, est_path)
    elif len(gt) != len(est):
        raise MetricError(
            f"{est_path}: {len(est)} poses, but {gt_path} has {len(gt)}; "
            "the estimate needs one pose per ground-truth frame"
        )
    if len(gt) < 2:
        raise MetricError(f"{gt_path}: needs at least two poses")
    return gt, est


def _associate(gt, gt_t, est, est_t, max_diff: float, est_path: Path):
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    from vsvio.errors import MetricError

    try:
        a, b = sync.associate_trajectories(
            PoseTrajectory3D(poses_se3=list(gt), timestamps=gt_t),
            PoseTrajectory3D(poses_se3=list(est), timestamps=est_t),
            max_diff=max_diff,
        )
    except sync.SyncException as exc:
        raise MetricError(
            f"{est_path}: no pose pairs in time with the ground truth ({exc})"
        ) from None
    return np.asarray(a.poses_se3), np.asarray(b.poses_se3)


def _fmt(value: float | None, digits: int = 4) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def metrics_table(result: dict, title: str = "") -> Group:
    """A rich table of :func:`vsvio.metrics.trajectory_metrics` output, then its RMSE and
    ATE lines.

    The RMSE and ATE figures are lines of their own, not the table's caption: a caption
    wraps at the table's width and split "8.672 m" across two lines.
    """
    table = Table(title=title)
    table.add_column("segment length")
    table.add_column("t_rel (%)", justify="right")
    table.add_column("r_rel (deg/100m)", justify="right")
    table.add_column("segments", justify="right")
    for length, row in result["per_length"].items():
        table.add_row(f"{length} m", _fmt(row["t_rel"]), _fmt(row["r_rel"]), str(row["segments"]))
    table.add_section()
    table.add_row(
        "all", _fmt(result["t_rel"]), _fmt(result["r_rel"]), str(result["segments"]), style="bold"
    )
    lines = [
        f"relative-pose RMSE: {_fmt(result['t_rmse'])} m, {_fmt(result['r_rmse'])} deg",
        f"ATE (SE3): {_fmt(result['ate_rmse'], 3)} m · ATE (Sim3): "
        f"{_fmt(result['ate_sim3_rmse'], 3)} m",
        f"scale (Sim3, >1: estimate short): {_fmt(result.get('scale'), 3)} · path ratio "
        f"(estimated / true): {_fmt(result.get('path_ratio'), 3)}",
    ]
    if result["ate_rmse"] is None and result.get("ate_origin_rmse") is not None:
        lines.append(
            f"ATE alignment undetermined (collinear path); first poses aligned: "
            f"{_fmt(result['ate_origin_rmse'], 3)} m"
        )
    return Group(table, *(Text(line, no_wrap=True, overflow="ellipsis") for line in lines))
