"""Dataset validation summary, as ``vsvio data check`` prints it."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from vsvio.data.sequence import Sequence, image_size, read_image

logger = logging.getLogger(__name__)


def sequence_summary(seq: Sequence, decode_images: bool = True) -> dict:
    """One row of the check table.

    Args:
        seq: a loaded (and therefore count-validated) sequence.
        decode_images: decode every image fully (catches truncated PNGs); otherwise only
            the first image's header is read.

    Returns:
        ``{"frames", "imu_samples", "duration_s", "has_gt", "path_length_m",
        "image_size": [H, W] or None}``; ``duration_s`` is ``None`` when the frame times
        are assumed rather than read from ``times.txt``.

    Raises:
        DataError: naming the first unreadable image.
    """
    size = None
    if seq.has_images:
        size = list(image_size(seq.image_paths[0]))
        if decode_images:
            for path in seq.image_paths:
                read_image(path)
    length = seq.path_length()
    return {
        "frames": len(seq),
        "imu_samples": int(len(seq.imu)),
        "duration_s": (
            round(float(seq.timestamps[-1] - seq.timestamps[0]), 6) if seq.times_measured else None
        ),
        "has_gt": seq.has_gt,
        "path_length_m": None if length is None else round(length, 3),
        "image_size": size,
    }


def check_dataset(
    name: str,
    root: str | os.PathLike,
    sequences: list[str] | None = None,
    decode_images: bool = True,
) -> dict:
    """Load and validate a dataset; return ``{"dataset", "root", "sequences": {NN: row}}``.

    Raises:
        DataError: on the first problem, naming the file.
    """
    from vsvio.data.registry import build_dataset

    dataset = build_dataset(name, Path(root), sequences)
    rows = {}
    for seq in dataset.sequences.values():
        rows[seq.name] = sequence_summary(seq, decode_images=decode_images)
        logger.info("sequence %s ok: %s", seq.name, rows[seq.name])
    return {"dataset": name, "root": str(root), "sequences": rows}


def summary_totals(result: dict) -> dict:
    """Frames, duration and path length summed over the sequences of a check result."""
    rows = result["sequences"].values()
    lengths = [r["path_length_m"] for r in rows if r["path_length_m"] is not None]
    return {
        "frames": int(sum(r["frames"] for r in rows)),
        # an assumed duration is no duration: the total is unknown if any part is
        "duration_s": (
            None
            if any(r["duration_s"] is None for r in rows)
            else float(sum(r["duration_s"] for r in rows))
        ),
        "path_length_m": float(np.sum(lengths)) if lengths else None,
    }
