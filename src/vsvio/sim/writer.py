"""Write one simulated sequence in the KITTI odometry layout (see docs/architecture.md).

``ROOT/sequences/NN/{image_2,depth_2,flow_2,times.txt,calib.txt}``, ``ROOT/poses/NN.txt`` and
``ROOT/imus/NN.mat``. The sequence folder is assembled under a hidden temporary name and
renamed last, so an interrupted run never leaves a sequence that looks finished.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from PIL import Image

from vsvio.atomic import atomic_directory, atomic_write_text
from vsvio.conventions import imu_samples
from vsvio.data.flow_io import write_flow
from vsvio.data.imu_io import write_imu_mat
from vsvio.data.kitti import sequence_paths
from vsvio.errors import SimulationError
from vsvio.trajectory_io import write_kitti

logger = logging.getLogger(__name__)

DEPTH_SCALE = 256.0  # KITTI depth PNGs: metres = value / 256, 0 = no depth
PNG_LEVEL = 1  # zlib level: half the encoding time of the default 6 for 13 % larger files
CALIB_ORDER = ("P0", "P1", "P2", "P3", "Tr")


def check_overwrite(root: str | os.PathLike, name: str, force: bool) -> None:
    """Raise :class:`SimulationError` when sequence ``name`` exists and ``force`` is off."""
    if force:
        return
    existing = [p for p in sequence_paths(root, name).values() if p.exists()]
    if existing:
        raise SimulationError(
            f"{existing[0]}: sequence {name} already exists and was written with other "
            "settings (or by something else); add --force to overwrite it, or choose "
            "another --sequence-id"
        )


def write_sequence(
    root: str | os.PathLike,
    name: str,
    images: list[np.ndarray],
    poses: np.ndarray,
    imu: np.ndarray,
    times: np.ndarray,
    calib: dict[str, np.ndarray],
    depth: list[np.ndarray] | None = None,
    force: bool = False,
    flow: Iterable[tuple[np.ndarray, np.ndarray]] | None = None,
) -> Path:
    """Write one sequence atomically.

    Args:
        root: dataset root.
        name: sequence name, e.g. ``"00"``.
        images: N ``(H, W, 3)`` uint8 RGB images.
        poses: ``(N, 4, 4)`` camera (P2) → world poses.
        imu: ``(10(N-1)+1, 6)`` ``ax ay az wx wy wz`` (m/s², rad/s), sample 10k on frame k.
        times: ``(N,)`` seconds.
        calib: name → ``(3, 4)``; written in the order P0, P1, P2, P3, Tr, then the rest.
        depth: optional N ``(H, W)`` float32 z-depths in metres (non-finite or ≤ 0 = none).
        force: replace an existing sequence of that name.
        flow: optional N-1 ``(flow (H, W, 2) px, valid (H, W) bool)`` pairs, the flow from
            frame t to t+1, written as ``flow_2/%06d.png`` (KITTI flow format, named by t).
            An iterable, so that the flow of a long sequence can be computed as it is
            written rather than held in memory.

    Returns:
        The sequence folder ``root/sequences/name``.

    Raises:
        SimulationError: inconsistent shapes, a bad name, or an existing sequence without
            ``force``.
    """
    root = Path(root)
    poses = np.asarray(poses, dtype=np.float64)
    imu = np.asarray(imu, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    _validate(name, images, poses, imu, times, calib, depth)
    check_overwrite(root, name, force)
    paths = sequence_paths(root, name)

    with atomic_directory(paths["sequence"], overwrite=force) as tmp:
        image_dir = tmp / "image_2"
        image_dir.mkdir()
        for i, image in enumerate(images):
            Image.fromarray(np.ascontiguousarray(image)).save(
                image_dir / f"{i:06d}.png", compress_level=PNG_LEVEL
            )
        if depth is not None:
            depth_dir = tmp / "depth_2"
            depth_dir.mkdir()
            for i, d in enumerate(depth):
                Image.fromarray(encode_depth(d)).save(
                    depth_dir / f"{i:06d}.png", compress_level=PNG_LEVEL
                )
        if flow is not None:
            _write_flows(tmp / "flow_2", flow, name, len(images), np.asarray(images[0]).shape[:2])
        (tmp / "times.txt").write_text("".join(f"{t:.6e}\n" for t in times))
        (tmp / "calib.txt").write_text(format_calib(calib))
        # The old sequence goes before the new poses/IMU land, so that an interruption from
        # here on leaves no mix of old and new files under a finished-looking name.
        if force and paths["sequence"].exists():
            shutil.rmtree(paths["sequence"])
        write_kitti(paths["poses"], poses)
        write_imu_mat(paths["imu"], imu)
    logger.info("wrote sequence %s (%d frames) under %s", name, len(images), root)
    return paths["sequence"]


def _write_flows(
    folder: Path,
    flows: Iterable[tuple[np.ndarray, np.ndarray]],
    name: str,
    frames: int,
    size: tuple[int, int],
) -> None:
    folder.mkdir()
    count = 0
    for t, (uv, valid) in enumerate(flows):
        if np.shape(uv) != (*size, 2) or np.shape(valid) != size:
            raise SimulationError(
                f"sequence {name}: flow {t} is {np.shape(uv)} with valid {np.shape(valid)}, "
                f"images {size}"
            )
        write_flow(folder / f"{t:06d}.png", uv, valid)
        count += 1
    if count != frames - 1:
        raise SimulationError(f"sequence {name}: {count} flow fields for {frames} images")


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """``(H, W)`` metres → uint16 KITTI depth (value/256 = m; 0 = none or beyond 255.99 m)."""
    depth = np.asarray(depth, dtype=np.float64)
    scaled = np.where(np.isfinite(depth) & (depth > 0), depth * DEPTH_SCALE, 0.0)
    scaled = np.rint(scaled)
    scaled[scaled > np.iinfo(np.uint16).max] = 0
    return scaled.astype(np.uint16)


def format_calib(calib: dict[str, np.ndarray]) -> str:
    """``calib.txt`` text: one ``NAME: 12 numbers`` line per entry."""
    names = [n for n in CALIB_ORDER if n in calib] + sorted(set(calib) - set(CALIB_ORDER))
    lines = []
    for name in names:
        values = np.asarray(calib[name], dtype=np.float64).reshape(-1)
        lines.append(f"{name}: " + " ".join(f"{v:.12e}" for v in values))
    return "\n".join(lines) + "\n"


def write_config(root: str | os.PathLike, text: str) -> Path:
    """Write ``ROOT/sim.yaml`` atomically."""
    path = Path(root) / "sim.yaml"
    atomic_write_text(path, text)
    return path


def _validate(
    name: str,
    images: list[np.ndarray],
    poses: np.ndarray,
    imu: np.ndarray,
    times: np.ndarray,
    calib: dict[str, np.ndarray],
    depth: list[np.ndarray] | None,
) -> None:
    if not name or "/" in name or name.startswith(".") or name != name.strip():
        raise SimulationError(f"bad sequence name {name!r}")
    n = len(images)
    if n < 1:
        raise SimulationError(f"sequence {name}: no images")
    shape = np.asarray(images[0]).shape
    for i, image in enumerate(images):
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise SimulationError(
                f"sequence {name}: image {i} must be HxWx3 uint8, got {image.shape} {image.dtype}"
            )
        if image.shape != shape:
            raise SimulationError(f"sequence {name}: image {i} is {image.shape}, image 0 {shape}")
    if poses.shape != (n, 4, 4):
        raise SimulationError(f"sequence {name}: poses {poses.shape} for {n} images")
    if imu.shape != (imu_samples(n), 6):
        raise SimulationError(
            f"sequence {name}: IMU {imu.shape}, expected ({imu_samples(n)}, 6) for {n} frames"
        )
    if times.shape != (n,):
        raise SimulationError(f"sequence {name}: {times.shape[0]} timestamps for {n} images")
    for key, mat in calib.items():
        if np.asarray(mat).shape != (3, 4):
            raise SimulationError(f"sequence {name}: calib {key} must be 3x4")
    if depth is not None:
        if len(depth) != n:
            raise SimulationError(f"sequence {name}: {len(depth)} depth maps for {n} images")
        for i, d in enumerate(depth):
            if np.asarray(d).shape != shape[:2]:
                raise SimulationError(
                    f"sequence {name}: depth {i} is {np.asarray(d).shape}, images {shape[:2]}"
                )
