"""``vsvio bench --train``: the training step's speed (:mod:`vsvio.train.speed`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from vsvio.cli._app import console, err_console


def bench_train(preset: str, steps: int, batch: int | None, workers: int | None,
                data: Path | None, device: str, dtype: str, engine: str,
                calibration: str | None, threads: int | None, as_json: bool) -> None:  # fmt: skip
    """Check the streaming-only options are unset, run the bench, print it."""
    import torch

    from vsvio.engine.choice import choose_engine
    from vsvio.speed import check_args
    from vsvio.train.speed import TrainBenchError, check_train_args, run_train_bench

    if engine != "fast":  # bench's default; the others are streaming engines only
        raise TrainBenchError(f"--train --engine {engine}: training runs the torch model only")
    if calibration is not None:
        raise TrainBenchError("--train --calibration: int8 is an inference engine's")
    check_args(1, 0.0, torch.get_num_threads() if threads is None else threads, device)
    check_train_args(preset, steps, batch, workers, data)
    # the fast engine's dtypes are training's too: fp32, or bf16 (auto: where it is native)
    choice = choose_engine("fast", dtype, device)
    dtype, why = choice.dtype, choice.why or f"dtype {choice.dtype}"
    result = run_train_bench(
        preset=preset, steps=steps, data=data, batch=batch, workers=workers,
        threads=threads, device=device, dtype=dtype,
    )  # fmt: skip
    err_console.print(why, highlight=False, soft_wrap=True)
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    console.print(train_table(result))
    before, after = result["loadavg"]
    err_console.print(
        f"{result['machine']} · load average before/after: {before} / {after}", highlight=False
    )


def train_table(result: dict):
    """One row a stage as a rich table."""
    from rich.table import Table

    r = result
    title = (f"training {r['preset']} {r['image_size'][0]}x{r['image_size'][1]} · batch "
             f"{r['batch_size']} · {r['workers']} worker(s) · {r['dtype']} · {r['device']} · "
             f"{r['threads']} thread(s)")  # fmt: skip
    table = Table(title=title)
    columns = ("stage", "windows/s", "data", "forward", "backward", "optimizer",
               "GFLOP/window", "GFLOP/s", "matmul GFLOP/s", "share", "CPU share")  # fmt: skip
    for col in columns:
        table.add_column(col, justify="right")
    for name, s in r["stages"].items():
        p = s["parts"]
        table.add_row(
            name, f"{s['windows_per_s']:.1f}",
            *(f"{100 * p[k]:.0f} %" for k in ("data", "forward", "backward", "optimizer")),
            f"{s['gflops_per_window']:.2f}", f"{s['gflops_per_s']:.1f}",
            f"{s['matmul_gflops_per_s']:.0f}", f"{100 * s['share_of_matmul']:.0f} %",
            "n/a" if (c := s["share_of_matmul_cpu"]) is None else f"{100 * c:.0f} %",
        )  # fmt: skip
    return table
