"""KITTI-layout roots with known optical flow, written by code, for the flow tests.

Every frame is a window onto one large random texture; between frames t and t+1 the
window moves by an integer ``(dx, dy)``, so a texture point at pixel ``p`` of frame t is at
``p - (dx, dy)`` in frame t+1: the exact flow is ``(-dx, -dy)`` everywhere, valid where
``p - (dx, dy)`` is still inside the frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from vsvio.data.flow_io import write_flow
from vsvio.sim.writer import write_sequence

SIZE = (64, 208)  # the tiny preset's input, so pairs reach the network unresized
#: (low, high) of the integer window motion (dy, dx) per frame, px. The window mostly moves
#: right, as a camera that pans: the flow's mean is not zero, so a network that learns even
#: the mean beats the zero flow, and a wrong sign or scale anywhere between the files and
#: the EPE does not.
SHIFTS = ((-2, 2), (1, 6))


def shifted_frames(
    frames: int, size: tuple[int, int], rng: np.random.Generator
) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """``frames`` windows onto a random texture and the ``frames - 1`` exact flows."""
    h, w = size
    steps = np.stack(
        [rng.integers(low, high + 1, size=frames - 1) for low, high in SHIFTS], axis=1
    )  # (N-1, 2) as (dy, dx)
    corners = np.concatenate([[[0, 0]], np.cumsum(steps, axis=0)])
    corners -= corners.min(axis=0)
    extent = corners.max(axis=0) + np.array([h, w])
    texture = gaussian_filter(rng.uniform(0, 255, size=(*extent, 3)), sigma=(1.5, 1.5, 0))
    texture = (texture - texture.min()) / np.ptp(texture) * 255
    images = [texture[y : y + h, x : x + w].astype(np.uint8) for y, x in corners]
    rows, cols = np.mgrid[0:h, 0:w]
    flows = []
    for dy, dx in steps:
        flow = np.zeros((h, w, 2), np.float32)
        flow[..., 0], flow[..., 1] = -dx, -dy
        valid = (cols - dx >= 0) & (cols - dx < w) & (rows - dy >= 0) & (rows - dy < h)
        flows.append((flow, valid))
    return images, flows


def write_flow_root(
    root: Path,
    names: list[str],
    frames: int = 40,
    seed: int = 0,
    size: tuple[int, int] = SIZE,
    flow: bool = True,
) -> Path:
    """A KITTI-layout root (images, poses, IMU, calib) with ``flow_2`` unless ``flow=False``."""
    for i, name in enumerate(names):
        rng = np.random.default_rng([seed, i])
        images, flows = shifted_frames(frames, size, rng)
        poses = np.tile(np.eye(4), (frames, 1, 1))
        calib = {f"P{k}": np.hstack([np.eye(3), np.zeros((3, 1))]) for k in range(4)}
        calib["Tr"] = np.hstack([np.eye(3), np.zeros((3, 1))])
        write_sequence(
            root, name, images, poses, np.zeros((10 * (frames - 1) + 1, 6)),
            0.1 * np.arange(frames), calib,
        )  # fmt: skip
        if flow:
            for t, (field, valid) in enumerate(flows):
                write_flow(root / "sequences" / name / "flow_2" / f"{t:06d}.png", field, valid)
    return root


@pytest.fixture(scope="session")
def flow_root(tmp_path_factory) -> Path:
    """Training worlds 00 and 01."""
    return write_flow_root(tmp_path_factory.mktemp("flow"), ["00", "01"], seed=0)


@pytest.fixture(scope="session")
def flow_val_root(tmp_path_factory) -> Path:
    """Unseen worlds (another seed)."""
    return write_flow_root(tmp_path_factory.mktemp("flow-val"), ["00"], seed=1)


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """One torch thread: on a small shared CPU two OpenMP threads per process stall badly."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
