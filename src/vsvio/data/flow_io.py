"""Optical flow files in the KITTI flow format (16-bit RGB PNG), read and write.

The KITTI 2012/2015 flow benchmark stores a flow field as a 3-channel 16-bit PNG: channel 0
holds ``u·64 + 2^15``, channel 1 ``v·64 + 2^15`` (pixels; u right, v down) and channel 2 is 1
where the flow is valid and 0 elsewhere. That covers ±512 px at 1/64 px resolution.

Pillow has no 48-bit RGB mode, so the files go through ``pypng`` (pure Python, on PyPI).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import png

from vsvio.atomic import atomic_path
from vsvio.errors import DataError

#: Flow units per pixel in the file (1/64 px resolution).
FLOW_SCALE = 64.0
#: Offset that makes a signed flow value a uint16.
FLOW_OFFSET = 2**15
#: The largest magnitude (px) the format holds.
FLOW_LIMIT = (2**16 - 1 - FLOW_OFFSET) / FLOW_SCALE


def encode_flow(flow: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Pack a flow field into the KITTI uint16 triple.

    Args:
        flow: ``(H, W, 2)`` float pixels, ``[u, v]``.
        valid: ``(H, W)`` bool; invalid pixels are stored as zero flow with valid 0.

    Returns:
        ``(H, W, 3)`` uint16. Flow beyond :data:`FLOW_LIMIT` is marked invalid, since it
        cannot be stored.
    """
    flow = np.asarray(flow, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    if flow.ndim != 3 or flow.shape[2] != 2 or valid.shape != flow.shape[:2]:
        raise ValueError(
            f"flow must be (H, W, 2) with valid (H, W); got {flow.shape}, {valid.shape}"
        )
    ok = valid & np.isfinite(flow).all(axis=2) & (np.abs(flow) < FLOW_LIMIT).all(axis=2)
    stored = np.where(ok[..., None], flow, 0.0)
    out = np.empty(flow.shape[:2] + (3,), dtype=np.uint16)
    out[..., :2] = np.clip(np.rint(stored * FLOW_SCALE + FLOW_OFFSET), 0, 2**16 - 1)
    out[..., 2] = ok
    return out


def decode_flow(packed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_flow`: ``(H, W, 3)`` uint16 → (flow ``(H, W, 2)`` float32,
    valid ``(H, W)`` bool). Invalid pixels read as zero flow."""
    valid = packed[..., 2] > 0
    flow = (packed[..., :2].astype(np.float32) - FLOW_OFFSET) / FLOW_SCALE
    flow[~valid] = 0.0
    return flow, valid


def write_flow(path: str | os.PathLike, flow: np.ndarray, valid: np.ndarray) -> None:
    """Write a KITTI flow PNG atomically (see :func:`encode_flow`)."""
    packed = encode_flow(flow, valid)
    h, w = packed.shape[:2]
    writer = png.Writer(width=w, height=h, greyscale=False, bitdepth=16, compression=1)
    # Rows handed over as big-endian bytes (PNG's order): pypng then skips its per-value
    # Python packing, which halves the time of a 256×512 file. The bytes are the same.
    rows = packed.astype(">u2").view(np.uint8).reshape(h, w * 6)
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        writer.write_packed(handle, (row.tobytes() for row in rows))


def read_flow(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI flow PNG → (flow ``(H, W, 2)`` float32 px, valid ``(H, W)`` bool).

    Raises:
        DataError: the file is missing, not a PNG, or not 16-bit RGB.
    """
    path = Path(path)
    try:
        width, height, rows, info = png.Reader(filename=str(path)).read()
        packed = np.vstack([np.asarray(row, dtype=np.uint16) for row in rows])
    except FileNotFoundError:
        raise DataError(f"{path}: flow file does not exist") from None
    except (png.Error, OSError, ValueError) as exc:
        raise DataError(f"{path}: not a readable flow PNG ({exc})") from None
    if info.get("bitdepth") != 16 or info.get("planes") != 3:
        raise DataError(
            f"{path}: a KITTI flow PNG is 16-bit RGB, got {info.get('bitdepth')}-bit with "
            f"{info.get('planes')} channel(s)"
        )
    return decode_flow(packed.reshape(height, width, 3))
