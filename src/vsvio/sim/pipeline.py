"""The simulator recipe: drive → world → IMU → frames → KITTI layout on disk."""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import yaml

from vsvio.atomic import unwritable_reason
from vsvio.conventions import imu_samples
from vsvio.data.kitti import sequence_paths
from vsvio.errors import Interrupted, SimulationError, TrajectoryFormatError
from vsvio.geometry import invert, path_length
from vsvio.progress import ProgressBar
from vsvio.sim.diversity import draw_style
from vsvio.sim.drives import FRAME_RATE, Trajectory, random_drive, trajectory_from_camera_poses
from vsvio.sim.extrinsics import T_CAM_IMU, T_IMU_CAM, calib_matrices, intrinsics
from vsvio.sim.flow import OCCLUSION_TOLERANCE, flow_from_depth
from vsvio.sim.imu import ImuNoise, add_noise, imu_times, synthesize_imu
from vsvio.sim.render import RenderOptions
from vsvio.sim.render_jobs import RenderJob, render_frames, worker_count
from vsvio.sim.style import Camera, Style
from vsvio.sim.world import World, build_world
from vsvio.sim.writer import check_overwrite, write_config, write_sequence
from vsvio.trajectory_io import read_kitti

logger = logging.getLogger(__name__)

STYLE_STREAM = 1  # sequence i draws its style from the seed sequence (seed, i, STYLE_STREAM)
CONFIG_VERSION = 2  # 2: per-sequence styles (diversity)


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
    names = _check_names(names)
    problem = unwritable_reason(root)
    if problem:
        raise SimulationError(f"{root}: cannot write the dataset here: {problem}")
    height, width = _check_resolution(resolution)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimulationError(f"seed must be a non-negative integer, got {seed!r}")
    if workers is not None and (not isinstance(workers, (int, np.integer)) or workers < 1):
        raise SimulationError(f"workers must be a positive integer, got {workers!r}")
    if imu is not None and trajectory is None:
        raise SimulationError(f"{imu}: an IMU file needs --trajectory (the poses it belongs to)")
    given_poses, file_poses = (
        _load_trajectory(trajectory, frames) if trajectory is not None else (None, 0)
    )
    if given_poses is None and (frames is None or int(frames) < 2):
        raise SimulationError(f"frames must be at least 2, got {frames}")
    n_frames = len(given_poses) if given_poses is not None else int(frames)
    given_imu = _load_imu(imu, trajectory, file_poses, n_frames) if imu is not None else None
    imu_noise = imu_noise or ImuNoise()
    camera_matrix = intrinsics((height, width))
    options = RenderOptions()
    params = _sim_params(seed, (height, width), noise, depth, flow, diversity, trajectory, imu,
                         imu_noise, options, camera_matrix)  # fmt: skip
    todo, kept = _plan(root, names, n_frames, params, trajectory, imu, force)
    calib = calib_matrices(camera_matrix)

    written: list[Path] = []
    done: list[str] = []
    try:
        with ProgressBar(progress, transient=False) as bar:
            for index, name in todo:
                rng = np.random.default_rng([int(seed), index])
                style = Style()
                if diversity:
                    style = draw_style(np.random.default_rng([int(seed), index, STYLE_STREAM]))
                if not noise:
                    style = dataclasses.replace(style, camera=style.camera.noiseless())
                if given_poses is None:
                    traj, _, ground = random_drive(n_frames, rng, motion=style.motion)
                    world_poses = traj.camera_poses(np.arange(n_frames) / FRAME_RATE)
                    poses = invert(world_poses[0]) @ world_poses  # KITTI: first pose = identity
                    poses[0] = np.eye(4)  # exactly, not with 1e-18 rounding off the axes
                else:
                    traj, to_world, ground = trajectory_from_camera_poses(given_poses)
                    world_poses = to_world @ given_poses
                    poses = given_poses
                world = build_world(
                    _route(traj), ground, seed=int(rng.integers(2**31)), style=style
                )
                record = _record(
                    name, index, n_frames, world, ground, poses, trajectory, imu, style
                )
                # recorded before its files: the folder, renamed into place last, says
                # whether they are complete (see _plan)
                _write_sim_yaml(root, {name: record}, params)
                imu_data = _make_imu(traj, n_frames, given_imu, noise, imu_noise, rng)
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


