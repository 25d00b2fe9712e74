"""Training speed levers: ``vsvio bench --train`` under config overrides, rounds interleaved.

A thin wrapper of :func:`vsvio.train.speed.run_train_bench` (what ``vsvio bench --train``
runs). Each ``--lever`` is a comma-separated list of ``key=value`` overrides; the baseline
(no override) and every lever run in turn, ``--rounds`` times, so that they share the load
of a busy machine; the table gives the median over rounds of windows/s and of the share
of the same-run matmul, per stage.

Usage::

    .venv/bin/python bench/bench_train.py --preset tiny --steps 20 --rounds 3 \\
        --lever train.channels_last=true --lever train.threads=1 \\
        --lever train.channels_last=true,train.threads=1
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from vsvio.train.speed import run_train_bench


def main(
    preset: str = typer.Option("tiny", help="tiny or paper."),
    steps: int = typer.Option(20, help="Timed steps per stage and run."),
    rounds: int = typer.Option(3, help="Runs of each lever, interleaved."),
    batch: int | None = typer.Option(None, help="Windows a step (the preset's)."),
    data: Path | None = typer.Option(None, help="KITTI-layout root (00, 01); simulated if absent."),
    lever: list[str] = typer.Option([], help="Comma-separated key=value overrides."),
    out: Path | None = typer.Option(None, help="Write every run's JSON here."),
    threads: int | None = typer.Option(None, help="train.threads of every run."),
) -> None:
    """Time the baseline and each lever in interleaved rounds; print the medians."""
    levers = {"baseline": []} | {text: text.split(",") for text in lever}
    runs: dict[str, list[dict]] = {name: [] for name in levers}
    for _ in range(rounds):
        for name, overrides in levers.items():
            runs[name].append(
                run_train_bench(
                    preset, steps, data=data, batch=batch, threads=threads, overrides=overrides
                )
            )
    console = Console(width=200)
    first = runs["baseline"][0]
    table = Table(title=f"training {preset}, batch {first['batch_size']}, {first['machine']}, "
                        f"median of {rounds} interleaved rounds of {steps} steps")  # fmt: skip
    for col in ("lever", "stage", "windows/s", "win/CPU-s", "fwd", "bwd", "opt", "data", "GFLOP/s",
                "matmul", "share", "GFLOP/CPU-s", "matmul/CPU-s", "CPU share"):  # fmt: skip
        table.add_column(col, justify="right")
    for name, results in runs.items():
        for stage in ("warmup", "joint"):
            rows = [r["stages"][stage] for r in results]

            def med(key: str, rows=rows) -> float:
                return statistics.median(r[key] for r in rows)

            def part(key: str, rows=rows) -> str:
                return f"{100 * statistics.median(r['parts'][key] for r in rows):.0f}%"

            table.add_row(
                name, stage, f"{med('windows_per_s'):.1f}", f"{med('windows_per_cpu_s'):.1f}",
                part("forward"), part("backward"),
                part("optimizer"), part("data"), f"{med('gflops_per_s'):.1f}",
                f"{med('matmul_gflops_per_s'):.0f}", f"{100 * med('share_of_matmul'):.0f}%",
                f"{med('gflops_per_cpu_s'):.1f}", f"{med('matmul_gflops_per_cpu_s'):.0f}",
                f"{100 * med('share_of_matmul_cpu'):.0f}%",
            )  # fmt: skip
    console.print(table)
    if out is not None:
        out.write_text(json.dumps(runs, indent=1))


if __name__ == "__main__":
    typer.run(main)
