"""The paper's initialisation (vsvio.model.init) against its definition, layer by layer."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from vsvio.config import load_config
from vsvio.errors import ConfigError
from vsvio.model import build_model
from vsvio.model.init import paper_init


def test_every_layer_starts_as_the_paper_says():
    torch.manual_seed(0)
    model = paper_init(build_model("paper", device="meta").to_empty(device="cpu"))
    first = model.visual_encoder.conv1[0].weight  # 64 × 6 × 7 × 7: fan-in 294
    fan_in = first[0].numel()
    assert float(first.detach().std()) == pytest.approx(math.sqrt(2 / fan_in), rel=0.05)
    rnn = model.pose_net.rnn
    hidden = rnn.hidden_size
    assert float(rnn.weight_hh_l0.detach().std()) == pytest.approx(math.sqrt(2 / hidden), rel=0.05)
    for layer in range(rnn.num_layers):
        total = getattr(rnn, f"bias_ih_l{layer}") + getattr(rnn, f"bias_hh_l{layer}")
        gates = total.view(4, hidden)  # input, forget, cell, output
        assert torch.equal(gates[1], torch.ones(hidden))
        assert not gates[[0, 2, 3]].any()
    for module in model.modules():
        if isinstance(module, nn.Conv1d | nn.Conv2d | nn.Linear) and module.bias is not None:
            assert not module.bias.any()
        if isinstance(module, nn.BatchNorm1d | nn.BatchNorm2d | nn.LayerNorm):
            assert bool((module.weight == 1).all()) and not module.bias.any()


def test_torchs_default_is_narrower_which_is_what_the_option_changes():
    torch.manual_seed(0)
    model = build_model("tiny")
    before = float(model.policy.net[0].weight.detach().std())
    fan_in = model.policy.net[0].weight.shape[1]
    assert before == pytest.approx(1 / math.sqrt(3 * fan_in), rel=0.1)
    assert float(paper_init(model).policy.net[0].weight.detach().std()) == pytest.approx(
        math.sqrt(2 / fan_in), rel=0.1
    )


def test_the_config_names_the_choices():
    assert load_config("tiny", ["train.init=paper"]).train.init == "paper"
    with pytest.raises(ConfigError, match="train.init: must be one of torch, paper"):
        load_config("tiny", ["train.init=xavier"])
