"""The default thread count of run and evaluate: from the model's size and the machine."""

from __future__ import annotations

import torch

from vsvio.model import build_model, save_checkpoint
from vsvio.threads import SMALL_MODEL_PARAMETERS, auto_threads, estimated_parameters


def test_small_models_stream_on_one_thread_whatever_the_machine():
    for cpus, load in ((2, 0.0), (16, 0.5), (64, 3.0)):
        threads, reason = auto_threads(500_000, cpus, load)
        assert threads == 1 and "small model (0.5 M parameters)" in reason


def test_large_models_get_the_cores_the_load_leaves_free():
    big = 4 * SMALL_MODEL_PARAMETERS
    assert auto_threads(big, 16, 0.2)[0] == 16
    assert auto_threads(big, 16, 5.7)[0] == 11
    assert auto_threads(big, 2, 9.0)[0] == 1  # a saturated machine: one, never zero
    assert "16 core(s), load 5.7" in auto_threads(big, 16, 5.7)[1]


def test_parameters_are_estimated_from_the_file_size(tmp_path):
    model = build_model("tiny")
    path = save_checkpoint(tmp_path / "tiny.pt", model)
    true = sum(p.numel() for p in model.parameters())
    estimate = estimated_parameters([path])
    assert 0.9 * true < estimate < 1.3 * true  # plus buffers and the pickle's framing
    assert estimate < SMALL_MODEL_PARAMETERS
    assert estimated_parameters([path, path.with_name("absent.pt")]) == estimate


def test_run_says_what_it_picked(tmp_path, capsys):
    from vsvio.cli import main
    from vsvio.sim import simulate

    simulate(tmp_path / "sim", names=["00"], frames=6, resolution=(64, 208), seed=1)
    before = torch.get_num_threads()
    try:
        argv = ["run", "--checkpoint", "sim-tiny-full", "--data", str(tmp_path / "sim"),
                "--sequence", "00", "--no-plots"]  # fmt: skip
        assert main([*argv, "--out", str(tmp_path / "run")]) == 0
        err = capsys.readouterr().err
        assert "threads: 1 (a small model (" in err and "--threads N to choose" in err
        assert torch.get_num_threads() == 1
        torch.set_num_threads(before)
        assert main([*argv, "--out", str(tmp_path / "run2"), "--threads", "2"]) == 0
        assert "threads:" not in capsys.readouterr().err  # asked for: nothing to say
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
