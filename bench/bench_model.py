"""Model speed: streaming time per frame gap by selection, and the tiny training step.

For the tiny and the paper preset, on this machine's CPU:

* wall-clock ms per streaming step (``StreamingVIO.push_resized``, pre-resized frames) for
  ``full``, ``regular:5``, ``imu-only`` and ``learned:0.5``, and the speed-up over ``full``:
  the saving is real because a skipped gap never calls the visual encoder;
* ms per training step of the tiny model on a batch of 16 windows of 11 frames (forward,
  backward, Adam), with ``full`` and with ``learned`` (dense encoder, Gumbel).

Usage::

    .venv/bin/python bench/bench_model.py [--steps 60] [--paper-steps 20] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from vsvio.inference import StreamingVIO
from vsvio.model import build_model, flops_per_step

SELECTIONS = ("full", "regular:5", "imu-only", "learned:0.5")


def streaming_ms(model, selection: str, steps: int, seed: int = 0) -> tuple[float, float]:
    """Mean ms per pushed frame gap (skipped and visual gaps together) and the usage."""
    h, w = model.config.image_size
    rng = np.random.default_rng(seed)
    frames = torch.from_numpy(rng.integers(0, 256, (steps + 1, 3, h, w), dtype=np.uint8))
    imu = rng.normal(size=(steps, 11, 6)).astype(np.float32)
    vio = StreamingVIO(model, selection=selection, seed=seed)
    vio.push_resized(frames[0], None)
    start = time.perf_counter()
    for k in range(steps):
        vio.push_resized(frames[k + 1], imu[k])
    return 1e3 * (time.perf_counter() - start) / steps, vio.usage


def training_step_ms(selection: str, steps: int, batch: int = 16, frames: int = 11) -> float:
    """Median ms of one tiny-model training step (forward + backward + Adam)."""
    torch.manual_seed(0)
    model = build_model("tiny").train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    h, w = model.config.image_size
    images = torch.rand(batch, frames, 3, h, w) - 0.5
    imu = torch.randn(batch, 10 * (frames - 1) + 1, 6)
    target = torch.zeros(batch, frames - 1, 6)
    times = []
    for _ in range(steps + 2):  # the first two warm the allocator and oneDNN up
        start = time.perf_counter()
        out = model(images, imu, selection, temperature=1.0)
        loss = (out.poses - target).pow(2).mean() + 0.01 * out.decisions[:, 1:].mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times[2:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="streaming steps (tiny)")
    parser.add_argument("--paper-steps", type=int, default=20, help="streaming steps (paper)")
    parser.add_argument("--train-steps", type=int, default=8, help="timed training steps")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    console = Console()

    table = Table(title=f"streaming ms per frame gap (CPU, {args.threads} threads)")
    for col in ("preset", "selection", "usage", "ms/step", "speed-up vs full", "GFLOP/step"):
        table.add_column(col, justify="right")
    for preset, steps in (("tiny", args.steps), ("paper", args.paper_steps)):
        torch.manual_seed(0)
        model = build_model(preset).eval()
        streaming_ms(model, "full", 3)  # warm-up
        base = None
        for selection in SELECTIONS:
            ms, usage = streaming_ms(model, selection, steps)
            base = base or ms
            on = flops_per_step(model.config, True)
            off = flops_per_step(model.config, False)
            gflop = (usage * on["total"] + (1 - usage) * off["total"]) / 1e9
            table.add_row(preset, selection, f"{usage:.2f}", f"{ms:.2f}", f"{base / ms:.2f}x",
                          f"{gflop:.3f}")  # fmt: skip
        del model
    console.print(table)

    train = Table(title="tiny training step: batch 16 windows x 11 frames (forward+backward+Adam)")
    train.add_column("selection")
    train.add_column("ms/step", justify="right")
    for selection in ("full", "learned", "regular:5"):
        train.add_row(selection, f"{training_step_ms(selection, args.train_steps):.0f}")
    console.print(train)


if __name__ == "__main__":
    main()
