"""Training-loader throughput: windows/s with and without the frame cache.

Writes a KITTI-layout sequence of KITTI-sized PNGs (376×1241 by default) to a temporary
folder, then measures for the tiny (64×208) and paper (256×512) model input sizes:

* the cache build (decode + resize of every frame, once),
* windows/s from a ``DataLoader`` over ``WindowDataset`` with the cache,
* windows/s without the cache (every window decodes its 11 PNGs),
* optionally (``--model-step``) windows/s that one training step of the tiny model consumes
  (forward + backward + Adam step on random input, all torch threads).

Usage::

    .venv/bin/python bench/bench_loader.py [--frames 120] [--batch 16] [--workers 0 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from rich.console import Console
from rich.table import Table

from vsvio.data.kitti import KITTIOdometry, write_imu_mat
from vsvio.data.windows import WindowDataset
from vsvio.geometry import make_pose
from vsvio.trajectory_io import write_kitti

SIZES = {"tiny": (64, 208), "paper": (256, 512)}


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--source-size", type=int, nargs=2, default=(376, 1241))
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--windows", type=int, default=160, help="windows timed per figure")
    parser.add_argument("--model-step", action="store_true")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of the loading process (DataLoader workers always use 1)",
    )
    args = parser.parse_args()
    model_threads = torch.get_num_threads()
    # Per-window work is small tensor ops; on a busy machine extra intra-op threads only
    # contend (measured: 1 thread ~10x faster than 2 on a loaded 2-core box).
    torch.set_num_threads(args.threads)
    console = Console()
    table = Table(
        title=f"WindowDataset throughput (source {args.source_size[0]}×{args.source_size[1]} PNG)"
    )
    for col in ("input size", "cache build (frames/s)", "loader", "workers", "windows/s"):
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "kitti"
        write_source(root, args.frames, tuple(args.source_size))
        seqs = list(KITTIOdometry(root))
        for name, size in SIZES.items():
            cached = WindowDataset(seqs, size, cache_dir=Path(tmp) / "cache")
            start = time.perf_counter()
            cached.build_cache()
            build = len(seqs[0]) / (time.perf_counter() - start)
            label = f"{name} {size[0]}×{size[1]}"
            for workers in args.workers:
                rate = windows_per_second(cached, args.batch, workers, args.windows)
                table.add_row(label, f"{build:.0f}", "cache", str(workers), f"{rate:.0f}")
            plain = WindowDataset(seqs, size)
            rate = windows_per_second(plain, args.batch, args.workers[-1], args.batch * 3)
            table.add_row(label, "-", "PNG decode", str(args.workers[-1]), f"{rate:.1f}")
    if args.model_step:
        torch.set_num_threads(model_threads)
        rate = model_step_rate(args.batch)
        table.add_row("tiny 64×208", "-", "model train step", "-", f"{rate:.0f} (consumed)")
    console.print(table)


if __name__ == "__main__":
    main()
