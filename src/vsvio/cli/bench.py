"""``vsvio bench`` (streaming speed) and ``vsvio export`` (ONNX graphs)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from vsvio.cli._app import CALIBRATION_HELP, DTYPE_HELP, ENGINE_HELP, app, console, err_console


@app.command()
def bench(
    preset: str = typer.Option(
        "paper", "--preset", help="paper, tiny, a checkpoint or a shipped model."
    ),
    frames: int = typer.Option(300, "--frames", help="Timed frames per decision pattern."),
    usage: float = typer.Option(0.2, "--usage", help="Share of frames using vision, 0 … 1."),
    device: str = typer.Option("cpu", "--device", help="cpu or cuda."),
    engine: str = typer.Option("fast", "--engine", help=ENGINE_HELP),
    dtype: str = typer.Option("auto", "--dtype", help=DTYPE_HELP),
    calibration: str = typer.Option(None, "--calibration", help=CALIBRATION_HELP),
    threads: int = typer.Option(None, "--threads", help="Intra-op threads (default: all)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object on stdout."),
    train: bool = typer.Option(
        False, "--train", help="Time training steps (warm-up and joint) instead of streaming."
    ),
    steps: int = typer.Option(20, "--steps", help="--train: timed steps per stage."),
    batch: int = typer.Option(None, "--batch", help="--train: windows a step (the preset's)."),
    workers: int = typer.Option(None, "--workers", help="--train: loader workers (preset's)."),
    data: Path = typer.Option(None, "--data", help="--train: KITTI-layout root (00, 01)."),
) -> None:
    """Time the streaming step: fps at full, adaptive and imu-only vision, encoder vs rest.

    Also the speed-up against its bound (u·enc + rest) and the encoder's GFLOP/s against
    a matmul timed in the same run (and onnxruntime's int8 matmul with --engine onnx). With
    --train: training windows/s, the share of data, forward, backward and optimizer, and
    GFLOP/s against the same-run matmul."""
    import torch

    if train:
        from vsvio.cli.bench_train import bench_train

        return bench_train(preset, steps, batch, workers, data, device, dtype, engine,
                           calibration, threads, as_json)  # fmt: skip

    from vsvio.engine.choice import choose_engine
    from vsvio.speed import check_args, run_bench

    check_args(frames, usage, torch.get_num_threads() if threads is None else threads, device)
    choose_engine(engine, dtype, device, calibration)  # refused before the model loads
    result = run_bench(
        preset=preset, frames=frames, usage=usage, device=device, dtype=dtype, engine=engine,
        threads=threads, calibration=calibration,
    )  # fmt: skip
    if result["dtype_why"]:  # said with the results, as a bad --preset is said alone
        err_console.print(result["dtype_why"], highlight=False, soft_wrap=True)
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    console.print(bench_table(result))
    r = result
    share = r["encoder_gflops_per_s"] / r["matmul_gflops_per_s"]
    mm = "bf16" if r["dtype"] == "bf16" else "fp32"
    int8 = ""
    if r["int8_matmul_gops_per_s"]:
        int8 = (f", {100 * r['encoder_gflops_per_s'] / r['int8_matmul_gops_per_s']:.0f} % of "
                f"an int8 one ({r['int8_matmul_gops_per_s']:.0f} GOP/s)")  # fmt: skip
    console.print(
        f"encoder {r['encoder_ms']:.2f} ms = {r['encoder_gflops_per_s']:.0f} GFLOP/s, "
        f"{100 * share:.0f} % of a {mm} matmul ({r['matmul_gflops_per_s']:.0f} GFLOP/s)"
        f"{int8} · rest {r['rest_ms']:.2f} ms\n"
        f"speed-up at usage {r['usage']:.2f}: {r['speedup']:.2f}x of a bound "
        f"{r['bound']:.2f}x → efficiency {r['efficiency']:.2f}",
        highlight=False,
    )
    err_console.print(f"{r['machine']} · load average before/after: {r['loadavg'][0]} / "
                      f"{r['loadavg'][1]}", highlight=False)  # fmt: skip


def bench_table(result: dict):
    """The three patterns as a rich table."""
    from rich.table import Table

    r = result
    title = (f"{r['preset']} {r['image_size'][0]}x{r['image_size'][1]} · {r['engine']} "
             f"{r['dtype']} · {r['device']} · {r['threads']} thread(s)")  # fmt: skip
    table = Table(title=title)
    for col in ("pattern", "usage", "ms/frame", "median", "p90", "fps", "speed-up"):
        table.add_column(col, justify="right")
    usages = {"full": 1.0, "adaptive": r["usage"], "imu_only": 0.0}
    for name, u in usages.items():
        table.add_row(
            name.replace("_", "-"), f"{u:.2f}", f"{r[f'{name}_ms']:.2f}",
            f"{r[f'{name}_median_ms']:.2f}", f"{r[f'{name}_p90_ms']:.2f}",
            f"{r[f'{name}_fps']:.1f}", f"{r['full_ms'] / r[f'{name}_ms']:.2f}x",
        )  # fmt: skip
    return table


@app.command()
def export(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Checkpoint (.pt) or shipped model."),
    out: Path = typer.Option(..., "--out", help="Folder to write (must not exist)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing folder."),
    int8: bool = typer.Option(
        False, "--int8", help="Also write visual_encoder_int8.onnx, quantised on --calibration."
    ),
    calibration: str = typer.Option(
        None, "--calibration", help="With --int8: ROOT[:SEQ,SEQ], frames that set the ranges."
    ),
) -> None:
    """Export ONNX graphs for onnxruntime: visual_encoder, step and policy.

    The encoder is its own graph so that a runtime can skip it; vsvio_onnx.json holds the
    model config and the graphs' input and output names (and, with --int8, what was
    quantised on which frames)."""
    from vsvio.export import ExportError, export_onnx, require_onnx
    from vsvio.model.checkpoint import load_checkpoint

    require_onnx()  # before loading a large checkpoint
    if int8 != (calibration is not None):
        raise ExportError("--int8 and --calibration ROOT[:SEQS] go together")
    if calibration is not None:
        from vsvio.export_int8 import parse_calibration

        parse_calibration(calibration)  # a bad folder fails before the export
    if out.exists() and not force:  # export_onnx says it again, but only after seconds
        raise ExportError(f"{out} exists; choose a new folder or pass --force")
    model, ckpt = load_checkpoint(checkpoint)
    quantised = None
    if int8:
        from vsvio.export_int8 import int8_encoder

        quantised = int8_encoder(model, calibration)
        q = quantised[1]
        err_console.print(
            f"int8 encoder ({q['format']}): {sum(q['quantised_ops'].values())} int8 nodes, "
            f"calibrated on {q['calibration']['pairs']} pairs of "
            f"{','.join(q['calibration']['sequences'])} at {q['calibration']['root']}",
            highlight=False, soft_wrap=True,
        )  # fmt: skip
    paths = export_onnx(model, out, overwrite=force, int8=quantised, meta=ckpt.get("meta"),
                        source=str(checkpoint))  # fmt: skip
    for path in paths.values():
        err_console.print(f"wrote {path}", highlight=False)
