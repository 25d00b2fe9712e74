"""``vsvio data check`` (validate a dataset) and ``vsvio kitti-imu`` (IMU from KITTI raw)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.table import Table

from vsvio.cli._app import app, console, err_console, parse_list

data_app = typer.Typer(help="Inspect and validate datasets.", no_args_is_help=True)
app.add_typer(data_app, name="data")


@data_app.command("check")
def check(
    root: Path = typer.Argument(..., help="Dataset folder (KITTI layout, EuRoC or TUM-VI)."),
    dataset: str = typer.Option(
        "kitti", "--dataset", "-d", help="Dataset kind: kitti | euroc | tumvi."
    ),
    sequences: str | None = typer.Option(
        None, "--sequences", "-s", help="Comma-separated sequence names (default: all)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    quick: bool = typer.Option(
        False, "--quick", help="Skip decoding every image (only headers and counts)."
    ),
) -> None:
    """Validate a dataset: one row per sequence; bad data exits with code 2."""
    from vsvio.data.check import check_dataset, summary_totals

    result = check_dataset(dataset, root, parse_list(sequences), decode_images=not quick)
    if as_json:
        typer.echo(json.dumps({"sequences": result["sequences"]}, indent=2))
        return
    table = Table(title=f"{dataset} dataset at {root}")
    for column in ("sequence", "frames", "IMU samples", "duration (s)", "path (m)", "GT", "image"):
        table.add_column(column, justify="left" if column in ("sequence", "GT") else "right")
    for name, row in result["sequences"].items():
        size = row["image_size"]
        table.add_row(
            name,
            str(row["frames"]),
            str(row["imu_samples"]),
            "n/a (no times.txt)" if row["duration_s"] is None else f"{row['duration_s']:.1f}",
            "n/a" if row["path_length_m"] is None else f"{row['path_length_m']:.1f}",
            "yes" if row["has_gt"] else "no",
            "none" if size is None else f"{size[0]}×{size[1]}",
        )
    totals = summary_totals(result)
    table.caption = (
        f"{len(result['sequences'])} sequence(s), {totals['frames']} frames, "
        + ("duration n/a" if totals["duration_s"] is None else f"{totals['duration_s']:.1f} s")
        + ": ok"
    )
    console.print(table)


@app.command("kitti-imu")
def kitti_imu(
    raw_root: Path = typer.Option(..., "--raw-root", help="KITTI raw root (<date>/<drive>_*)."),
    out: Path = typer.Option(..., "--out", help="Output folder, usually ROOT/imus."),
    sequences: str | None = typer.Option(
        None, "--sequences", "-s", help="Comma-separated odometry sequences (default: all found)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the reports as JSON."),
) -> None:
    """Build aligned imus/NN.mat files from the unsynced KITTI raw OXTS stream."""
    from vsvio.data.kitti_raw import build_kitti_imu

    reports = build_kitti_imu(raw_root, out, parse_list(sequences))
    if as_json:
        typer.echo(json.dumps([r.to_dict() for r in reports], indent=2))
        return
    table = Table(title=f"IMU files written to {out}")
    for column in ("sequence", "drive", "frames", "IMU samples", "OXTS samples", "dropouts"):
        table.add_column(column, justify="left" if column in ("sequence", "drive") else "right")
    for r in reports:
        table.add_row(
            r.sequence,
            r.drive,
            str(r.frames),
            str(r.samples),
            str(r.oxts_samples),
            str(len(r.dropouts)),
        )
    console.print(table)
    for r in reports:
        for d in r.dropouts:
            err_console.print(
                f"sequence {r.sequence}: OXTS dropout at {d.start_s:.3f} s lasting "
                f"{d.duration_s:.3f} s ({d.missing_samples} samples missing, frame gaps "
                f"{d.frames[0]}…{d.frames[1]}), bridged linearly",
                highlight=False,
            )