def _sim_params(
    seed: int,
    resolution: tuple[int, int],
    noise: bool,
    depth: bool,
    flow: bool,
    diversity: bool,
    trajectory: str | os.PathLike | None,
    imu: str | os.PathLike | None,
    imu_noise: ImuNoise,
    options: RenderOptions,
    camera_matrix: np.ndarray,
) -> dict:
    """Every simulator parameter shared by the sequences of one call (``sim.yaml``)."""
    return {
        "seed": int(seed),
        "resolution": [int(resolution[0]), int(resolution[1])],
        "frame_rate_hz": FRAME_RATE,
        "noise": bool(noise),
        "depth": bool(depth),
        "flow": bool(flow),
        "diversity": bool(diversity),
        "trajectory": None if trajectory is None else str(trajectory),
        "imu": None if imu is None else str(imu),
        "imu_noise": imu_noise.to_dict() if noise and imu is None else None,
        "render": {
            "max_depth_m": options.max_depth,
            "cull_radius_m": options.cull_radius,
            "haze_distance_m": options.haze_distance,
        },
        "flow_occlusion_tolerance": OCCLUSION_TOLERANCE if flow else None,
        "camera_matrix": camera_matrix.round(9).tolist(),
        "T_imu_cam": np.asarray(T_IMU_CAM).round(9).tolist(),
        "T_cam_imu": np.asarray(T_CAM_IMU).round(9).tolist(),
    }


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
    recorded = _recorded_sequences(root)
    todo, kept = [], []
    for index, name in enumerate(names):
        paths = sequence_paths(root, name)
        complete = all(p.exists() for p in paths.values())
        wanted = _normalised(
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


def _normalised(value: dict) -> dict:
    """``value`` as it reads back from ``sim.yaml`` (lists, plain floats)."""
    return yaml.safe_load(yaml.dump(value, Dumper=_PlainDumper))


def _recorded_sequences(root: Path) -> dict[str, dict]:
    path = root / "sim.yaml"
    if not path.is_file():
        return {}
    try:
        content = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        sequences = dict(content.get("sequences", {}) or {})
    except (yaml.YAMLError, AttributeError, TypeError, ValueError, UnicodeDecodeError):
        return {}
    return {str(k): v for k, v in sequences.items() if isinstance(v, dict)}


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


def _check_names(names: Sequence[str]) -> list[str]:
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


def _check_resolution(resolution: tuple[int, int] | None) -> tuple[int, int]:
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


def _load_trajectory(path: str | os.PathLike, frames: int | None) -> tuple[np.ndarray, int]:
    """The first ``frames`` poses of a KITTI file (all when ``None``), and the file's count."""
    try:
        poses = read_kitti(path)
    except TrajectoryFormatError as exc:
        raise SimulationError(str(exc)) from None
    total = len(poses)
    if frames is not None:
        if int(frames) < 2:
            raise SimulationError(f"frames must be at least 2, got {frames}")
        if int(frames) > len(poses):
            raise SimulationError(f"{path}: --frames {frames}, but the file has {len(poses)} poses")
        poses = poses[: int(frames)]
    if len(poses) < 2:
        raise SimulationError(f"{path}: needs at least 2 poses, found {len(poses)}")
    return poses, total


def _load_imu(
    path: str | os.PathLike, trajectory: str | os.PathLike, file_poses: int, frames: int
) -> np.ndarray:
    """The IMU of the trajectory file, cut to ``frames`` frames.

    The file must fit the whole trajectory file (``10(P-1)+1`` samples for ``P`` poses): a
    longer IMU belongs to another drive as surely as a shorter one does.
    """
    from vsvio.data.imu_io import read_imu_mat
    from vsvio.errors import DataError

    try:
        data = read_imu_mat(path)  # refuses a damaged file, a wrong shape, non-finite rows
    except DataError as exc:
        raise SimulationError(str(exc)) from None
    need = imu_samples(file_poses)
    if len(data) != need:
        raise SimulationError(
            f"{path}: {len(data)} IMU samples, but {trajectory} has {file_poses} poses, which "
            f"need {need} (10 per frame gap + 1); is it the IMU of another drive?"
        )
    return data[: imu_samples(frames)]


def _route(traj: Trajectory) -> np.ndarray:
    """``(n, 2)`` the car's path on the ground, every 0.1 s."""
    t = np.arange(0.0, traj.duration + 1e-9, 0.1)
    return traj.position(t)[:, :2]


def _make_imu(
    traj: Trajectory,
    frames: int,
    given: np.ndarray | None,
    noise: bool,
    params: ImuNoise,
    rng: np.random.Generator,
) -> np.ndarray:
    if given is not None:
        return given
    data = synthesize_imu(traj, imu_times(frames))
    return add_noise(data, params, rng) if noise else data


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


def _record(
    name: str,
    index: int,
    frames: int,
    world: World,
    ground: object,
    poses: np.ndarray,
    trajectory: str | os.PathLike | None,
    imu: str | os.PathLike | None,
    style: Style,
) -> dict:
    drawn = style.describe()
    if trajectory is not None:
        drawn["motion"] = None  # the drive comes from the pose file
    return {
        "index": index,
        "frames": frames,
        "distance_m": round(float(path_length(poses)[-1]), 3),
        "world_seed": world.seed,
        "world": world.describe(),
        "ground": ground.describe(),
        "source": "trajectory" if trajectory is not None else "random drive",
        "imu_source": "file" if imu is not None else "synthesised",
        "style": drawn,
    }


class _PlainDumper(yaml.SafeDumper):
    """Writes repeated values out in full: ``sim.yaml`` is for people, not anchors."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    # A list of numbers (a colour, a range, a matrix row) on one line; the rest in blocks.
    flat = all(not isinstance(v, (list, tuple, dict)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_PlainDumper.add_representer(list, _represent_list)


def _write_sim_yaml(root: Path, records: dict[str, dict], params: dict) -> None:
    """Write ``sim.yaml``; sequences written by earlier runs into the same root are kept."""
    path = root / "sim.yaml"
    sequences: dict[str, dict] = {}
    if path.exists():
        try:
            old = yaml.safe_load(path.read_text()) or {}
            sequences = dict(old.get("sequences", {}) or {})
        except (yaml.YAMLError, AttributeError):
            logger.warning("%s: unreadable, rewriting it", path)
    for name, record in records.items():
        sequences[name] = {**record, **params}
    text = yaml.dump(
        {"simulator": "vsvio", "version": CONFIG_VERSION, **params, "sequences": sequences},
        Dumper=_PlainDumper,
        sort_keys=False,
    )
    write_config(root, text)
