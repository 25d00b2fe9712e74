"""The frame grid: where a sequence's IMU samples fall between its frames.

Every dataset gives the model 10 IMU samples per frame gap, sample ``10k`` on frame ``k``
(:data:`vsvio.conventions.IMU_PER_FRAME`). :func:`frame_grid` is the one place that rule
becomes sample times: the stream aligner (EuRoC, TUM-VI, bags) and the KITTI-raw converter
resample their IMU at these times, the simulator evaluates its trajectory at them, and the
bag/EuRoC writers stamp their IMU rows with them.
"""

from __future__ import annotations

import numpy as np

from vsvio.conventions import IMU_PER_FRAME


def frame_grid(frame_times: np.ndarray) -> np.ndarray:
    """IMU sample times on the frame grid: 10 per frame gap, sample ``10k`` at frame ``k``.

    Args:
        frame_times: ``(N,)`` increasing frame times, seconds (float) or nanoseconds (int).

    Returns:
        ``(10(N-1)+1,)`` sample times of the same dtype. Integer times stay integers (each
        inner sample is floored to the unit): 19-digit nanosecond stamps do not fit a float64.
    """
    t = np.asarray(frame_times)
    steps = np.arange(IMU_PER_FRAME)[None, :]
    gaps = np.diff(t)[:, None]
    if np.issubdtype(t.dtype, np.integer):
        inner = t[:-1, None] + (gaps * steps) // IMU_PER_FRAME
    else:
        inner = t[:-1, None] + (steps / IMU_PER_FRAME) * gaps
    return np.concatenate([inner.reshape(-1), t[-1:]])
