"""The camera check: blank and frozen frames, and the stale gap after them."""

from __future__ import annotations

import numpy as np
import torch

from vsvio.camera_check import BLANK_STD, CameraCheck, frame_fault, grid_of
from vsvio.data.sequence import Sequence
from vsvio.evaluate.degrade import DegradedSequence, parse_fault


def textured(seed: int, shape=(3, 16, 24)) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8))


def test_frame_fault_kinds():
    frame = grid_of(textured(0))
    assert frame_fault(frame, None) is None
    assert frame_fault(frame, grid_of(textured(1))) is None
    assert frame_fault(grid_of(torch.zeros(3, 16, 24, dtype=torch.uint8)), None) == "blank"
    white = torch.full((3, 16, 24), 255, dtype=torch.uint8)
    assert frame_fault(grid_of(white), frame) == "blank"
    assert frame_fault(grid_of(textured(0)), frame) == "frozen"  # equal content, new tensor


def test_the_grid_is_small_at_any_size():
    for shape in ((3, 16, 24), (3, 64, 208), (3, 256, 512), (3, 1080, 1920)):
        assert grid_of(textured(0, shape)).numel() <= 3 * 32 * 64


def test_low_contrast_is_not_blank():
    # a dark frame (brightness 0.1 of a textured one) still shows texture
    dark = (textured(2).float() * 0.1).to(torch.uint8)
    assert float(dark.float().std()) > BLANK_STD
    assert frame_fault(grid_of(dark), None) is None


def faults_of(frames) -> list:
    check = CameraCheck()
    return [check.push(f) for f in frames][1:], check.faults


def test_a_frozen_stretch_and_the_gap_after_it():
    a, b, c, d = (textured(s) for s in range(4))
    faults, count = faults_of([a, b, b, b, c, d])
    # b repeated twice; the gap b -> c spans the frozen stretch's motion; c -> d is healthy
    assert faults == [None, "frozen", "frozen", "stale", None]
    assert count == 3


def test_a_blackout_and_the_gap_after_it():
    black = torch.zeros(3, 16, 24, dtype=torch.uint8)
    a, b, c = (textured(s) for s in range(3))
    faults, count = faults_of([a, black, black, b, c])
    assert faults == ["blank", "blank", "stale", None]
    assert count == 3


def test_a_blank_first_frame_makes_the_first_gap_stale():
    faults, _ = faults_of([torch.zeros(3, 16, 24, dtype=torch.uint8), textured(0), textured(1)])
    assert faults == ["stale", None]


def test_a_refilled_buffer_is_not_frozen():
    # a driver that writes every frame into the same buffer
    buffer = textured(0)
    check = CameraCheck()
    out = []
    for seed in range(5):
        buffer.copy_(textured(seed))
        out.append(check.push(buffer))
    assert out == [None] * 5


def textured_sequence(n: int = 9) -> Sequence:
    rng = np.random.default_rng(3)
    imu = rng.normal(size=(10 * (n - 1) + 1, 6))
    paths = [f"/nonexistent/{k:06d}.png" for k in range(n)]
    seq = Sequence("07", paths, imu, 0.1 * np.arange(n), np.repeat(np.eye(4)[None], n, 0))
    images = [textured(k).numpy().transpose(1, 2, 0) for k in range(n)]
    seq.load_image = lambda k: images[k]  # type: ignore[method-assign]
    return seq


def test_the_degrade_faults_are_caught():
    """``--degrade blackout`` and ``freeze`` frames, as evaluation streams them."""
    for spec, kind in (("blackout@3-5", "blank"), ("freeze@3-5", "frozen")):
        degraded = DegradedSequence(textured_sequence(), [parse_fault(spec)], seed=0)
        frames = [torch.from_numpy(np.ascontiguousarray(f.image.transpose(2, 0, 1)))
                  for f in degraded.frames()]  # fmt: skip
        faults, _ = faults_of(frames)
        assert faults[:2] == [None, None]  # gaps 0→1, 1→2
        assert faults[2:5] == [kind] * 3  # the gaps that end at frames 3, 4, 5
        assert faults[5] == "stale" and all(f is None for f in faults[6:])


def test_evaluation_streams_a_blackout_blind(caplog):
    """Through ``run_sequence`` (what ``vsvio evaluate --degrade`` runs): ``full`` skips the
    encoder on the black gaps and the one after them, and the log says so."""
    from vsvio.evaluate.stream import run_sequence
    from vsvio.model import build_model

    torch.manual_seed(0)
    model = build_model("tiny", image_size=(32, 64)).eval()
    degraded = DegradedSequence(textured_sequence(), [parse_fault("blackout@3-5")], seed=0)
    with caplog.at_level("INFO", logger="vsvio.evaluate.stream"):
        run = run_sequence(model, degraded, "full")
    assert run.decisions.tolist() == [1, 1, 0, 0, 0, 0, 1, 1]
    assert "took 4 of 8 gaps blind" in caplog.text and run.camera_faults == 4
