"""``vsvio simulate``: write simulated KITTI-layout sequences (drives, IMU, rendered camera)."""

from __future__ import annotations

from pathlib import Path

import typer

from vsvio.cli._app import app, console, parse_list


def parse_resolution(text: str) -> tuple[int, int]:
    """``"96x320"`` → ``(96, 320)`` (height × width)."""
    from vsvio.errors import SimulationError

    parts = text.lower().replace("×", "x").split("x")
    try:
        height, width = (int(p) for p in parts)
    except ValueError:
        raise SimulationError(
            f"--resolution {text!r}: expected HEIGHTxWIDTH in pixels, e.g. 64x208"
        ) from None
    return height, width


def sequence_names(
    count: int | None, sequence_id: str | None, trajectory: Path | None = None
) -> list[str]:
    """``--count N`` → ``00 … N-1``; ``--sequence-id NN[,MM]`` → those names.

    The default is ``00``, or with ``--trajectory poses/04.txt`` the file's name ``04``: a
    drive along KITTI's sequence 04 written as sequence 00 would be scored against the
    wrong ground truth by anyone who trusts the name.
    """
    from vsvio.errors import SimulationError

    if count is not None and sequence_id is not None:
        raise SimulationError("give either --count or --sequence-id, not both")
    if sequence_id is not None:
        names = parse_list(sequence_id) or []
        if not names:
            raise SimulationError(f"--sequence-id {sequence_id!r}: no sequence name")
        return names
    if trajectory is not None and count is None:
        return [trajectory.stem]
    count = 1 if count is None else count
    if count < 1:
        raise SimulationError(f"--count {count}: must be at least 1")
    return [f"{i:02d}" for i in range(count)]


@app.command()
def simulate(
    out_root: Path = typer.Argument(..., help="Dataset root to write (KITTI odometry layout)."),
    count: int | None = typer.Option(
        None, "--count", help="Number of sequences, named 00, 01, … (default 1)."
    ),
    sequence_id: str | None = typer.Option(
        None,
        "--sequence-id",
        help="Sequence name(s) to write, e.g. 07 or 07,08 (default 00; with --trajectory "
        "the file's name, e.g. 04).",
    ),
    frames: int | None = typer.Option(
        None,
        "--frames",
        help="Frames per sequence at 10 Hz (default 100; with --trajectory: every pose).",
    ),
    resolution: str | None = typer.Option(
        None, "--resolution", help="Image size HEIGHTxWIDTH (default: the tiny preset's input)."
    ),
    seed: int = typer.Option(0, "--seed", help="Master seed: same seed, byte-identical files."),
    trajectory: Path | None = typer.Option(
        None, "--trajectory", help="KITTI camera pose file to drive along (e.g. poses/04.txt)."
    ),
    imu: Path | None = typer.Option(
        None, "--imu", help="Real IMU .mat (imu_data_interp) to use as is; needs --trajectory."
    ),
    speed: float = typer.Option(
        1.0,
        "--speed",
        help="Drive --trajectory this many times as fast (0.25-4): the same route, the IMU "
        "synthesised (not with --imu).",
    ),
    depth: bool = typer.Option(False, "--depth", help="Also write depth_2 (KITTI uint16 PNG)."),
    flow: bool = typer.Option(
        False,
        "--flow",
        help="Also write flow_2: exact optical flow t→t+1 (KITTI flow PNG, N-1 per sequence).",
    ),
    noise: bool = typer.Option(
        True, "--noise/--no-noise", help="IMU noise, sensor noise, exposure drift and vignetting."
    ),
    diversity: bool = typer.Option(
        False,
        "--diversity/--no-diversity",
        help="Each sequence draws its own world layout, materials, sky, light, camera and "
        "motion (recorded in sim.yaml); without it every sequence has the one nominal look.",
    ),
    force: bool = typer.Option(
        False,
        "--force",
        help="Overwrite existing sequences (complete ones with the same settings are kept).",
    ),
    workers: int | None = typer.Option(
        None,
        "--threads",
        "--workers",
        help="Rendering processes, one CPU core each (default: one per core for long "
        "sequences). "
        "The files do not depend on it.",
    ),
) -> None:
    """Simulate car drives with a physically consistent IMU and a rendered camera."""
    from vsvio.errors import SimulationError
    from vsvio.sim import simulate as run_simulation

    if workers is not None and workers < 1:
        raise SimulationError(f"--threads {workers}: give 1 or more rendering processes")
    names = sequence_names(count, sequence_id, trajectory)
    if frames is None and trajectory is None:
        frames = 100
    written = run_simulation(
        out_root,
        names=names,
        frames=frames,
        resolution=None if resolution is None else parse_resolution(resolution),
        seed=seed,
        noise=noise,
        depth=depth,
        flow=flow,
        diversity=diversity,
        force=force,
        trajectory=trajectory,
        imu=imu,
        speed=speed,
        progress=True,
        workers=workers,
    )
    for name in names:
        path = out_root / "sequences" / name
        verb = "wrote" if path in written else "kept (complete, same settings)"
        console.print(f"{verb} {path}", highlight=False)
    if written:
        console.print(f"wrote {out_root / 'sim.yaml'}", highlight=False)
