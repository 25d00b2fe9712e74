"""Sequence: image decoding, IMU windows, frame streaming."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vsvio.data.kitti import KITTIOdometry
from vsvio.data.sequence import Sequence, image_size, read_image
from vsvio.errors import DataError


def test_read_image_rgb_and_grey(tmp_path: Path) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    Image.fromarray(rgb[:, :, 0]).save(tmp_path / "grey.png")
    np.testing.assert_array_equal(read_image(tmp_path / "rgb.png"), rgb)
    grey = read_image(tmp_path / "grey.png")
    assert grey.shape == (5, 7, 3) and grey.flags.writeable
    np.testing.assert_array_equal(grey, np.repeat(rgb[:, :, :1], 3, axis=2))
    assert image_size(tmp_path / "rgb.png") == (5, 7)


def test_read_image_rejects_truncated_png(tmp_path: Path) -> None:
    pixels = np.random.default_rng(1).integers(0, 256, (40, 60, 3), dtype=np.uint8)
    path = tmp_path / "img.png"
    Image.fromarray(pixels).save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    image_size(path)  # the header alone is still fine: only a full decode catches this
    with pytest.raises(DataError, match="img.png"):
        read_image(path)
    with pytest.raises(DataError, match="missing"):
        read_image(tmp_path / "nope.png")


def test_sequence_validates_shapes() -> None:
    imu = np.zeros((21, 6))
    Sequence("a", [], imu, np.arange(3) * 0.1)
    with pytest.raises(DataError, match="expected \\(21, 6\\)"):
        Sequence("a", [], imu[:-1], np.arange(3) * 0.1)
    with pytest.raises(DataError, match="poses"):
        Sequence("a", [], imu, np.arange(3) * 0.1, poses=np.tile(np.eye(4), (2, 1, 1)))


def test_frames_stream_images_imu_and_poses(kitti_root: Path) -> None:
    seq = KITTIOdometry(kitti_root)["00"]
    frames = list(seq.frames())
    assert [f.index for f in frames] == list(range(len(seq)))
    assert frames[0].imu is None
    for k in (1, 5, len(seq) - 1):
        np.testing.assert_array_equal(frames[k].imu, seq.imu[10 * (k - 1) : 10 * k + 1])
        np.testing.assert_array_equal(frames[k].image, read_image(seq.image_paths[k]))
        np.testing.assert_array_equal(frames[k].pose, seq.poses[k])
        assert frames[k].timestamp == pytest.approx(0.1 * k)
    assert seq.imu_window(0).shape == (11, 6)
    with pytest.raises(IndexError):
        seq.imu_window(len(seq) - 1)
    assert seq.relative_poses().shape == (len(seq) - 1, 6)
