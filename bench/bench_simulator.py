"""Simulator speed: rendered frames per second at 256×512 and 64×208, and a full run.

For each resolution a seeded random drive and its world are built once, then:

* ``render``: frames/s of :meth:`Renderer.render` alone (one process; wall clock and CPU time
  of this process, so a busy machine shows in the gap between the two);
* ``simulate``: frames/s of the whole :func:`vsvio.data.sim.simulate` into a temporary
  folder (drive, world, IMU, rendering, PNG writing), with 1 and with ``--workers``
  rendering processes.

Usage::

    .venv/bin/python bench/bench_simulator.py [--frames 200] [--paper-frames 40] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from vsvio.data.sim import simulate
from vsvio.data.sim.drives import FRAME_RATE, random_drive
from vsvio.data.sim.extrinsics import intrinsics
from vsvio.data.sim.pipeline import _route
from vsvio.data.sim.render import Renderer
from vsvio.data.sim.world import build_world

RESOLUTIONS = {"256x512": (256, 512), "64x208": (64, 208)}


def bench_render(resolution: tuple[int, int], frames: int, seed: int = 0) -> tuple[float, float]:
    """Frames/s (wall, CPU) of rendering alone, noise on."""
    rng = np.random.default_rng(seed)
    trajectory, _, ground = random_drive(frames, rng)
    world = build_world(_route(trajectory), ground, seed)
    renderer = Renderer(world, intrinsics(resolution), resolution)
    poses = trajectory.camera_poses(np.arange(frames) / FRAME_RATE)
    renderer.render(poses[0])  # warm-up: road tiles near the start
    wall, cpu = time.perf_counter(), time.process_time()
    for pose in poses:
        renderer.render(pose, noise_sigma=2.0, rng=rng)
    return frames / (time.perf_counter() - wall), frames / (time.process_time() - cpu)


def bench_simulate(resolution: tuple[int, int], frames: int, workers: int) -> float:
    """Frames/s of a whole ``simulate`` run (writing PNGs included)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        simulate(Path(tmp), frames=frames, resolution=resolution, seed=0, workers=workers)
        return frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames at 64x208")
    parser.add_argument("--paper-frames", type=int, default=40, help="frames at 256x512")
    parser.add_argument("--workers", type=int, default=2, help="processes for the parallel run")
    args = parser.parse_args()

    table = Table(title="vsvio simulator, frames/s")
    for column in ("resolution", "frames", "render (wall)", "render (CPU)", "simulate, 1 proc"):
        table.add_column(column, justify="right")
    table.add_column(f"simulate, {args.workers} procs", justify="right")
    for name, resolution in RESOLUTIONS.items():
        frames = args.paper_frames if resolution[0] > 64 else args.frames
        wall, cpu = bench_render(resolution, frames)
        single = bench_simulate(resolution, frames, workers=1)
        parallel = bench_simulate(resolution, frames, workers=args.workers)
        table.add_row(
            name, str(frames), f"{wall:.1f}", f"{cpu:.1f}", f"{single:.1f}", f"{parallel:.1f}"
        )
    Console().print(table)


if __name__ == "__main__":
    main()
