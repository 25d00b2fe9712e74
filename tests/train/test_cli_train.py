"""``vsvio train`` options a newcomer meets: the encoder start, ``--threads``, resume wording."""

from __future__ import annotations

import pytest
import torch
import yaml

from vsvio.cli import main
from vsvio.config import load_config
from vsvio.model import build_model, load_flownet
from vsvio.model.zoo import resolve_checkpoint, shipped_models

# One step per stage: the options' effect, not the training, is under test.
SHORT = ["train.batch_size=2", "train.max_steps_per_epoch=1", "train.stages.warmup.epochs=1",
         "train.stages.joint.epochs=1", "train.stages.finetune.epochs=0",
         "data.val_sequences=[]"]  # fmt: skip


@pytest.fixture(autouse=True)
def _restore_logging(restore_vsvio_logging):
    """Every test here runs the CLI, which installs a log handler (tests/conftest.py)."""


def _train(sim_root, cache_dir, run, *extra: str) -> int:
    sets = [x for item in [*SHORT, f"data.cache_dir={cache_dir}"] for x in ("--set", item)]
    argv = ["train", "--data", str(sim_root), "--train-seqs", "00", "--out", str(run)]
    return main([*argv, "--no-progress", *sets, *extra])


def test_the_tiny_preset_starts_from_the_shipped_flow_pretrained_encoder():
    """As the paper starts from FlowNet-S: ``train.flownet`` names the shipped encoder."""
    cfg = load_config("tiny")
    assert cfg.train.flownet == "sim-tiny-flownet"
    assert shipped_models()["sim-tiny-flownet"].kind == "flownet"
    assert resolve_checkpoint(cfg.train.flownet).is_file()
    model = build_model("tiny")
    load_flownet(cfg.train.flownet, model)
    shipped = torch.load(resolve_checkpoint(cfg.train.flownet), weights_only=True)["state_dict"]
    conv = next(k for k in shipped if k.endswith("weight") and k.startswith("conv1"))
    encoder = model.visual_encoder.state_dict()
    assert torch.equal(encoder[conv], shipped[conv])
    assert load_config("paper").train.flownet is None  # the paper's file is the user's to give


def test_from_scratch_and_threads_reach_the_saved_config(sim_root, cache_dir, tmp_path):
    before = torch.get_num_threads()
    run = tmp_path / "run"
    assert _train(sim_root, cache_dir, run, "--from-scratch", "--threads", "1") == 0
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["train"]["flownet"] is None and saved["train"]["threads"] == 1
    assert "visual encoder initialised" not in (run / "train.log").read_text()
    assert torch.get_num_threads() == before  # the trainer puts the process's threads back


def test_a_resumed_run_does_not_say_that_the_encoder_was_initialised(sim_root, cache_dir, tmp_path):
    run = tmp_path / "run"
    assert _train(sim_root, cache_dir, run) == 0
    log = (run / "train.log").read_text()
    assert "visual encoder initialised from sim-tiny-flownet" in log
    # as if stopped after the warm-up: the checkpoint of epoch 1 becomes last.pt
    (run / "warmup.pt").replace(run / "last.pt")
    (run / "train.log").unlink()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    log = (run / "train.log").read_text()
    assert "visual encoder initialised" not in log
    assert f"weights, optimiser and random state from {run / 'last.pt'}" in log


def test_keep_every_keeps_an_end_of_epoch_checkpoint_every_k_epochs(sim_root, cache_dir, tmp_path):
    """``train.keep_every=2`` over 3 epochs keeps epoch002.pt, a checkpoint of epoch 2."""
    run = tmp_path / "run"
    extra = ["--set", "train.stages.joint.epochs=2", "--set", "train.keep_every=2"]
    assert _train(sim_root, cache_dir, run, *extra) == 0
    kept = sorted(p.name for p in run.glob("epoch*.pt"))
    assert kept == ["epoch002.pt"]
    kept, last = (torch.load(run / name, weights_only=True) for name in ("epoch002.pt", "last.pt"))
    assert kept["trainer"]["epoch"] == 2 and last["trainer"]["epoch"] == 3
    assert any(not torch.equal(w, last["state_dict"][k]) for k, w in kept["state_dict"].items())


def test_keep_every_below_one_is_refused(sim_root, cache_dir, tmp_path):
    assert _train(sim_root, cache_dir, tmp_path / "run", "--set", "train.keep_every=0") == 2
