"""simulate(): layout, sim.yaml, determinism, real trajectories, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
import yaml

from vsvio.errors import SimulationError
from vsvio.sim import simulate
from vsvio.trajectory_io import read_kitti


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_the_default_resolution_is_the_tiny_models_input(tmp_path):
    from vsvio.data.kitti import KITTIOdometry
    from vsvio.model.config import preset_config

    simulate(tmp_path, frames=2, seed=0)
    tiny = preset_config("tiny").image_size
    assert yaml.safe_load((tmp_path / "sim.yaml").read_text())["resolution"] == list(tiny)
    assert KITTIOdometry(tmp_path)["00"].load_image(0).shape == (*tiny, 3)


def test_layout_loads_with_the_kitti_reader(exact_root):
    from vsvio.data.kitti import KITTIOdometry

    seq = KITTIOdometry(exact_root)["00"]
    assert len(seq) == 50
    assert seq.imu.shape == (491, 6)
    assert seq.load_image(0).shape == (96, 320, 3)
    np.testing.assert_allclose(seq.poses[0], np.eye(4), atol=1e-12)  # KITTI: starts at identity
    np.testing.assert_allclose(np.diff(seq.timestamps), 0.1, atol=1e-9)
    assert seq.calib["P2"].shape == (3, 4)
    assert len(list((exact_root / "sequences" / "00" / "depth_2").glob("*.png"))) == 50
    config = yaml.safe_load((exact_root / "sim.yaml").read_text())
    assert config["seed"] == 7 and config["resolution"] == [96, 320]
    assert config["noise"] is False and config["depth"] is True
    assert config["sequences"]["00"]["frames"] == 50
    assert config["sequences"]["00"]["world"]["boxes"]["building"] > 0


def test_same_seed_gives_byte_identical_files(tmp_path):
    kwargs = dict(names=["00", "01"], frames=12, resolution=(24, 64), seed=5, depth=True, flow=True)
    simulate(tmp_path / "a", **kwargs)
    simulate(tmp_path / "b", **kwargs)
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert a.keys() == b.keys() and len(a) > 50
    assert all(a[k] == b[k] for k in a)
    simulate(tmp_path / "c", **{**kwargs, "seed": 6})
    c = _files(tmp_path / "c")
    image = next(k for k in a if k.suffix == ".png")
    assert a[image] != c[image]
    # The two sequences of one run are different drives.
    assert (
        a[next(k for k in a if str(k) == "poses/00.txt")]
        != a[next(k for k in a if str(k) == "poses/01.txt")]
    )


def test_parallel_rendering_gives_the_same_files(tmp_path):
    kwargs = dict(frames=60, resolution=(16, 40), seed=2, depth=True, flow=True)
    simulate(tmp_path / "one", workers=1, **kwargs)
    simulate(tmp_path / "two", workers=2, **kwargs)  # 3 chunks over 2 processes
    assert _files(tmp_path / "one") == _files(tmp_path / "two")
    with pytest.raises(SimulationError, match="workers"):
        simulate(tmp_path / "bad", workers=0, **kwargs)


def test_noise_switch(tmp_path):
    simulate(tmp_path / "n", frames=6, resolution=(16, 32), seed=1, noise=True)
    simulate(tmp_path / "q", frames=6, resolution=(16, 32), seed=1, noise=False)
    noisy = scipy.io.loadmat(tmp_path / "n" / "imus" / "00.mat")["imu_data_interp"]
    clean = scipy.io.loadmat(tmp_path / "q" / "imus" / "00.mat")["imu_data_interp"]
    # Same drive, so the difference is the noise: white + bias, centimetre-per-second² scale.
    np.testing.assert_allclose(noisy, clean, atol=0.5)
    assert 0.02 < np.std(noisy[:, :3] - clean[:, :3]) < 0.3


def test_renders_along_real_kitti_04_with_its_imu(tmp_path, shared_data):
    poses_file = shared_data / "kitti" / "poses" / "04.txt"
    imu_file = shared_data / "kitti" / "imus" / "04.mat"
    root = tmp_path / "k04"
    simulate(
        root,
        names=["04"],
        frames=25,
        resolution=(24, 80),
        trajectory=poses_file,
        imu=imu_file,
        depth=True,
    )
    written = scipy.io.loadmat(root / "imus" / "04.mat")["imu_data_interp"]
    real = scipy.io.loadmat(imu_file)["imu_data_interp"]
    np.testing.assert_array_equal(written, real[: 10 * 24 + 1])
    np.testing.assert_allclose(
        read_kitti(root / "poses" / "04.txt"), read_kitti(poses_file)[:25], atol=1e-9
    )
    assert len(list((root / "sequences" / "04" / "image_2").glob("*.png"))) == 25


def test_imu_synthesised_from_real_poses_agrees_with_the_real_imu(tmp_path, shared_data):
    poses_file = shared_data / "kitti" / "poses" / "04.txt"
    root = tmp_path / "k04"
    simulate(root, frames=271, resolution=(8, 16), trajectory=poses_file, noise=False)
    synth = scipy.io.loadmat(root / "imus" / "00.mat")["imu_data_interp"]
    real = scipy.io.loadmat(shared_data / "kitti" / "imus" / "04.mat")["imu_data_interp"]
    assert synth.shape == real.shape
    assert synth[:, 2].mean() == pytest.approx(real[:, 2].mean(), abs=0.1)  # gravity, z up
    for axis in (3, 5):  # roll and yaw rates follow the real gyro closely
        assert np.corrcoef(synth[:, axis], real[:, axis])[0, 1] > 0.85


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(resolution=(4, 32)), "resolution"),
        (dict(resolution="64x208"), "resolution"),
        (dict(frames=1), "at least 2"),
        (dict(names=["00", "00"]), "duplicate"),
        (dict(names=["../x"]), "bad sequence name"),
        (dict(seed=-1), "seed"),
        (dict(imu="x.mat"), "needs --trajectory"),
        (dict(trajectory="missing.txt"), "no such pose file"),
        (dict(speed=1.5), "--speed 1.5 needs --trajectory"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, message):
    with pytest.raises(SimulationError, match=message):
        simulate(tmp_path / "out", **{"frames": 5, "resolution": (16, 32), **kwargs})
    assert not (tmp_path / "out" / "sequences").exists()


def test_bad_trajectory_and_imu_files(tmp_path):
    poses = np.tile(np.eye(4)[:3].reshape(1, 12), (5, 1))
    poses[:, 11] = np.arange(5.0)
    traj = tmp_path / "p.txt"
    np.savetxt(traj, poses)
    with pytest.raises(SimulationError, match="--frames 9, but the file has 5 poses"):
        simulate(tmp_path / "o", frames=9, trajectory=traj)
    short = tmp_path / "short.mat"
    scipy.io.savemat(short, {"imu_data_interp": np.zeros((30, 6))})
    with pytest.raises(
        SimulationError, match="30 IMU samples, but .*p.txt has 5 poses, which need 41"
    ):
        simulate(tmp_path / "o", frames=None, trajectory=traj, imu=short)
    long = tmp_path / "long.mat"  # a longer IMU is another drive's as surely as a shorter one
    scipy.io.savemat(long, {"imu_data_interp": np.zeros((51, 6))})
    with pytest.raises(SimulationError, match="51 IMU samples, but .*p.txt has 5 poses"):
        simulate(tmp_path / "o", frames=3, trajectory=traj, imu=long)
    fits = tmp_path / "fits.mat"
    scipy.io.savemat(fits, {"imu_data_interp": np.arange(41 * 6.0).reshape(41, 6)})
    (cut,) = simulate(tmp_path / "c", frames=3, resolution=(8, 16), trajectory=traj, imu=fits)
    np.testing.assert_array_equal(
        scipy.io.loadmat(tmp_path / "c/imus/00.mat")["imu_data_interp"],
        np.arange(21 * 6.0).reshape(21, 6),
    )
    wrong_key = tmp_path / "key.mat"
    scipy.io.savemat(wrong_key, {"imu": np.zeros((41, 6))})
    with pytest.raises(SimulationError, match="no variable 'imu_data_interp'"):
        simulate(tmp_path / "o", frames=None, trajectory=traj, imu=wrong_key)
    garbage = tmp_path / "garbage.mat"
    garbage.write_text("not a mat file")
    with pytest.raises(SimulationError, match="not a readable MATLAB file"):
        simulate(tmp_path / "o", frames=None, trajectory=traj, imu=garbage)
    bad_pose = tmp_path / "bad.txt"
    bad_pose.write_text("1 2 3\n")
    with pytest.raises(SimulationError, match="bad.txt:1"):
        simulate(tmp_path / "o", trajectory=bad_pose)
    # a trajectory with every frame: frames=None takes all poses
    (written,) = simulate(tmp_path / "o", frames=None, resolution=(8, 16), trajectory=traj)
    assert len(list((written / "image_2").glob("*.png"))) == 5


def test_overwrite_needs_force_and_sim_yaml_keeps_other_sequences(tmp_path):
    root = tmp_path / "r"
    simulate(root, names=["00"], frames=4, resolution=(8, 16), seed=1)
    simulate(root, names=["01"], frames=4, resolution=(8, 16), seed=2)
    with pytest.raises(SimulationError, match="already exists"):
        simulate(root, names=["01"], frames=4, resolution=(8, 16), seed=3)
    config = yaml.safe_load((root / "sim.yaml").read_text())
    assert sorted(config["sequences"]) == ["00", "01"]
    assert config["sequences"]["00"]["seed"] == 1 and config["sequences"]["01"]["seed"] == 2
    simulate(root, names=["01"], frames=6, resolution=(8, 16), seed=3, force=True)
    assert len(read_kitti(root / "poses" / "01.txt")) == 6
    assert yaml.safe_load((root / "sim.yaml").read_text())["sequences"]["01"]["seed"] == 3


def test_a_rerun_keeps_complete_sequences_and_writes_the_rest(tmp_path, monkeypatch):
    from vsvio.errors import Interrupted
    from vsvio.sim import pipeline

    root = tmp_path / "r"
    args = dict(names=["00", "01", "02"], frames=4, resolution=(8, 16), seed=5)
    real_write = pipeline.write_sequence
    calls = []

    def write_then_interrupt(*a, **k):
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C while sequence 02 is being written
        calls.append(a[1])
        return real_write(*a, **k)

    monkeypatch.setattr(pipeline, "write_sequence", write_then_interrupt)
    with pytest.raises(Interrupted, match="kept the complete sequence.s. 00, 01 in .*; 02 not"):
        simulate(root, **args)
    assert sorted(p.name for p in (root / "sequences").iterdir()) == ["00", "01"]
    first = (root / "sequences/00/image_2/000003.png").stat().st_mtime_ns
    monkeypatch.setattr(pipeline, "write_sequence", real_write)
    written = simulate(root, **args)
    assert [p.name for p in written] == ["02"]  # the rest, and only the rest
    assert (root / "sequences/00/image_2/000003.png").stat().st_mtime_ns == first
    # the resumed set equals one written in a single go, byte for byte
    whole = tmp_path / "whole"
    simulate(whole, **args)
    for sub in ("poses/02.txt", "imus/02.mat", "sequences/02/image_2/000003.png"):
        assert (root / sub).read_bytes() == (whole / sub).read_bytes(), sub
    with pytest.raises(SimulationError, match="already exists and was written with other"):
        simulate(root, **{**args, "seed": 6})


def test_a_trajectory_driven_faster(tmp_path, circle_poses):
    """``speed`` retimes the route: every other pose of a 2x drive is the file's, the
    synthesised gyro turns twice as fast, and sim.yaml records it."""
    frames = 41
    poses = circle_poses(frames, 1.0, 0.02)  # 10 m/s on a circle at 0.2 rad/s
    traj = tmp_path / "c.txt"
    np.savetxt(traj, poses[:, :3].reshape(frames, 12))
    args = dict(frames=None, resolution=(8, 16), trajectory=traj, noise=False)
    simulate(tmp_path / "a", **args)
    simulate(tmp_path / "b", speed=2.0, **args)
    written = read_kitti(tmp_path / "b" / "poses" / "00.txt")
    assert len(written) == 21
    np.testing.assert_allclose(written[2:-2], poses[::2][2:-2], atol=1e-4)
    gyro = [scipy.io.loadmat(tmp_path / r / "imus" / "00.mat")["imu_data_interp"][30:-30, 5]
            for r in ("a", "b")]  # fmt: skip
    assert np.median(np.abs(gyro[0])) == pytest.approx(0.2, rel=0.02)
    assert np.median(np.abs(gyro[1])) == pytest.approx(0.4, rel=0.02)
    assert yaml.safe_load((tmp_path / "b" / "sim.yaml").read_text())["trajectory_speed"] == 2.0
    assert "trajectory_speed" not in yaml.safe_load((tmp_path / "a" / "sim.yaml").read_text())
    with pytest.raises(SimulationError, match="cannot be replayed faster"):
        simulate(tmp_path / "c", speed=2.0, imu=tmp_path / "x.mat", **args)
    with pytest.raises(SimulationError, match="speed must lie in 0.25..4"):
        simulate(tmp_path / "c", speed=8.0, **args)
    assert not (tmp_path / "c").exists()
