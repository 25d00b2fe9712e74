"""``vsvio run --rerun FILE.rrd``: the recording read back, and the missing extra refused."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from vsvio.cli import main


def test_without_rerun_sdk_the_option_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)  # as if not installed
    argv = ["run", "--checkpoint", "sim-tiny-full", "--data", str(tmp_path / "nowhere"),
            "--sequence", "00", "--out", str(tmp_path / "run"),
            "--rerun", str(tmp_path / "r.rrd")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert 'error: --rerun needs the optional rerun-sdk: pip install -e ".[rerun]"' in err
    assert not list(tmp_path.iterdir())


def _column(path, entity: str, column: str) -> tuple[list[int], list]:
    from rerun.chunk import RrdReader

    frames, values = [], []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            if "frame" in batch.schema.names:
                frames += batch.column("frame").to_pylist()
            values += batch.column(column).to_pylist()
    return frames, values


def test_the_recording_holds_each_frame_the_decisions_p_and_both_paths(tmp_path, capsys):
    pytest.importorskip("rerun.chunk", reason="rerun-sdk is an optional extra ([rerun])")
    from vsvio.data.kitti import KITTIOdometry
    from vsvio.sim import simulate

    simulate(tmp_path / "sim", names=["00"], frames=12, resolution=(64, 208), seed=2)
    rrd = tmp_path / "run00.rrd"
    argv = ["run", "--checkpoint", "sim-tiny-adaptive", "--data", str(tmp_path / "sim"),
            "--sequence", "00", "--out", str(tmp_path / "run"), "--no-plots",
            "--rerun", str(rrd)]  # fmt: skip
    assert main(argv) == 0
    decisions = np.genfromtxt(tmp_path / "run" / "00_decisions.csv", delimiter=",", skip_header=1)
    frames, used = _column(rrd, "/policy/used_visual", "Scalars:scalars")
    assert frames == list(range(1, 12)) and [u[0] for u in used] == decisions[:, 1].tolist()
    frames, p = _column(rrd, "/policy/p_visual", "Scalars:scalars")
    has_p = np.isfinite(decisions[:, 2])  # no p where the policy did not decide
    assert frames == decisions[has_p, 0].astype(int).tolist()
    np.testing.assert_allclose([x[0] for x in p], decisions[has_p, 2], atol=1e-6)
    frames, _ = _column(rrd, "/camera/image", "Image:buffer")
    assert frames == list(range(12))
    pred = np.loadtxt(tmp_path / "run" / "00_pred.txt").reshape(-1, 3, 4)[:, :, 3]
    _, est = _column(rrd, "/world/estimate", "Points3D:positions")
    np.testing.assert_allclose(np.array([e[0] for e in est]), pred, atol=1e-5)
    truth = KITTIOdometry(tmp_path / "sim")["00"].poses[:, :3, 3]
    _, path = _column(rrd, "/world/ground_truth_path", "LineStrips3D:strips")
    np.testing.assert_allclose(np.array(path[0][0]), truth, atol=1e-5)
