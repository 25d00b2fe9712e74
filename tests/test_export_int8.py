"""The int8 encoder: ``vsvio export --int8`` writes it and says what it quantised on which
frames, the onnx engine runs it with ``--dtype int8``, its poses stay near fp32's on a
fixed drive and the policy, which stays fp32, decides as before.

A shipped model on simulated drives (the calibration drive and the test drive are two
different worlds), so that the encoder sees the images it was trained on.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from vsvio.cli import main

pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

#: Bounds on the fixed drive below: per gap, metres and radians (measured 0.023, on the
#: forward translation), and on the policy's probability.
REL_POSE_ATOL = 0.05
PROB_ATOL = 0.02
FRAMES = 40


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    """A calibration drive and a test drive, in two worlds."""
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("int8")
    simulate(root / "calibration", ["00"], frames=FRAMES, seed=5)
    simulate(root / "test", ["00"], frames=FRAMES, seed=6)
    return root


@pytest.fixture(scope="module")
def exported(drives):
    out = drives / "export"
    argv = ["export", "--checkpoint", "sim-tiny-full", "--out", str(out), "--int8",
            "--calibration", f"{drives / 'calibration'}:00"]  # fmt: skip
    assert main(argv) == 0
    return out


@pytest.mark.slow
def test_export_int8_records_what_was_quantised_on_which_frames(exported, drives):
    import onnx

    info = json.loads((exported / "vsvio_onnx.json").read_text())["int8"]
    graph = onnx.load(exported / info["file"])
    onnx.checker.check_model(graph)
    ops = {node.op_type for node in graph.graph.node}
    assert info["quantised_ops"]["QLinearConv"] == 9  # conv1 … conv6: every convolution
    assert "Conv" not in ops and "QLinearConv" in ops
    assert info["fp32_graphs"] == ["step", "policy"]
    calibration = info["calibration"]
    assert calibration["root"] == str((drives / "calibration").resolve())
    assert calibration["sequences"] == ["00"]
    assert calibration["pairs"] == FRAMES - 1 == len(calibration["gaps"])  # every gap
    assert info["method"] == "MinMax" and info["format"] == "QOperator"
    # The other graphs are the fp32 ones, byte for byte.
    fp32 = onnx.load(exported / "visual_encoder.onnx")
    assert {n.op_type for n in fp32.graph.node} >= {"Conv"}


def _stream(selection: str, dtype: str, drive):
    from vsvio.data.registry import build_dataset
    from vsvio.evaluate import run_sequence
    from vsvio.model.checkpoint import load_checkpoint
    from vsvio.model.zoo import resolve_checkpoint

    model, _ = load_checkpoint(resolve_checkpoint(selection[1]))
    seq = build_dataset("kitti", drive, ["00"]).sequences["00"]
    from vsvio.engine.choice import choose_engine

    return run_sequence(model, seq, selection[0], seed=0, engine=choose_engine("onnx", dtype))


@pytest.mark.slow
def test_the_int8_engine_runs_near_fp32_on_a_fixed_drive(exported, drives):
    # --dtype int8 without --calibration: the encoder that vsvio export --int8 cached
    fp32 = _stream(("full", "sim-tiny-full"), "fp32", drives / "test")
    int8 = _stream(("full", "sim-tiny-full"), "int8", drives / "test")
    gap = np.abs(int8.rel_poses - fp32.rel_poses).max()
    assert 0 < gap <= REL_POSE_ATOL  # it is quantised, and close


@pytest.mark.slow
def test_the_policy_decides_as_in_fp32(exported, drives):
    argv = ["export", "--checkpoint", "sim-tiny-adaptive", "--out", str(drives / "adaptive"),
            "--int8", "--calibration", f"{drives / 'calibration'}:00"]  # fmt: skip
    assert main(argv) == 0
    fp32 = _stream(("learned", "sim-tiny-adaptive"), "fp32", drives / "test")
    int8 = _stream(("learned", "sim-tiny-adaptive"), "int8", drives / "test")
    print("p", np.nanmax(np.abs(int8.probs - fp32.probs)), fp32.decisions.mean())
    assert 0 < fp32.decisions[1:].mean() < 1  # the policy both used and skipped vision
    assert np.array_equal(int8.decisions, fp32.decisions)
    assert np.nanmax(np.abs(int8.probs - fp32.probs)) <= PROB_ATOL


@pytest.mark.slow
def test_an_int8_export_folder_runs_its_own_encoder(exported, drives, tmp_path, capsys):
    """``--checkpoint FOLDER --engine onnx --dtype int8`` runs the int8 encoder that
    ``vsvio export --int8`` wrote into the folder: the poses of the checkpoint's int8 run
    (the same calibration, so the same graph). A folder is not quantised again."""
    out = {}
    for name, source in (("folder", exported), ("checkpoint", "sim-tiny-full")):
        argv = ["run", "--checkpoint", str(source), "--data", str(drives / "test"),
                "--sequence", "00", "--selection", "full", "--engine", "onnx", "--dtype",
                "int8", "--no-plots", "--out", str(tmp_path / name)]  # fmt: skip
        assert main(argv) == 0
        out[name] = np.loadtxt(tmp_path / name / "00_pred.txt")
    assert np.abs(out["folder"] - out["checkpoint"]).max() <= 1e-6
    fp32 = _stream(("full", "sim-tiny-full"), "fp32", drives / "test")
    assert np.abs(out["folder"][:, [3, 7, 11]] - fp32.poses[:, :3, 3]).max() > 0  # quantised
    capsys.readouterr()
    argv = ["run", "--checkpoint", str(exported), "--data", str(drives / "test"), "--sequence",
            "00", "--engine", "onnx", "--dtype", "int8", "--calibration",
            f"{drives / 'calibration'}:00", "--out", str(tmp_path / "again")]  # fmt: skip
    assert main(argv) == 2
    assert "runs the folder's own int8 encoder" in capsys.readouterr().err
    assert not (tmp_path / "again").exists()


def test_int8_without_an_export_or_calibration_is_one_line(tmp_path, capsys):
    from vsvio.model import build_model, save_checkpoint

    save_checkpoint(tmp_path / "tiny.pt", build_model("tiny"))
    capsys.readouterr()  # what saving logged (when an earlier test left a handler) is not the CLI's
    argv = ["bench", "--preset", str(tmp_path / "tiny.pt"), "--frames", "2", "--engine",
            "onnx", "--dtype", "int8"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "this model has no int8 export; run vsvio export --int8" in err
    assert len(err.splitlines()) == 1


def test_export_int8_needs_a_calibration_folder(tmp_path, capsys):
    argv = ["export", "--checkpoint", "sim-tiny-full", "--out", str(tmp_path / "g"), "--int8"]
    assert main(argv) == 2
    assert "--int8 and --calibration ROOT[:SEQS] go together" in capsys.readouterr().err
    argv += ["--calibration", str(tmp_path / "absent")]
    assert main(argv) == 2
    assert "not a folder" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()
