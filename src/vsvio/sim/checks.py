"""The simulator's argument checks: each bad input gets one :class:`SimulationError` line."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vsvio.atomic import unwritable_reason
from vsvio.errors import SimulationError


def check_arguments(
    root: Path,
    seed: int,
    workers: int | None,
    trajectory: str | os.PathLike | None,
    imu: str | os.PathLike | None,
    speed: float = 1.0,
) -> None:
    """Refuse an unwritable ``root``, a bad seed or worker count, an IMU file without
    the trajectory it belongs to, and a speed factor without a trajectory to retime or with
    a recorded IMU (which cannot be replayed faster)."""
    problem = unwritable_reason(root)
    if problem:
        raise SimulationError(f"{root}: cannot write the dataset here: {problem}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimulationError(f"seed must be a non-negative integer, got {seed!r}")
    if workers is not None and (not isinstance(workers, (int, np.integer)) or workers < 1):
        raise SimulationError(f"workers must be a positive integer, got {workers!r}")
    if imu is not None and trajectory is None:
        raise SimulationError(f"{imu}: an IMU file needs --trajectory (the poses it belongs to)")
    if speed != 1.0:
        if trajectory is None:
            raise SimulationError(f"--speed {speed:g} needs --trajectory (a drive to retime)")
        if imu is not None:
            raise SimulationError(
                f"{imu}: --speed {speed:g} with a recorded IMU: it cannot be replayed faster "
                "(leave --imu out to synthesise one)"
            )


def check_names(names: Sequence[str]) -> list[str]:
    """The sequence names as a list; refuses none, duplicates and names that are not one
    folder."""
    if isinstance(names, str):
        names = [names]
    names = [str(n) for n in names]
    if not names:
        raise SimulationError("no sequence names given")
    if len(set(names)) != len(names):
        raise SimulationError(f"duplicate sequence names in {names}")
    for name in names:
        if not name or "/" in name or "\\" in name or name.startswith(".") or name != name.strip():
            raise SimulationError(f"bad sequence name {name!r}")
    return names


def check_resolution(resolution: tuple[int, int] | None) -> tuple[int, int]:
    """``(height, width)`` in pixels; ``None``: the tiny preset's input size."""
    if resolution is None:  # frames that reach the tiny model unresized
        from vsvio.model.config import preset_config

        resolution = preset_config("tiny").image_size
    try:
        height, width = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise SimulationError(f"resolution must be (height, width), got {resolution!r}") from None
    if not (8 <= height <= 4096 and 8 <= width <= 4096):
        raise SimulationError(f"resolution {height}x{width} is outside 8..4096 pixels per side")
    return height, width
