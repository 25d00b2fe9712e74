"""The run folder's checks (vsvio.train.checkpoints)."""

from __future__ import annotations

import yaml

from vsvio.config import load_config, to_yaml
from vsvio.train.checkpoints import CONFIG_FILE, check_run_dir


def test_a_run_saved_before_a_new_option_still_resumes(tmp_path):
    cfg = load_config("tiny")
    saved = to_yaml(cfg)
    older = "".join(line for line in saved.splitlines(keepends=True)
                    if not line.strip().startswith("ema_decay:"))  # fmt: skip
    assert older != saved  # the option's line is gone, as in a folder written before it
    (tmp_path / CONFIG_FILE).write_text(older, encoding="utf-8")
    assert check_run_dir(tmp_path, cfg, resume=True) is None
    changed = load_config("tiny", ["train.seed=5"])
    assert "differs" in check_run_dir(tmp_path, changed, resume=True)


def test_a_flow_pretraining_run_compares_through_its_own_schema(tmp_path):
    from vsvio.flow.config import load_flow_config

    cfg = load_flow_config("tiny")
    (tmp_path / CONFIG_FILE).write_text(to_yaml(cfg), encoding="utf-8")
    assert check_run_dir(tmp_path, cfg, resume=True) is None
    saved = yaml.safe_load(to_yaml(cfg))
    saved["train"]["no_such_key"] = 1  # written by a version with an option this one lacks
    (tmp_path / CONFIG_FILE).write_text(yaml.safe_dump(saved), encoding="utf-8")
    assert "no_such_key" in check_run_dir(tmp_path, cfg, resume=True)


def test_a_checkpoint_saved_before_a_new_model_field_still_loads(tmp_path):
    import pytest
    import torch

    from vsvio.errors import TrainingError
    from vsvio.model import build_model
    from vsvio.model.checkpoint import checkpoint_dict
    from vsvio.train.checkpoints import load_training_checkpoint

    model = build_model("tiny")
    optimizer = torch.optim.Adam(model.parameters())
    scaler = torch.amp.GradScaler("cpu", enabled=False)
    ckpt = checkpoint_dict(model, {"optimizer": optimizer.state_dict(),
                                   "trainer": {"epoch": 1}})  # fmt: skip
    del ckpt["model_config"]["policy_correction"]  # as written before the field existed
    torch.save(ckpt, tmp_path / "old.pt")
    state = load_training_checkpoint(tmp_path / "old.pt", model, optimizer, scaler)
    assert state.epoch == 1
    ckpt["model_config"]["lstm_hidden"] = 8  # a real difference still refuses
    torch.save(ckpt, tmp_path / "other.pt")
    with pytest.raises(TrainingError, match="other.pt: its model config differs"):
        load_training_checkpoint(tmp_path / "other.pt", model, optimizer, scaler)
