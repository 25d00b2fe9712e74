"""Real KITTI: the shipped IMU and GT poses line up through the window slicing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vsvio.data.kitti import KITTIOdometry
from vsvio.data.windows import window_slices
from vsvio.geometry import pose_from_vector

GAPS = 10  # a default window: 11 frames


def _window_yaws(seq, gaps: int, lag: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """GT yaw change and integrated gyro yaw of every window (IMU shifted by ``lag`` samples)."""
    rel = seq.relative_poses()
    dt = np.diff(seq.timestamps).mean() / 10
    starts = range(3, len(seq) - gaps - 3)
    pairs = [window_slices(seq, rel, start, gaps) for start in starts]
    imu = np.stack([p[0] for p in pairs])  # (W, 10·gaps+1, 6)
    if lag:
        imu = np.stack([seq.imu[10 * s + lag : 10 * (s + gaps) + 1 + lag] for s in starts])
    steps = pose_from_vector(np.stack([p[1] for p in pairs]))  # (W, gaps, 4, 4)
    total = steps[:, 0]
    for j in range(1, gaps):
        total = total @ steps[:, j]
    # vehicle yaw (about z up) is a rotation about the camera's -y axis (y points down)
    gt = -Rotation.from_matrix(total[:, :3, :3]).as_rotvec()[:, 1]
    return gt, np.trapezoid(imu[:, :, 5], dx=dt, axis=1)


@pytest.mark.parametrize("name", ["00", "01", "04", "06", "09"])
def test_integrated_gyro_yaw_matches_gt(shared_data: Path, name: str) -> None:
    seq = KITTIOdometry(shared_data / "kitti", sequences=[name], require_images=False)[name]
    gt, gyro = _window_yaws(seq, GAPS)
    err = gyro - gt
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 0.02, rms  # rad over 1 s windows; turns reach 0.8 rad
    assert np.percentile(np.abs(err), 99) < 0.08
    if np.abs(gt).max() > 0.1:
        assert np.corrcoef(gt, gyro)[0, 1] > 0.995
    # the alignment is specific: the IMU moved by 3 frames either way fits clearly worse
    for lag in (-30, 30):
        g, y = _window_yaws(seq, GAPS, lag=lag)
        assert rms < 0.7 * float(np.sqrt(np.mean((y - g) ** 2)))
