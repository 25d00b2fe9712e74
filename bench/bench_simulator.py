"""Simulator speed: rendered frames per second at 256×512 and 64×208, and a full run.

For each resolution ``--worlds`` seeded random drives, each with its drawn style and world,
are built (nominal style, as ``simulate``'s default; ``--diversity``: drawn styles), then:

* ``render``: frames/s of :meth:`Renderer.render` alone over all the worlds (one process;
  wall clock and CPU time of this process, so a busy machine shows in the gap between the
  two);
* ``simulate``: frames/s of the whole :func:`vsvio.sim.simulate` of the first world
  into a temporary folder (drive, world, IMU, rendering, PNG writing), with 1 and with
  ``--workers`` rendering processes.

Usage::

    .venv/bin/python bench/bench_simulator.py [--frames 200] [--paper-frames 40] [--workers 2]
        [--worlds 4] [--diversity]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from vsvio.model.config import preset_config
from vsvio.sim import simulate
from vsvio.sim.diversity import draw_style
from vsvio.sim.drives import FRAME_RATE, random_drive
from vsvio.sim.extrinsics import intrinsics
from vsvio.sim.pipeline import STYLE_STREAM
from vsvio.sim.render import Renderer
from vsvio.sim.style import Style
from vsvio.sim.world import build_world

RESOLUTIONS = {  # the paper's and the tiny preset's input sizes
    f"{h}x{w}": (h, w) for h, w in (preset_config(name).image_size for name in ("paper", "tiny"))
}


def bench_render(
    resolution: tuple[int, int], frames: int, worlds: int, diversity: bool
) -> tuple[float, float]:
    """Frames/s (wall, CPU) of rendering alone, noise on, over ``worlds`` worlds."""
    wall = cpu = 0.0
    for seed in range(worlds):
        rng = np.random.default_rng(seed)
        style = draw_style(np.random.default_rng([seed, 0, STYLE_STREAM])) if diversity else Style()
        trajectory, _, ground = random_drive(frames, rng, motion=style.motion)
        world = build_world(trajectory.route(), ground, seed, style)
        renderer = Renderer(world, intrinsics(resolution), resolution)
        poses = trajectory.camera_poses(np.arange(frames) / FRAME_RATE)
        renderer.render(poses[0])  # warm-up: road tiles near the start
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for pose in poses:
            renderer.render(pose, noise_sigma=2.0, rng=rng)
        wall += time.perf_counter() - wall0
        cpu += time.process_time() - cpu0
    return worlds * frames / wall, worlds * frames / cpu


def bench_simulate(
    resolution: tuple[int, int], frames: int, workers: int, diversity: bool
) -> float:
    """Frames/s of a whole ``simulate`` run (writing PNGs included)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        simulate(
            Path(tmp),
            frames=frames,
            resolution=resolution,
            seed=0,
            workers=workers,
            diversity=diversity,
        )
        return frames / (time.perf_counter() - start)


def main(
    frames: int = typer.Option(200, help="Frames at 64x208."),
    paper_frames: int = typer.Option(40, help="Frames at 256x512."),
    workers: int = typer.Option(2, help="Processes for the parallel run."),
    worlds: int = typer.Option(4, help="Worlds (styles) to render."),
    diversity: bool = typer.Option(False, help="Drawn styles (simulate --diversity)."),
) -> None:
    """Simulator speed: rendered frames per second at 256×512 and 64×208, and a full run."""
    kind = "drawn styles" if diversity else "nominal style"
    table = Table(title=f"vsvio simulator, frames/s ({worlds} worlds, {kind})")
    for column in ("resolution", "frames", "render (wall)", "render (CPU)", "simulate, 1 proc"):
        table.add_column(column, justify="right")
    table.add_column(f"simulate, {workers} procs", justify="right")
    for name, resolution in RESOLUTIONS.items():
        n = paper_frames if resolution[0] > 64 else frames
        wall, cpu = bench_render(resolution, n, worlds, diversity)
        single = bench_simulate(resolution, n, 1, diversity)
        parallel = bench_simulate(resolution, n, workers, diversity)
        table.add_row(name, str(n), f"{wall:.1f}", f"{cpu:.1f}", f"{single:.1f}", f"{parallel:.1f}")
    Console().print(table)


if __name__ == "__main__":
    typer.run(main)
