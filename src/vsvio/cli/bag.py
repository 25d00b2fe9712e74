"""``vsvio import-bag``, ``vsvio import-asl`` (recordings → KITTI layout), ``export-bag`` and
``export-asl`` (a sequence → a recording)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from vsvio.cli._app import app, console, err_console

_FRAME_RATE = "Subsample the camera to this rate (Hz), e.g. 10 for 20 Hz EuRoC."
_START = "Start this many seconds after the first frame."
_DURATION = "Keep this many seconds."
_IMU_FRAME = "imu: keep the IMU's axes; vehicle: rotate into KITTI's x-forward/y-left/z-up."


def _print_report(report, as_json: bool) -> None:
    """One summary line; the gaps themselves are logged as warnings when they are found."""
    if as_json:
        typer.echo(json.dumps(report.to_dict(), indent=2))
        return
    for note in report.notes:
        err_console.print(f"note: {note}", highlight=False)
    missing = sum(g["missing"] for g in report.dropped_frames)
    problems = (
        f"{missing} dropped frame(s), {len(report.imu_gaps)} IMU gap(s) bridged, "
        f"{len(report.clock_jumps)} clock jump(s)"
    )
    gt = "with ground truth" if report.has_gt else "no ground truth"
    console.print(
        f"sequence {report.sequence}: {report.frames} of {report.frames_in_source} frames, "
        f"{report.duration_s:.2f} s at {1.0 / report.frame_period_s:.3g} Hz; IMU at "
        f"{1.0 / report.imu_period_s:.4g} Hz resampled onto the frame grid, in the "
        f"{report.imu_frame} frame; {gt}; {problems} → {report.out}",
        highlight=False,
    )


@app.command("import-bag")
def import_bag_cmd(
    bag: Path = typer.Argument(..., help="ROS 1 .bag, ROS 2 bag folder, or .db3/.mcap file."),
    out: Path = typer.Option(..., "--out", help="Dataset root to write (KITTI layout)."),
    image_topic: str = typer.Option(..., "--image-topic", help="sensor_msgs/Image topic."),
    imu_topic: str = typer.Option(..., "--imu-topic", help="sensor_msgs/Imu topic."),
    gt_topic: str | None = typer.Option(
        None, "--gt-topic", help="PoseStamped, TransformStamped or Odometry topic."
    ),
    sequence_id: str = typer.Option("00", "--sequence-id", help="Sequence name to write."),
    frame_rate: float | None = typer.Option(None, "--frame-rate", help=_FRAME_RATE),
    start: float | None = typer.Option(None, "--start", help=_START),
    duration: float | None = typer.Option(None, "--duration", help=_DURATION),
    calib: Path | None = typer.Option(
        None, "--calib", help="Kalibr camchain-imucam.yaml or ASL sensor.yaml (T_cam_imu)."
    ),
    gt_frame: str = typer.Option(
        "imu", "--gt-frame", help="Whose pose the ground truth is: imu or camera."
    ),
    imu_frame: str = typer.Option("imu", "--imu-frame", help=_IMU_FRAME),
    stamps: str = typer.Option(
        "header", "--stamps", help="header: sensor stamps; receive: the bag's own times."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing sequence."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Import a ROS bag (camera, IMU, optional ground truth) as one KITTI-layout sequence."""
    from vsvio.data.importer import import_bag

    report = import_bag(
        bag, out, image_topic, imu_topic, gt_topic, sequence_id=sequence_id,
        frame_rate=frame_rate, start=start, duration=duration, calib=calib, gt_frame=gt_frame,
        imu_frame=imu_frame, stamps=stamps, force=force,
    )  # fmt: skip
    _print_report(report, as_json)


@app.command("import-asl")
def import_asl_cmd(
    folder: Path = typer.Argument(..., help="A EuRoC or TUM-VI sequence folder (holding mav0)."),
    out: Path = typer.Option(..., "--out", help="Dataset root to write (KITTI layout)."),
    dataset: str = typer.Option("euroc", "--dataset", "-d", help="euroc or tumvi."),
    sequence_id: str = typer.Option("00", "--sequence-id", help="Sequence name to write."),
    frame_rate: float | None = typer.Option(None, "--frame-rate", help=_FRAME_RATE),
    start: float | None = typer.Option(None, "--start", help=_START),
    duration: float | None = typer.Option(None, "--duration", help=_DURATION),
    imu_frame: str = typer.Option("imu", "--imu-frame", help=_IMU_FRAME),
    force: bool = typer.Option(False, "--force", help="Replace an existing sequence."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
) -> None:
    """Import a EuRoC / TUM-VI folder as one KITTI-layout sequence (as import-bag would)."""
    from vsvio.data.importer import import_asl

    report = import_asl(
        folder, out, dataset, sequence_id=sequence_id, frame_rate=frame_rate, start=start,
        duration=duration, imu_frame=imu_frame, force=force,
    )  # fmt: skip
    _print_report(report, as_json)


@app.command("export-bag")
def export_bag_cmd(
    data: Path = typer.Option(..., "--data", help="Dataset root."),
    sequence: str = typer.Option(..., "--sequence", help="Sequence name, e.g. 00."),
    out: Path = typer.Option(..., "--out", help="A .bag file (ROS 1) or a folder (ROS 2)."),
    dataset: str = typer.Option("kitti", "--dataset", "-d", help="kitti, euroc or tumvi."),
    storage: str | None = typer.Option(
        None, "--storage", help="ros1, sqlite3 or mcap (default: ros1 for .bag, else mcap)."
    ),
    encoding: str = typer.Option("rgb8", "--encoding", help="rgb8, bgr8 or mono8."),
    force: bool = typer.Option(False, "--force", help="Replace an existing bag."),
) -> None:
    """Write a sequence as a ROS bag: /camera/image_raw, /imu/data, /ground_truth/pose."""
    from vsvio.data.bag_export import BagTopics, export_bag
    from vsvio.data.registry import build_dataset

    seq = build_dataset(dataset, data, [sequence])[sequence]
    path = export_bag(seq, out, storage=storage, encoding=encoding, force=force)
    topics = BagTopics()
    gt = f", {topics.gt} (camera poses)" if seq.has_gt else ""
    console.print(
        f"wrote {path}: {len(seq)} frames on {topics.image}, {len(seq.imu)} IMU samples on "
        f"{topics.imu}{gt}",
        highlight=False,
    )


@app.command("export-asl")
def export_asl_cmd(
    data: Path = typer.Option(..., "--data", help="Dataset root."),
    sequence: str = typer.Option(..., "--sequence", help="Sequence name, e.g. 00."),
    out: Path = typer.Option(
        ..., "--out", help="The EuRoC sequence folder to write (mav0 inside)."
    ),
    dataset: str = typer.Option("kitti", "--dataset", "-d", help="kitti, euroc or tumvi."),
    force: bool = typer.Option(False, "--force", help="Replace an existing folder."),
) -> None:
    """Write a sequence as a EuRoC (ASL) folder: cam0, imu0 and the ground truth."""
    from vsvio.data.asl_export import export_asl
    from vsvio.data.registry import build_dataset

    seq = build_dataset(dataset, data, [sequence])[sequence]
    path = export_asl(seq, out, overwrite=force)
    gt = " and the ground truth" if seq.has_gt else ""
    console.print(
        f"wrote {path}: {len(seq)} frames in mav0/cam0, {len(seq.imu)} IMU samples in "
        f"mav0/imu0{gt}",
        highlight=False,
    )
