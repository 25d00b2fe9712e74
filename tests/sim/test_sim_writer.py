"""The KITTI-layout writer: round trips, atomicity, overwrite protection, validation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
from PIL import Image

from vsvio.errors import SimulationError
from vsvio.geometry import pose_from_vector
from vsvio.sim import writer
from vsvio.sim.extrinsics import calib_matrices, intrinsics
from vsvio.trajectory_io import read_kitti


def _arrays(n: int = 4, h: int = 8, w: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    images = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]
    poses = pose_from_vector(np.cumsum(rng.normal(0, 0.1, (n, 6)), axis=0))
    imu = rng.normal(0, 1, (10 * (n - 1) + 1, 6))
    times = np.arange(n) * 0.1
    depth = [rng.uniform(0.5, 300.0, (h, w)).astype(np.float32) for _ in range(n)]
    depth[0][0, 0] = np.inf  # sky
    return images, poses, imu, times, depth


def test_round_trip(tmp_path):
    images, poses, imu, times, depth = _arrays()
    calib = calib_matrices(intrinsics((8, 12)))
    seq = writer.write_sequence(tmp_path, "03", images, poses, imu, times, calib, depth)
    assert seq == tmp_path / "sequences" / "03"
    for i, image in enumerate(images):
        assert np.array_equal(np.array(Image.open(seq / "image_2" / f"{i:06d}.png")), image)
    png = np.array(Image.open(seq / "depth_2" / "000000.png"))
    assert png.dtype == np.uint16
    decoded = png.astype(np.float32) / 256.0  # KITTI: value / 256 = metres, 0 = none
    assert decoded[0, 0] == 0  # no depth
    # KITTI: 1/256 m steps; beyond 255.99 m there is no depth either
    ok = (depth[0] > 0) & (depth[0] < 255.99)
    np.testing.assert_allclose(decoded[ok], depth[0][ok], atol=1 / 512 + 1e-6)
    assert np.all(decoded[depth[0] > 256.0] == 0)
    np.testing.assert_allclose(read_kitti(tmp_path / "poses" / "03.txt"), poses, atol=1e-8)
    mat = scipy.io.loadmat(tmp_path / "imus" / "03.mat")
    np.testing.assert_array_equal(mat["imu_data_interp"], imu)
    np.testing.assert_allclose(np.loadtxt(seq / "times.txt"), times, atol=1e-9)
    lines = (seq / "calib.txt").read_text().splitlines()
    assert [line.split(":")[0] for line in lines] == ["P0", "P1", "P2", "P3", "Tr"]
    p2 = np.array(lines[2].split()[1:], dtype=float).reshape(3, 4)
    np.testing.assert_allclose(p2, calib["P2"], rtol=1e-11)


def test_refuses_overwrite_and_force_replaces(tmp_path):
    images, poses, imu, times, _ = _arrays()
    writer.write_sequence(tmp_path, "00", images, poses, imu, times, {})
    with pytest.raises(SimulationError, match="already exists.*--force"):
        writer.write_sequence(tmp_path, "00", images, poses, imu, times, {})
    images2, poses2, imu2, times2, _ = _arrays(n=3, seed=1)
    writer.write_sequence(tmp_path, "00", images2, poses2, imu2, times2, {}, force=True)
    assert len(list((tmp_path / "sequences" / "00" / "image_2").iterdir())) == 3
    assert len(read_kitti(tmp_path / "poses" / "00.txt")) == 3


def test_interrupted_write_leaves_nothing_that_looks_finished(tmp_path, monkeypatch):
    images, poses, imu, times, _ = _arrays(n=5)
    real_save = Image.Image.save
    calls = {"n": 0}

    def failing_save(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # as a user's Ctrl-C half way through
        return real_save(self, *args, **kwargs)

    monkeypatch.setattr(Image.Image, "save", failing_save)
    with pytest.raises(KeyboardInterrupt):
        writer.write_sequence(tmp_path, "00", images, poses, imu, times, {})
    assert not (tmp_path / "sequences" / "00").exists()
    assert not (tmp_path / "poses" / "00.txt").exists()
    assert not (tmp_path / "imus" / "00.mat").exists()
    leftovers = [p for p in (tmp_path / "sequences").iterdir() if not p.name.startswith(".")]
    assert leftovers == []


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a.__setitem__(2, a[2][:-1]), "IMU"),
        (lambda a: a.__setitem__(1, a[1][:-1]), "poses"),
        (lambda a: a.__setitem__(3, a[3][:-1]), "timestamps"),
        (lambda a: a[0].__setitem__(1, a[0][1][:, :-1]), "image 1"),
        (lambda a: a[0].__setitem__(0, a[0][0].astype(np.float32)), "uint8"),
        (lambda a: a.__setitem__(4, a[4][:-1]), "depth"),
    ],
)
def test_inconsistent_inputs_are_rejected(tmp_path, change, message):
    args = list(_arrays())
    change(args)
    images, poses, imu, times, depth = args
    with pytest.raises(SimulationError, match=message):
        writer.write_sequence(tmp_path, "00", images, poses, imu, times, {}, depth)
    assert not (tmp_path / "sequences" / "00").exists()
