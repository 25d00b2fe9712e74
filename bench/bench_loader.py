"""Training-loader throughput: windows/s with and without the frame cache.

Writes a KITTI-layout sequence of KITTI-sized PNGs (376×1241 by default) to a temporary
folder, then measures for the tiny (64×208) and paper (256×512) model input sizes:

* the cache build (decode + resize of every frame, once),
* windows/s from a ``DataLoader`` over ``WindowDataset`` with the cache,
* windows/s without the cache (every window decodes its 11 PNGs),
* optionally (``--model-step``) windows/s that one training step of the tiny model consumes
  (forward + backward + Adam step on random input, all torch threads).

Usage::

    .venv/bin/python bench/bench_loader.py [--frames 120] [--batch 16] [--workers 0 --workers 2]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import typer
from PIL import Image
from rich.console import Console
from rich.table import Table

from vsvio.data.imu_io import write_imu_mat
from vsvio.data.kitti import KITTIOdometry
from vsvio.data.windows import WindowDataset
from vsvio.geometry import make_pose
from vsvio.model.config import preset_config
from vsvio.trajectory_io import write_kitti

SIZES = {name: preset_config(name).image_size for name in ("tiny", "paper")}


def write_source(root: Path, frames: int, size: tuple[int, int], seed: int = 0) -> None:
    """A straight drive with textured (PNG-compressible, camera-like) frames."""
    rng = np.random.default_rng(seed)
    h, w = size
    coarse = rng.integers(0, 256, (h // 8 + 2, w // 8 + 2 + frames, 3)).astype(np.float32)
    big = np.kron(coarse, np.ones((8, 8, 1), np.float32))
    image_dir = root / "sequences/00/image_2"
    image_dir.mkdir(parents=True)
    for i in range(frames):
        crop = big[:h, 8 * i % 8 + i : i + w]
        noisy = crop + rng.normal(0, 6, crop.shape)
        Image.fromarray(np.clip(noisy, 0, 255).astype(np.uint8)).save(image_dir / f"{i:06d}.png")
    poses = make_pose(np.tile(np.eye(3), (frames, 1, 1)), np.outer(np.arange(frames), [0, 0, 1.0]))
    write_kitti(root / "poses/00.txt", poses)
    imu = np.zeros((10 * (frames - 1) + 1, 6))
    imu[:, 2] = 9.81
    write_imu_mat(root / "imus/00.mat", imu)


def windows_per_second(ds: WindowDataset, batch: int, workers: int, limit: int) -> float:
    loader = torch.utils.data.DataLoader(
        ds,
        batch_size=batch,
        shuffle=True,
        num_workers=workers,
        drop_last=True,
        generator=torch.Generator().manual_seed(0),
        persistent_workers=False,
    )
    it = iter(loader)
    next(it)  # worker start-up and first-touch costs are not throughput
    count, start = 0, time.perf_counter()
    for b in it:
        count += b["images"].shape[0]
        if count >= limit:
            break
    return count / (time.perf_counter() - start)


def model_step_rate(batch: int) -> float:
    """Windows/s consumed by forward + backward + step of the tiny model."""
    from vsvio.model import build_model

    model = build_model("tiny")
    opt = torch.optim.Adam(model.parameters(), 1e-4)
    h, w = SIZES["tiny"]
    images = torch.randn(batch, 11, 3, h, w)
    imu = torch.randn(batch, 101, 6)
    target = torch.randn(batch, 10, 6)
    times = []
    for _ in range(4):
        start = time.perf_counter()
        out = model(images, imu, selection="full")
        loss = torch.nn.functional.mse_loss(out.poses, target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - start)
    return batch / float(np.median(times[1:]))


def main(
    frames: int = typer.Option(120, help="Frames in the source sequence."),
    source_size: tuple[int, int] = typer.Option((376, 1241), help="Source PNG height width."),
    batch: int = typer.Option(16, help="Windows per batch."),
    workers: list[int] = typer.Option([0, 2], help="DataLoader workers; repeat for several."),
    windows: int = typer.Option(160, help="Windows timed per figure."),
    model_step: bool = typer.Option(False, help="Also time one tiny-model training step."),
    threads: int = typer.Option(
        1, help="torch threads of the loading process (DataLoader workers always use 1)."
    ),
) -> None:
    """Training-loader throughput: windows/s with and without the frame cache."""
    model_threads = torch.get_num_threads()
    # Per-window work is small tensor ops; on a busy machine extra intra-op threads only
    # contend (measured: 1 thread ~10x faster than 2 on a loaded 2-core box).
    torch.set_num_threads(threads)
    console = Console()
    table = Table(title=f"WindowDataset throughput (source {source_size[0]}×{source_size[1]} PNG)")
    for col in ("input size", "cache build (frames/s)", "loader", "workers", "windows/s"):
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "kitti"
        write_source(root, frames, tuple(source_size))
        seqs = list(KITTIOdometry(root))
        for name, size in SIZES.items():
            cached = WindowDataset(seqs, size, cache_dir=Path(tmp) / "cache")
            start = time.perf_counter()
            cached.build_cache()
            build = len(seqs[0]) / (time.perf_counter() - start)
            label = f"{name} {size[0]}×{size[1]}"
            for n_workers in workers:
                rate = windows_per_second(cached, batch, n_workers, windows)
                table.add_row(label, f"{build:.0f}", "cache", str(n_workers), f"{rate:.0f}")
            plain = WindowDataset(seqs, size)
            rate = windows_per_second(plain, batch, workers[-1], batch * 3)
            table.add_row(label, "-", "PNG decode", str(workers[-1]), f"{rate:.1f}")
    if model_step:
        torch.set_num_threads(model_threads)
        rate = model_step_rate(batch)
        table.add_row("tiny 64×208", "-", "model train step", "-", f"{rate:.0f} (consumed)")
    console.print(table)


if __name__ == "__main__":
    typer.run(main)
