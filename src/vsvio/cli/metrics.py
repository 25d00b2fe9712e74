"""``vsvio metrics``: score an estimated trajectory against ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Group
from rich.table import Table
from rich.text import Text

from vsvio.cli._app import app, console


@app.command()
def metrics(
    gt_poses: Path = typer.Argument(..., help="Ground-truth KITTI pose file."),
    est_poses: Path = typer.Argument(..., help="Estimated KITTI pose file, one pose a frame."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
) -> None:
    """KITTI t_rel / r_rel (devkit-exact), relative-pose RMSE and ATE of one trajectory."""
    from vsvio.errors import MetricError
    from vsvio.metrics import trajectory_metrics
    from vsvio.trajectory_io import read_kitti

    gt = read_kitti(gt_poses)
    est = read_kitti(est_poses)
    if len(gt) != len(est):
        raise MetricError(
            f"{est_poses}: {len(est)} poses, but {gt_poses} has {len(gt)}; "
            "the estimate needs one pose per ground-truth frame"
        )
    if len(gt) < 2:
        raise MetricError(f"{gt_poses}: needs at least two poses")
    result = trajectory_metrics(gt, est)
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    console.print(metrics_table(result, title=f"{est_poses.name} vs {gt_poses.name}"))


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
    ]
    if result["ate_rmse"] is None and result.get("ate_origin_rmse") is not None:
        lines.append(
            f"ATE alignment undetermined (collinear path); first poses aligned: "
            f"{_fmt(result['ate_origin_rmse'], 3)} m"
        )
    return Group(table, *(Text(line, no_wrap=True, overflow="ellipsis") for line in lines))
