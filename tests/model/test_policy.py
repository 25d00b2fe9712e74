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


def test_standardize_sets_its_statistics_from_the_first_batch_and_keeps_train_equal_eval():
    torch.manual_seed(1)
    policy = Policy(8, 16, (12, 4), norm="layer", standardize=True)
    fi, h = torch.randn(32, 8) * 3 + 2, torch.randn(32, 16) * 0.02 - 0.5
    policy.train()
    train_p = vision_probability(policy(fi, h))
    x = torch.cat([fi, h], -1)
    norm = policy.input_norm
    assert torch.allclose(norm.running_mean, x.mean(0), atol=1e-6)
    assert torch.allclose(norm.running_var, x.var(0, unbiased=False), atol=1e-6)
    policy.eval()
    # every feature, the small-spread LSTM ones included, comes out with unit spread
    assert torch.allclose(norm(x).std(0, unbiased=False), torch.ones(24), atol=5e-3)
    assert torch.allclose(train_p, vision_probability(policy(fi, h)), atol=1e-6)


def test_standardize_moves_slowly_after_the_first_batch_and_ignores_single_rows():
    norm = Policy(2, 2, (4, 4), norm="layer", standardize=True).input_norm.train()
    norm(torch.zeros(4, 4))
    norm(torch.full((4, 4), 100.0))  # momentum 0.01: the mean moves by 1
    assert torch.allclose(norm.running_mean, torch.ones(4))
    before = norm.running_var.clone()
    norm(torch.full((1, 4), 1e6))  # one row: no update
    assert torch.equal(norm.running_var, before) and int(norm.batches_seen) == 2


@pytest.mark.parametrize("detach", [True, False])
def test_detach_inertial_decides_whether_the_policy_trains_the_inertial_feature(detach):
    policy = Policy(8, 16, (12, 4), norm="layer", detach_inertial=detach)
    fi = torch.randn(4, 8, requires_grad=True)
    h = torch.randn(4, 16, requires_grad=True)
    policy(fi, h).sum().backward()
    assert (fi.grad is None) == detach
    assert h.grad is None  # the LSTM state is always cut


def test_unused_standardisation_statistics_load_either_way_and_used_ones_do_not():
    plain = Policy(8, 16, (12, 4), norm="layer")
    standardized = Policy(8, 16, (12, 4), norm="layer", standardize=True)
    standardized.load_state_dict(plain.state_dict())  # an older checkpoint: fresh statistics
    assert int(standardized.input_norm.batches_seen) == 0
    plain.load_state_dict(standardized.state_dict())  # statistics never updated: dropped
    standardized.train()(torch.randn(4, 8), torch.randn(4, 16))
    with pytest.raises(RuntimeError, match="input_norm"):
        plain.load_state_dict(standardized.state_dict())  # trained statistics are kept safe
