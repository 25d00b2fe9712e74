"""The policy network's normalisation choice."""

from __future__ import annotations

import pytest
import torch

from vsvio.model.policy import Policy, vision_probability


@pytest.mark.parametrize("norm", ["batch", "layer"])
def test_policy_norm_choice_keeps_the_original_layout(norm):
    policy = Policy(8, 16, (12, 4), norm=norm)
    names = [n for n, _ in policy.named_parameters()]
    assert names == [f"net.{i}.{p}" for i in (0, 2, 3, 5, 6) for p in ("weight", "bias")]


def test_layer_norm_policy_agrees_between_training_and_inference():
    # BatchNorm normalises by the batch in training and by running statistics at inference;
    # with a batch whose rows share an offset the two disagree. LayerNorm does not.
    torch.manual_seed(0)
    fi, h = torch.randn(8, 8) + 3.0, torch.randn(8, 16)
    probs = {}
    for norm in ("batch", "layer"):
        policy = Policy(8, 16, (12, 4), norm=norm)
        policy.train()
        train_p = vision_probability(policy(fi, h))
        policy.eval()
        probs[norm] = (train_p - vision_probability(policy(fi, h))).abs().max().item()
    assert probs["layer"] < 1e-6 < probs["batch"]
