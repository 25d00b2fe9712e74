"""``sim.yaml``: what the simulator records about a dataset and each sequence it wrote.

The record says which settings made each sequence, so that a rerun keeps a complete
sequence made with the same settings and writes only the rest.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import yaml

from vsvio.geometry import path_length
from vsvio.sim.drives import FRAME_RATE
from vsvio.sim.extrinsics import T_CAM_IMU, T_IMU_CAM
from vsvio.sim.flow import OCCLUSION_TOLERANCE
from vsvio.sim.imu import ImuNoise
from vsvio.sim.render import RenderOptions
from vsvio.sim.style import Style
from vsvio.sim.world import World
from vsvio.sim.writer import write_config

logger = logging.getLogger(__name__)

CONFIG_VERSION = 2  # 2: per-sequence styles (diversity)


def sim_params(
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
    speed: float = 1.0,
) -> dict:
    """Every simulator parameter shared by the sequences of one call (``sim.yaml``)."""
    # A retimed trajectory is recorded; at speed 1 the key is left out, so that the
    # datasets written before it existed still match a rerun with the same settings.
    retimed = {} if speed == 1.0 else {"trajectory_speed": float(speed)}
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
        **retimed,
    }


def sequence_record(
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
    """What ``sim.yaml`` records of one sequence (besides the call's :func:`sim_params`)."""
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


def normalised(value: dict) -> dict:
    """``value`` as it reads back from ``sim.yaml`` (lists, plain floats)."""
    return yaml.safe_load(yaml.dump(value, Dumper=_PlainDumper))


def recorded_sequences(root: Path) -> dict[str, dict]:
    """The sequences ``root/sim.yaml`` records, by name (none where it is unreadable)."""
    path = root / "sim.yaml"
    if not path.is_file():
        return {}
    try:
        content = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        sequences = dict(content.get("sequences", {}) or {})
    except (yaml.YAMLError, AttributeError, TypeError, ValueError, UnicodeDecodeError):
        return {}
    return {str(k): v for k, v in sequences.items() if isinstance(v, dict)}


class _PlainDumper(yaml.SafeDumper):
    """Writes repeated values out in full: ``sim.yaml`` is for people, not anchors."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    # A list of numbers (a colour, a range, a matrix row) on one line; the rest in blocks.
    flat = all(not isinstance(v, (list, tuple, dict)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_PlainDumper.add_representer(list, _represent_list)


def write_sim_yaml(root: Path, records: dict[str, dict], params: dict) -> None:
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
