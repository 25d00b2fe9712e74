"""The loss: MSE(t) + angle_weight·MSE(angles) + λ·mean(decisions)."""

from __future__ import annotations

import pytest
import torch

from vsvio.errors import TrainingError
from vsvio.train.losses import vio_loss


def test_loss_matches_the_formula():
    torch.manual_seed(0)
    pred, target = torch.randn(3, 5, 6), torch.randn(3, 5, 6)
    decisions = (torch.rand(3, 5) > 0.5).float()
    parts = vio_loss(pred, target, decisions, angle_weight=100.0, usage_weight=0.25)
    angle = ((pred[..., :3] - target[..., :3]) ** 2).mean()
    trans = ((pred[..., 3:] - target[..., 3:]) ** 2).mean()
    torch.testing.assert_close(parts.angle, angle)
    torch.testing.assert_close(parts.translation, trans)
    torch.testing.assert_close(parts.pose, trans + 100 * angle)
    torch.testing.assert_close(parts.penalty, decisions.mean())
    torch.testing.assert_close(parts.total, trans + 100 * angle + 0.25 * decisions.mean())
    assert set(parts.detached()) == {"total", "pose", "angle", "translation", "penalty"}


def test_penalty_gradient_reaches_decisions_and_is_float32_under_bf16():
    pred = torch.zeros(2, 4, 6, dtype=torch.bfloat16, requires_grad=True)
    decisions = torch.ones(2, 4, requires_grad=True)
    parts = vio_loss(pred, torch.zeros(2, 4, 6), decisions, usage_weight=2.0)
    parts.total.backward()
    assert parts.total.dtype == torch.float32
    torch.testing.assert_close(decisions.grad, torch.full((2, 4), 2.0 / 8))


def test_shape_errors():
    with pytest.raises(TrainingError, match="B, T, 6"):
        vio_loss(torch.zeros(2, 4, 6), torch.zeros(2, 3, 6), torch.zeros(2, 4))
    with pytest.raises(TrainingError, match="decisions"):
        vio_loss(torch.zeros(2, 4, 6), torch.zeros(2, 4, 6), torch.zeros(2, 3))
