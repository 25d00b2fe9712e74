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
    speed = ((pred[..., 3:].norm(dim=-1) - target[..., 3:].norm(dim=-1)) ** 2).mean()
    torch.testing.assert_close(parts.speed, speed)  # logged, not in the loss at weight 0
    assert set(parts.detached()) == {"total", "pose", "angle", "translation", "speed", "penalty"}


def test_speed_term_by_hand():
    # one gap, truth 3 m forward, the prediction (0, 0, 2.5) + lateral 1.2: its norm is
    # sqrt(2.5² + 1.2²) = 2.7731, so the speed MSE is (2.7731 - 3)² = 0.05148
    pred = torch.tensor([[[0.0, 0.0, 0.0, 1.2, 0.0, 2.5]]])
    target = torch.tensor([[[0.0, 0.0, 0.0, 0.0, 0.0, 3.0]]])
    plain = vio_loss(pred, target, torch.ones(1, 1), usage_weight=0.0)
    parts = vio_loss(pred, target, torch.ones(1, 1), usage_weight=0.0, speed_weight=10.0)
    assert float(parts.speed) == pytest.approx(((2.5**2 + 1.2**2) ** 0.5 - 3.0) ** 2)
    assert float(parts.total) == pytest.approx(float(plain.total) + 10.0 * float(parts.speed))
    assert float(plain.total) == pytest.approx((1.2**2 + 0.5**2) / 3)  # the paper's MSE


def test_speed_term_pulls_a_hedged_prediction_to_the_mean_norm():
    # two equally likely truths, 1 m left-forward and right-forward: the MSE optimum is their
    # mean (0, 0, 0.8), norm 0.8, while each truth has norm 1; the speed term's gradient
    # at that optimum points outwards (a longer forward translation)
    target = torch.tensor([[[0.0, 0, 0, 0.6, 0, 0.8], [0.0, 0, 0, -0.6, 0, 0.8]]])
    pred = torch.tensor([[[0.0, 0, 0, 0.0, 0, 0.8]] * 2], requires_grad=True)
    vio_loss(pred, target, torch.ones(1, 2), usage_weight=0.0).total.backward()
    torch.testing.assert_close(pred.grad[..., 3:].sum(1), torch.zeros(1, 3))  # MSE optimum
    pred.grad = None
    vio_loss(pred, target, torch.ones(1, 2), usage_weight=0.0, speed_weight=1.0).total.backward()
    assert float(pred.grad[0, :, 5].sum()) < 0  # descent lengthens the translation


def test_zero_speed_weight_is_the_papers_loss_bit_for_bit():
    torch.manual_seed(1)
    pred, target = torch.randn(2, 4, 6), torch.randn(2, 4, 6)
    a = vio_loss(pred, target, torch.ones(2, 4), speed_weight=0.0).total
    b = vio_loss(pred, target, torch.ones(2, 4)).total
    assert torch.equal(a, b)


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
