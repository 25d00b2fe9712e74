"""The simulator recipe: drive → world → IMU → frames → KITTI layout on disk.

The argument checks live in :mod:`vsvio.sim.checks`, the pose and IMU files in
:mod:`vsvio.sim.sources`, ``sim.yaml`` in :mod:`vsvio.sim.record` and the KITTI layout in
:mod:`vsvio.sim.writer`; :func:`simulate` strings them together.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from vsvio.data.kitti import sequence_paths
from vsvio.errors import Interrupted, SimulationError
from vsvio.geometry import invert
from vsvio.progress import ProgressBar
from vsvio.sim.checks import check_arguments, check_names, check_resolution
from vsvio.sim.diversity import draw_style
from vsvio.sim.drives import (
    FRAME_RATE,
    Trajectory,
    random_drive,
    retimed_camera_poses,
    trajectory_from_camera_poses,
)
from vsvio.sim.extrinsics import calib_matrices, intrinsics
from vsvio.sim.flow import flow_from_depth
from vsvio.sim.imu import ImuNoise
from vsvio.sim.record import (
    normalised,
    recorded_sequences,
    sequence_record,
    sim_params,
    write_sim_yaml,
)
from vsvio.sim.render import RenderOptions
from vsvio.sim.render_jobs import RenderJob, render_frames, worker_count
from vsvio.sim.sources import load_imu, load_trajectory, make_imu
from vsvio.sim.style import Camera, Style
from vsvio.sim.world import build_world
from vsvio.sim.writer import check_overwrite, write_sequence

logger = logging.getLogger(__name__)

STYLE_STREAM = 1  # sequence i draws its style from the seed sequence (seed, i, STYLE_STREAM)


def simulate(
    root: str | os.PathLike,
    names: Sequence[str] = ("00",),
    frames: int | None = 100,
    resolution: tuple[int, int] | None = None,
    seed: int = 0,
    noise: bool = True,
    depth: bool = False,
    force: bool = False,
    trajectory: str | os.PathLike | None = None,
    imu: str | os.PathLike | None = None,
    progress: bool = False,
    imu_noise: ImuNoise | None = None,
    workers: int | None = 1,
    flow: bool = False,
    diversity: bool = False,
    speed: float = 1.0,
) -> list[Path]:
    """Simulate sequences and write them under ``root`` in the KITTI odometry layout.

    Args:
        root: dataset root (``ROOT/sequences/NN``, ``ROOT/poses``, ``ROOT/imus``, ``sim.yaml``).
        names: sequence names; sequence ``i`` draws its drive and world from ``(seed, i)``.
        frames: frames per sequence (10 Hz). With ``trajectory``: the first ``frames`` poses,
            or all of them when ``None``.
        resolution: ``(H, W)`` pixels; ``None``: the tiny preset's input size.
        seed: the master seed; the same arguments give byte-identical files.
        noise: IMU noise (white + bias walk), sensor noise, exposure drift and vignetting;
            ``False`` gives an exact IMU and images whose brightness constancy is exact (the
            camera's blur, white balance, exposure and response still apply).
        depth: also write ``depth_2`` (KITTI uint16 depth PNGs).
        force: overwrite existing sequences of these names.
        trajectory: a KITTI camera pose file to drive along instead of a random drive.
        imu: a ``.mat`` file (``imu_data_interp``) used as is for every sequence; needs
            ``trajectory``. Without it the IMU is synthesised from the trajectory.
        progress: show a rich progress bar.
        imu_noise: IMU noise parameters; OXTS-like defaults when ``None``.
        workers: rendering processes (forked; 1 renders in this process). ``None`` picks
            one per CPU core for long sequences and 1 for short ones, where starting
            processes costs more than it saves
            (:func:`~vsvio.sim.render_jobs.worker_count`). The files do not depend on it.
        flow: also write ``flow_2``: the exact forward optical flow from frame t to t+1
            (KITTI flow PNGs, N-1 per sequence, named by t), computed from the rendered
            depth and the poses (see :func:`vsvio.sim.flow.flow_from_depth`).
        diversity: each sequence draws its own layout densities, materials, sky, light,
            camera and motion (:func:`vsvio.sim.diversity.draw_style`), recorded in
            ``sim.yaml``; ``False`` gives every sequence the nominal
            :class:`~vsvio.sim.style.Style` (the simulator's fixed look, which the
            shipped models and the reference drives were made with).
        speed: play ``trajectory`` this many times as fast (0.25 to 4): the same route, its
            poses resampled along splines through them
            (:func:`~vsvio.sim.drives.retimed_camera_poses`), the IMU synthesised. Needs
            ``trajectory`` and no ``imu`` (a recorded IMU cannot be replayed faster);
            ``frames`` counts the file's poses, before the resampling.

    Returns:
        The sequence folders written, in the order of ``names``. A sequence that already
        exists with exactly these settings (``sim.yaml`` says so) is kept, not rewritten, so
        that a rerun after an interruption writes only the rest.

    Raises:
        SimulationError: bad arguments or files, or an existing sequence written with other
            settings, without ``force``.
        Interrupted: on Ctrl-C, saying which sequences are complete.
    """
    root = Path(root)
    names = check_names(names)
    check_arguments(root, seed, workers, trajectory, imu, speed)
    height, width = check_resolution(resolution)
    given_poses, file_poses = (
        load_trajectory(trajectory, frames) if trajectory is not None else (None, 0)
    )
    if given_poses is not None:
        given_poses = retimed_camera_poses(given_poses, speed)
    if given_poses is None and (frames is None or int(frames) < 2):
        raise SimulationError(f"frames must be at least 2, got {frames}")
    n_frames = len(given_poses) if given_poses is not None else int(frames)
    given_imu = load_imu(imu, trajectory, file_poses, n_frames) if imu is not None else None
    imu_noise = imu_noise or ImuNoise()
    camera_matrix = intrinsics((height, width))
    options = RenderOptions()
    params = sim_params(seed, (height, width), noise, depth, flow, diversity, trajectory, imu,
                        imu_noise, options, camera_matrix, speed)  # fmt: skip
    todo, kept = _plan(root, names, n_frames, params, trajectory, imu, force)
    calib = calib_matrices(camera_matrix)

    written: list[Path] = []
    done: list[str] = []
    try:
        with ProgressBar(progress, transient=False) as bar:
            for index, name in todo:
                rng = np.random.default_rng([int(seed), index])
                style = _style(seed, index, diversity, noise)
                traj, ground, world_poses, poses = _drive(n_frames, given_poses, rng, style)
                world = build_world(
                    traj.route(), ground, seed=int(rng.integers(2**31)), style=style
                )
                record = sequence_record(
                    name, index, n_frames, world, ground, poses, trajectory, imu, style
                )
                # recorded before its files: the folder, renamed into place last, says
                # whether they are complete (see _plan)
                write_sim_yaml(root, {name: record}, params)
                imu_data = make_imu(traj, n_frames, given_imu, noise, imu_noise, rng)
                job = RenderJob(world, camera_matrix, (height, width), options, depth or flow)
                images, depths = render_frames(
                    job,
                    world_poses,
                    _frame_settings(n_frames, noise, rng, style.camera),
                    worker_count(workers, n_frames * height * width),
                    bar,
                    f"sequence {name}",
                )
                times = np.arange(n_frames) / FRAME_RATE
                flows = _flows(depths, world_poses, camera_matrix) if flow else None
                written.append(
                    write_sequence(
                        root,
                        name,
                        images,
                        poses,
                        imu_data,
                        times,
                        calib,
                        depths if depth else None,
                        True,  # _plan has refused every overwrite that needs --force
                        flow=flows,
                    )
                )
                done.append(name)
    except KeyboardInterrupt:
        raise Interrupted(_interrupted_message(root, kept + done, todo)) from None
    return written


def _style(seed: int, index: int, diversity: bool, noise: bool) -> Style:
    """Sequence ``index``'s look: nominal, or drawn from its own seed under ``diversity``."""
    style = Style()
    if diversity:
        style = draw_style(np.random.default_rng([int(seed), index, STYLE_STREAM]))
    if not noise:
        style = dataclasses.replace(style, camera=style.camera.noiseless())
    return style


def _drive(
    frames: int, given_poses: np.ndarray | None, rng: np.random.Generator, style: Style
) -> tuple[Trajectory, object, np.ndarray, np.ndarray]:
    """The trajectory, its ground, the camera poses in the world and as KITTI writes them
    (the first one the identity): a random drive, or along ``given_poses``."""
    if given_poses is None:
        traj, _, ground = random_drive(frames, rng, motion=style.motion)
        world_poses = traj.camera_poses(np.arange(frames) / FRAME_RATE)
        poses = invert(world_poses[0]) @ world_poses  # KITTI: first pose = identity
        poses[0] = np.eye(4)  # exactly, not with 1e-18 rounding off the axes
        return traj, ground, world_poses, poses
    traj, to_world, ground = trajectory_from_camera_poses(given_poses)
    return traj, ground, to_world @ given_poses, given_poses


def _plan(
    root: Path,
    names: list[str],
    frames: int,
    params: dict,
    trajectory: str | os.PathLike | None,
    imu: str | os.PathLike | None,
    force: bool,
) -> tuple[list[tuple[int, str]], list[str]]:
    """Which sequences to write ``[(index, name)]`` and which complete ones to keep.

    A sequence that exists and that ``sim.yaml`` records with exactly these settings is the
    output this call would write (the same seed gives the same files), so a rerun after an
    interruption keeps it and writes the rest. Any other existing sequence is refused
    unless ``force``.
    """
    recorded = recorded_sequences(root)
    todo, kept = [], []
    for index, name in enumerate(names):
        paths = sequence_paths(root, name)
        complete = all(p.exists() for p in paths.values())
        wanted = normalised(
            {**params, "index": index, "frames": frames,
             "source": "trajectory" if trajectory is not None else "random drive",
             "imu_source": "file" if imu is not None else "synthesised"}
        )  # fmt: skip
        have = recorded.get(name) or {}
        if not force and complete and {k: have.get(k) for k in wanted} == wanted:
            logger.info("sequence %s: already complete with these settings; kept", name)
            kept.append(name)
            continue
        check_overwrite(root, name, force)
        todo.append((index, name))
    return todo, kept


def _interrupted_message(root: Path, kept: list[str], todo: list[tuple[int, str]]) -> str:
    rest = [name for _, name in todo if name not in kept]
    if kept:
        head = f"kept the complete sequence(s) {', '.join(kept)} in {root}"
    else:
        head = f"no sequence was completed in {root}"
    return (
        f"{head}; {', '.join(rest)} not written (nothing half-written is visible); "
        "run the same command again to write the rest"
    )


def _frame_settings(
    frames: int, noise: bool, rng: np.random.Generator, camera: Camera
) -> list[tuple]:
    """Per frame: ``(exposure, read noise DN, noise seed)``, drawn up front.

    Each frame's sensor noise has its own seed, so the images do not depend on how frames
    are split between rendering processes.
    """
    settings = []
    log_exposure = 0.0
    seeds = rng.integers(2**63, size=frames)
    rho, spread = camera.exposure_correlation, camera.exposure_spread
    for k in range(frames):
        if noise:
            # AR(1) in log exposure: an auto-exposure that drifts but never jumps.
            innovation = np.sqrt(1 - rho**2) * rng.standard_normal()
            log_exposure = rho * log_exposure + spread * innovation
        exposure = float(np.exp(log_exposure)) * camera.exposure
        settings.append((exposure, camera.read_noise_dn if noise else 0.0, int(seeds[k])))
    return settings


def _flows(
    depths: list[np.ndarray], poses: np.ndarray, camera_matrix: np.ndarray
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Flow ``t → t+1`` for every frame gap, computed as the writer asks for it."""
    for t in range(len(depths) - 1):
        yield flow_from_depth(depths[t], poses[t], poses[t + 1], camera_matrix, depths[t + 1])
