"""The folded functional stacks against the modules they replace; the numpy gyro prior
against the torch one."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from vsvio.engine.fast_small import folded_ops, gyro_euler_numpy, run_ops
from vsvio.model.gyro_prior import gyro_euler
from vsvio.model.inertial import InertialEncoder
from vsvio.model.policy import Policy


def _random_bn(module: nn.Module) -> nn.Module:
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, nn.modules.batchnorm._BatchNorm | nn.LayerNorm):
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.5, 0.5)
            if isinstance(m, nn.modules.batchnorm._BatchNorm):
                m.running_mean.uniform_(-1, 1)
                m.running_var.uniform_(0.3, 2)
    return module.eval()


@pytest.mark.parametrize("norm", ["batch", "layer"])
def test_policy_ops_equal_the_module(norm):
    torch.manual_seed(0)
    policy = _random_bn(Policy(8, 16, (12, 6), norm=norm))
    fi, h = torch.randn(1, 8), torch.randn(1, 16)
    ops = folded_ops(policy.net)
    assert len(ops) == (5 if norm == "batch" else 7)  # both BatchNorms folded away
    with torch.no_grad():
        expected = policy(fi, h)
        got = run_ops(ops, torch.cat([fi, h], -1))
    assert torch.allclose(got, expected, atol=1e-5)


def test_standardized_policy_ops_fold_the_input_norm_into_the_first_linear():
    torch.manual_seed(2)
    policy = Policy(8, 16, (12, 6), norm="layer", standardize=True).train()
    policy(torch.randn(16, 8) * 2 + 1, torch.randn(16, 16) * 0.05)  # sets its statistics
    policy.eval()
    ops = folded_ops([policy.input_norm, *policy.net])
    assert len(ops) == 7  # the standardisation is gone into the first linear
    fi, h = torch.randn(1, 8), torch.randn(1, 16)
    with torch.no_grad():
        expected = policy(fi, h)
        got = run_ops(ops, torch.cat([fi, h], -1))
    assert torch.allclose(got, expected, atol=1e-5)


def test_inertial_ops_equal_the_module():
    torch.manual_seed(1)
    enc = _random_bn(InertialEncoder((5, 7, 9), 11))
    windows = torch.randn(1, 1, 11, 6)
    conv, proj = folded_ops([*enc.encoder_conv]), folded_ops([enc.proj])
    assert sum(isinstance(m, nn.BatchNorm1d) for m in enc.modules()) == 3 and len(conv) == 6
    with torch.no_grad():
        expected = enc(windows)[:, 0]
        got = run_ops(proj, run_ops(conv, windows[:, 0].transpose(1, 2)).flatten(1))
    assert torch.allclose(got, expected, atol=1e-5)


def test_unknown_modules_are_refused():
    with pytest.raises(TypeError, match="GRU"):
        folded_ops([nn.GRU(2, 2)])


def test_numpy_gyro_prior_equals_the_torch_one():
    rng = np.random.default_rng(0)
    windows = rng.normal(0, 1.0, (20, 11, 6))
    windows[0, :, 3:] = 0.0  # no rotation: the small-angle branch
    windows[1, :, 3:] = [0.0, 0.0, 2.0]  # a steady 2 rad/s turn
    expected = gyro_euler(torch.as_tensor(windows)).numpy()
    got = np.stack([gyro_euler_numpy(w) for w in windows])
    assert np.allclose(got, expected, atol=1e-12)
    assert np.allclose(got[0], 0.0) and abs(abs(got[1]).max() - 0.2) < 1e-9  # 2 rad/s x 0.1 s
