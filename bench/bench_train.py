"""Training throughput: tiny-preset windows/s end to end, and a paper-preset step time.

1. **tiny, end to end.** Simulates two short sequences (or uses ``--data ROOT``), then runs
   :func:`vsvio.train.train` with the tiny preset (frame cache on, no validation) for
   ``--epochs`` warm-up and as many joint epochs. Reported: the trainer's own windows/s per
   stage, first epoch excluded (it pays one-off kernel set-up), i.e. what ``vsvio train``
   logs in its epoch summaries.
2. **paper, one step.** The paper model (256×512, FlowNet-S width 1, LSTM 1024) on random
   input of ``--paper-batch`` windows of 11 frames: forward + loss + backward + Adam step,
   under the warm-up selection (``random:0.5``) and the joint one (``learned``, encoder on
   every pair for the straight-through gradient). Median of ``--repeats`` steps after one
   warm-up step. The paper's batch is 16; the default here is smaller so that the run fits
   beside other work on a small machine; per-window time scales about linearly.

On a CUDA machine ``--device cuda`` measures the paper step there (``--amp bf16`` for
mixed precision), e.g.::

    python bench/bench_train.py --skip-tiny --device cuda --paper-batch 16 --amp bf16

Usage::

    .venv/bin/python bench/bench_train.py [--epochs 3] [--paper-batch 2] [--repeats 3]
        [--threads N]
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

from vsvio.config import load_config
from vsvio.model import build_model
from vsvio.train import train, vio_loss


def bench_tiny(root: Path | None, epochs: int, work: Path) -> list[tuple[str, float, int]]:
    """``[(stage, windows/s, windows)]`` of a tiny-preset run (first epoch excluded)."""
    if root is None:
        from vsvio.sim import simulate

        root = work / "sim"
        simulate(root, names=["00", "01"], frames=120, seed=0)  # at the tiny preset's size
    cfg = load_config(
        "tiny",
        [
            f"data.root={root}",
            "data.train_sequences=['00','01']",
            "data.val_sequences=[]",
            f"data.cache_dir={work / 'cache'}",
            f"train.stages.warmup.epochs={epochs}",
            f"train.stages.joint.epochs={epochs}",
            "train.stages.finetune.epochs=0",
        ],
    )
    result = train(cfg, work / "run")
    rows = []
    for stage in ("warmup", "joint"):
        epochs_of = [h for h in result.state.history if h["stage"] == stage]
        kept = epochs_of[1:] if stage == "warmup" and len(epochs_of) > 1 else epochs_of
        windows = sum(h["windows"] for h in kept)
        seconds = sum(h["seconds"] for h in kept)
        rows.append((stage, windows / seconds, windows))
    return rows


def bench_paper(batch: int, repeats: int, device: str, amp: str) -> list[tuple[str, float]]:
    """``[(selection, median seconds per step)]`` of the paper model."""
    model = build_model("paper", device=device).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=5e-4, betas=(0.9, 0.999))
    h, w = model.config.image_size
    images = torch.randn(batch, 11, 3, h, w, device=device) * 0.2
    imu = torch.randn(batch, 101, 6, device=device)
    target = torch.randn(batch, 10, 6, device=device) * 0.1
    dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(amp)
    rows = []
    for selection in ("random:0.5", "learned"):
        times = []
        for i in range(repeats + 1):
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            start = time.perf_counter()
            with torch.autocast(torch.device(device).type, dtype=dtype, enabled=dtype is not None):
                out = model(images, imu, selection=selection, temperature=5.0)
            parts = vio_loss(out.poses, target, out.decisions)
            optimizer.zero_grad(set_to_none=True)
            parts.total.backward()
            optimizer.step()
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            if i:  # the first step pays allocation and kernel selection
                times.append(time.perf_counter() - start)
        rows.append((selection, statistics.median(times)))
    return rows


def main(
    data: Path | None = typer.Option(None, help="KITTI-layout root (00, 01); simulated if absent."),
    epochs: int = typer.Option(3, help="Tiny epochs per stage."),
    paper_batch: int = typer.Option(2, help="Windows per paper-preset step."),
    repeats: int = typer.Option(3, help="Timed paper steps (after one warm-up step)."),
    device: str = typer.Option("cpu", help="Device of the paper step."),
    amp: str = typer.Option("off", help="Mixed precision of the paper step: off, bf16, fp16."),
    threads: int | None = typer.Option(None, help="torch CPU threads."),
    skip_tiny: bool = typer.Option(False, help="Skip the tiny end-to-end run."),
    skip_paper: bool = typer.Option(False, help="Skip the paper-preset step."),
) -> None:
    """Training throughput: tiny-preset windows/s end to end, and a paper-preset step time."""
    if amp not in ("off", "bf16", "fp16"):
        raise typer.BadParameter(f"--amp {amp}: choose off, bf16 or fp16")
    if threads is not None:
        torch.set_num_threads(threads)
    console = Console()
    console.print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    if not skip_tiny:
        with tempfile.TemporaryDirectory() as tmp:
            rows = bench_tiny(data, epochs, Path(tmp))
        table = Table(title="tiny preset, vsvio train on CPU (frame cache, batch 8)")
        for column in ("stage", "windows/s", "windows timed"):
            table.add_column(column, justify="right")
        for stage, rate, windows in rows:
            table.add_row(stage, f"{rate:.1f}", str(windows))
        console.print(table)
    if not skip_paper:
        rows = bench_paper(paper_batch, repeats, device, amp)
        table = Table(
            title=f"paper preset, one training step ({device}, amp {amp}, "
            f"batch {paper_batch} × 11 frames at 256×512)"
        )
        for column in ("selection", "s/step", "s/window", "windows/s"):
            table.add_column(column, justify="right")
        for selection, seconds in rows:
            table.add_row(
                selection,
                f"{seconds:.2f}",
                f"{seconds / paper_batch:.2f}",
                f"{paper_batch / seconds:.2f}",
            )
        console.print(table)


if __name__ == "__main__":
    typer.run(main)
