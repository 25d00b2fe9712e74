"""Inertial dropout: whole windows zeroed at the asked share, only while training."""

from __future__ import annotations

import pytest
import torch

from vsvio.config import load_config
from vsvio.errors import ConfigError, TrainingError
from vsvio.model import build_model
from vsvio.train.inertial_dropout import add_inertial_dropout, inertial_dropout_hook


def test_a_window_is_kept_or_zeroed_whole_at_the_share():
    module = torch.nn.Identity().train()
    hook = inertial_dropout_hook(0.3)
    torch.manual_seed(0)
    out = hook(module, (), torch.ones(4000, 10, 8))
    per_window = out.flatten(1)
    kept = per_window.all(dim=1)
    assert bool((kept | (per_window == 0).all(dim=1)).all())  # all or nothing per window
    assert 1 - kept.float().mean().item() == pytest.approx(0.3, abs=0.03)


def test_no_dropout_in_eval_mode_without_gradients_or_at_zero():
    x = torch.ones(8, 3, 4)
    assert inertial_dropout_hook(0.5)(torch.nn.Identity().eval(), (), x) is None
    with torch.no_grad():  # the burn-in gaps
        assert inertial_dropout_hook(0.5)(torch.nn.Identity().train(), (), x) is None
    assert inertial_dropout_hook(0.0)(torch.nn.Identity().train(), (), x) is None
    with pytest.raises(TrainingError, match="inertial_dropout"):
        inertial_dropout_hook(1.0)


def test_a_dropped_window_is_the_model_without_its_inertial_feature():
    torch.manual_seed(0)
    model = build_model("tiny").train()
    h, w = model.config.image_size
    images, imu = torch.randn(2, 4, 3, h, w) * 0.2, torch.randn(2, 31, 6)
    zero = model.inertial_encoder.register_forward_hook(lambda m, i, o: torch.zeros_like(o))
    without = model(images, imu, selection="full").poses
    zero.remove()
    handle = add_inertial_dropout(model, 1.0 - 1e-9)  # every window dropped
    dropped = model(images, imu, selection="full").poses
    handle.remove()
    torch.testing.assert_close(dropped, without, rtol=0, atol=0)
    assert not torch.equal(model(images, imu, selection="full").poses, without)


def test_the_config_refuses_a_share_outside_zero_one():
    assert load_config("tiny", ["train.inertial_dropout=0.5"]).train.inertial_dropout == 0.5
    with pytest.raises(ConfigError, match="inertial_dropout"):
        load_config("tiny", ["train.inertial_dropout=1.0"])
