"""Flow-pretraining throughput: pairs/s of ``vsvio pretrain-flow`` at the tiny preset.

Simulates a small root with flow (or uses ``--data ROOT``, which must have ``flow_2``), then
runs :func:`vsvio.flow.pretrain_flow` with the tiny preset for ``--epochs`` epochs without
validation. Reported: the trainer's own pairs/s per epoch, first epoch excluded (it pays
one-off set-up), with the frame cache off and on, and the loader alone (decoding, resizing,
augmenting; no network) for comparison.

Usage::

    .venv/bin/python bench/bench_flow.py [--data ROOT] [--epochs 3] [--threads 1]
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import torch
import typer
from rich.console import Console
from rich.table import Table

from vsvio.flow import load_flow_config, pretrain_flow
from vsvio.flow.sets import build_pair_sets


def run(root: Path, work: Path, epochs: int, cache: bool, threads: int) -> tuple[float, int]:
    """(median pairs/s after the first epoch, pairs per epoch) of one pretraining run."""
    items = [f"data.root={root}", f"train.epochs={epochs}", f"train.threads={threads}"]
    if cache:
        items.append(f"data.cache_dir={work / 'cache'}")
    out = work / f"run-{'cache' if cache else 'plain'}"
    result = pretrain_flow(load_flow_config("tiny", items), out)
    rates = [h["pairs_per_s"] for h in result.state.history[1:]] or [
        result.state.history[0]["pairs_per_s"]
    ]
    return statistics.median(rates), int(result.state.history[0]["pairs"])


def loader_rate(root: Path) -> float:
    """Pairs/s of the training pairs alone (augmented, one process)."""
    train_set, _ = build_pair_sets(load_flow_config("tiny", [f"data.root={root}"]))
    started = time.perf_counter()
    for i in range(len(train_set)):
        train_set[i]
    return len(train_set) / (time.perf_counter() - started)


def main(
    data: Path | None = typer.Option(None, help="Root with flow_2; simulated when absent."),
    epochs: int = typer.Option(3, help="Pretraining epochs to time."),
    threads: int = typer.Option(1, help="torch CPU threads."),
) -> None:
    """pretrain-flow pairs/s: the loader alone, with PNG decode, and with the frame cache."""
    torch.set_num_threads(threads)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        root = data
        if root is None:
            from vsvio.sim import simulate

            root = work / "sim"
            simulate(root, names=["00", "01"], frames=121, flow=True)  # the tiny preset's size
        table = Table(title=f"vsvio pretrain-flow, tiny preset, {threads} thread(s)")
        for column in ("what", "pairs/s", "pairs per epoch"):
            table.add_column(column)
        table.add_row("loader only (decode, resize, augment)", f"{loader_rate(root):.1f}", "")
        for cache in (False, True):
            rate, pairs = run(root, work, epochs, cache, threads)
            label = "train, frame cache" if cache else "train, PNG decode"
            table.add_row(label, f"{rate:.1f}", str(pairs))
        Console().print(table)


if __name__ == "__main__":
    typer.run(main)
