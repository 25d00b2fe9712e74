"""``--engine`` / ``--dtype``: one vocabulary, the same engine for the same words in
``vsvio run``, ``evaluate`` and ``bench``, and one line for a combination that does not
exist."""

from __future__ import annotations

import numpy as np
import pytest

from vsvio.cli import main
from vsvio.engine.choice import EngineChoice, choose_engine
from vsvio.errors import VSVIOError
from vsvio.model import build_model, save_checkpoint

WORDS = [("reference", "fp32"), ("reference", "auto"), ("fast", "fp32"), ("fast", "auto"),
         ("onnx", "fp32"), ("onnx", "auto")]  # fmt: skip


class _Built(VSVIOError):
    """Raised by the recording build: the engine is known, the run can stop."""


@pytest.fixture(scope="module")
def tiny_drive(tmp_path_factory):
    """A tiny checkpoint and a 4-frame KITTI-layout drive."""
    from vsvio.sim.writer import write_sequence

    root = tmp_path_factory.mktemp("choice")
    model = build_model("tiny").eval()
    save_checkpoint(root / "tiny.pt", model)
    h, w = model.config.image_size
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(4)]
    poses = np.repeat(np.eye(4)[None], 4, axis=0)
    poses[:, 2, 3] = np.arange(4.0)
    imu = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (31, 1))
    calib = {f"P{i}": np.hstack([np.eye(3), np.zeros((3, 1))]) for i in range(4)}
    write_sequence(root / "data", "00", images, poses, imu, np.arange(4) * 0.1, calib)
    return root / "tiny.pt", root / "data"


def _engine_of(argv: list[str], monkeypatch, capsys) -> tuple[str, str]:
    """The (engine, dtype) a command builds (every engine is built by EngineChoice.build)."""
    seen = []

    def record(choice, model, device="cpu", threads=None):
        seen.append((choice.engine, choice.dtype))
        raise _Built("built")

    monkeypatch.setattr(EngineChoice, "build", record)
    assert main(argv) == 2
    assert "built" in capsys.readouterr().err
    assert len(seen) == 1
    return seen[0]


@pytest.mark.parametrize("engine, dtype", WORDS)
def test_run_evaluate_and_bench_build_the_same_engine_for_the_same_words(
    engine, dtype, tiny_drive, tmp_path, monkeypatch, capsys
):
    checkpoint, data = tiny_drive
    words = ["--engine", engine, "--dtype", dtype]
    commands = {
        "run": ["run", "--checkpoint", str(checkpoint), "--data", str(data), "--sequence",
                "00", "--selection", "full", "--out", str(tmp_path / "run"), "--no-plots",
                *words],
        "evaluate": ["evaluate", "--data", str(data), "--sequences", "00", "--method",
                     f"m={checkpoint}:full", "--seeds", "1", "--out", str(tmp_path / "ev"),
                     "--no-plots", "--no-matched", *words],
        "bench": ["bench", "--preset", str(checkpoint), "--frames", "2", "--threads", "1",
                  *words],
    }  # fmt: skip
    built = {name: _engine_of(argv, monkeypatch, capsys) for name, argv in commands.items()}
    expected = (engine, choose_engine(engine, dtype).dtype)
    assert built == dict.fromkeys(commands, expected)


@pytest.mark.parametrize(
    "engine, dtype, message",
    [
        ("reference", "bf16", "the reference engine runs fp32; bf16 needs --engine fast"),
        ("reference", "int8", "int8 needs --engine onnx"),
        ("fast", "int8", "the fast engine runs fp32 or bf16; int8 needs --engine onnx"),
        ("onnx", "bf16", "the onnx engine runs fp32 or int8; bf16 needs --engine fast"),
        ("torch", "fp32", "--engine 'torch': choose one of reference, fast, onnx"),
        ("fast", "fp16", "--dtype 'fp16': choose one of fp32, bf16, int8, auto"),
    ],
)
def test_a_combination_no_engine_computes_is_one_clear_line(
    engine, dtype, message, tiny_drive, tmp_path, capsys
):
    with pytest.raises(VSVIOError, match=message.replace("(", r"\(")):
        choose_engine(engine, dtype)
    checkpoint, data = tiny_drive
    argv = ["run", "--checkpoint", str(checkpoint), "--data", str(data), "--sequence", "00",
            "--out", str(tmp_path / "run"), "--engine", engine, "--dtype", dtype]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_calibration_belongs_to_int8_only():
    with pytest.raises(VSVIOError, match="only --dtype int8 is calibrated"):
        choose_engine("onnx", "fp32", calibration="data:00")
    assert choose_engine("onnx", "int8", calibration="data:00").calibration == "data:00"
