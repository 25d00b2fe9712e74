"""Mixed-precision choice, the optimiser's parameter groups, the policy freeze."""

from __future__ import annotations

from pathlib import Path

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
    with pytest.raises(TrainingError, match="CUDA"):
        amp_dtype("fp16", CPU)


@pytest.mark.parametrize(
    ("avx512_bf16", "amx", "expected"),
    [(False, False, None), (True, False, torch.bfloat16), (False, True, torch.bfloat16)],
)
def test_auto_amp_follows_the_cpu_features(monkeypatch, avx512_bf16, amx, expected):
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx, raising=False)
    assert amp_dtype("auto", CPU) is expected


def test_auto_amp_matches_this_machines_cpu_flags():
    """The kernel's own list of CPU features, not torch's probes, says what auto must pick."""
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.exists():
        pytest.skip("no /proc/cpuinfo on this system")
    flags = set(cpuinfo.read_text().split())
    native = bool({"avx512_bf16", "amx_tile"} & flags)
    assert amp_dtype("auto", CPU) is (torch.bfloat16 if native else None)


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
