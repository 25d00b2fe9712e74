"""KITTI flow PNG round trip, and the format's fixed numbers."""

from __future__ import annotations

import numpy as np
import png
import pytest

from vsvio.data.flow_io import FLOW_LIMIT, decode_flow, encode_flow, read_flow, write_flow
from vsvio.errors import DataError


def test_round_trip_to_format_resolution(tmp_path):
    rng = np.random.default_rng(0)
    flow = rng.uniform(-200, 200, size=(7, 11, 2))
    valid = rng.random((7, 11)) > 0.3
    write_flow(tmp_path / "f.png", flow, valid)
    back, back_valid = read_flow(tmp_path / "f.png")
    assert back.shape == (7, 11, 2) and back.dtype == np.float32
    np.testing.assert_array_equal(back_valid, valid)
    assert np.abs(back[valid] - flow[valid]).max() <= 0.5 / 64 + 1e-6
    assert (back[~valid] == 0).all()


def test_file_values_follow_the_kitti_convention(tmp_path):
    # u = 1.5 px, v = -2 px → 1.5·64 + 32768 = 32864, -2·64 + 32768 = 32640, valid 1
    write_flow(tmp_path / "f.png", np.array([[[1.5, -2.0]]]), np.array([[True]]))
    _, _, rows, info = png.Reader(filename=str(tmp_path / "f.png")).read()
    assert info["bitdepth"] == 16 and info["planes"] == 3
    assert [list(r) for r in rows] == [[32864, 32640, 1]]


def test_unstorable_flow_is_marked_invalid():
    packed = encode_flow(np.array([[[FLOW_LIMIT + 1, 0.0], [np.nan, 0.0]]]), np.ones((1, 2), bool))
    _, valid = decode_flow(packed)
    assert not valid.any()


def test_bad_files_raise_data_error(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        read_flow(tmp_path / "missing.png")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(DataError, match="junk.png"):
        read_flow(tmp_path / "junk.png")
    from PIL import Image

    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(tmp_path / "rgb8.png")
    with pytest.raises(DataError, match="16-bit RGB"):
        read_flow(tmp_path / "rgb8.png")
