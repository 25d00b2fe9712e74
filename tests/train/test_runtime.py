"""Mixed-precision choice, the optimiser's parameter groups, the policy freeze."""

from __future__ import annotations

import pytest
import torch

from vsvio.config import load_config
from vsvio.errors import TrainingError
from vsvio.model import build_model
from vsvio.train.runtime import amp_dtype, build_optimizer, set_lr, set_policy_trainable

CPU = torch.device("cpu")


def test_amp_modes_on_cpu():
    assert amp_dtype("off", CPU) is None
    assert amp_dtype("bf16", CPU) is torch.bfloat16
    assert amp_dtype("auto", CPU) in (None, torch.bfloat16)
    with pytest.raises(TrainingError, match="CUDA"):
        amp_dtype("fp16", CPU)


def test_policy_group_gets_its_lr_scale_and_can_be_frozen():
    cfg = load_config("tiny", ["train.optimizer.policy_lr_scale=10"])
    model = build_model("tiny")
    optimizer = build_optimizer(model, cfg)
    set_lr(optimizer, 1e-3)
    rest, policy = optimizer.param_groups
    assert rest["lr"] == pytest.approx(1e-3) and policy["lr"] == pytest.approx(1e-2)
    assert {id(p) for p in policy["params"]} == {id(p) for p in model.policy.parameters()}
    n_params = len(list(model.parameters()))
    assert len(rest["params"]) + len(policy["params"]) == n_params
    set_policy_trainable(model, False)
    assert not any(p.requires_grad for p in model.policy.parameters())
    assert all(p.requires_grad for p in model.visual_encoder.parameters())
