"""A contact sheet of simulated worlds: one row per world, a few frames along its drive.

Each world is sequence 0 of ``vsvio simulate --seed S`` for S = ``--seed`` … ``--seed`` +
``--worlds`` − 1 (the same drive, style and world), so that a sheet shows at a glance how
varied the drawn styles are and whether every frame keeps texture for optical flow. Per
frame it prints the grey level's mean, standard deviation and mean horizontal gradient.

Usage::

    .venv/bin/python bench/sim_contact_sheet.py OUT.png [--resolution 64x208] [--worlds 8]
        [--seed 0] [--frames 10,50] [--no-diversity]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer
from PIL import Image

from vsvio.cli.simulate import parse_resolution
from vsvio.sim.diversity import draw_style
from vsvio.sim.drives import FRAME_RATE, random_drive
from vsvio.sim.extrinsics import intrinsics
from vsvio.sim.pipeline import STYLE_STREAM
from vsvio.sim.render import Renderer
from vsvio.sim.style import Style
from vsvio.sim.world import build_world


def world_frames(
    seed: int, resolution: tuple[int, int], frames: list[int], diversity: bool
) -> list[np.ndarray]:
    """Frames ``frames`` of sequence 0 of seed ``seed``, rendered with sensor noise."""
    style = draw_style(np.random.default_rng([seed, 0, STYLE_STREAM])) if diversity else Style()
    rng = np.random.default_rng([seed, 0])
    count = max(frames) + 1
    trajectory, _, ground = random_drive(count, rng, motion=style.motion)
    world = build_world(trajectory.route(), ground, int(rng.integers(2**31)), style)
    renderer = Renderer(world, intrinsics(resolution), resolution)
    poses = trajectory.camera_poses(np.arange(count) / FRAME_RATE)
    noise = np.random.default_rng(seed)
    return [
        renderer.render(
            poses[k],
            exposure=style.camera.exposure,
            noise_sigma=style.camera.read_noise_dn,
            rng=noise,
        )[0]
        for k in frames
    ]


def main(
    out: Path = typer.Argument(..., help="PNG to write."),
    resolution: str = typer.Option("64x208", help="HEIGHTxWIDTH."),
    worlds: int = typer.Option(8, help="Worlds (seeds) in the sheet, one row each."),
    seed: int = typer.Option(0, help="First seed."),
    frames: str = typer.Option("10,50", help="Frame indices along each drive."),
    diversity: bool = typer.Option(True, help="Drawn styles (--no-diversity: the nominal look)."),
) -> None:
    """A contact sheet of simulated worlds: a few frames of one drive per seed."""
    size = parse_resolution(resolution)
    indices = [int(k) for k in frames.split(",")]
    rows = []
    for world_seed in range(seed, seed + worlds):
        images = world_frames(world_seed, size, indices, diversity)
        for k, image in zip(indices, images, strict=True):
            grey = image.astype(np.float64).mean(axis=2)
            gradient = np.abs(np.diff(grey, axis=1)).mean()
            print(
                f"seed {world_seed} frame {k}: mean {grey.mean():.0f}, std {grey.std():.1f}, "
                f"gradient {gradient:.2f} DN/px"
            )
        row = np.concatenate([np.pad(im, ((0, 0), (0, 2), (0, 0))) for im in images], axis=1)
        rows.append(np.pad(row, ((0, 2), (0, 0), (0, 0))))
    Image.fromarray(np.concatenate(rows, axis=0)).save(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    typer.run(main)
