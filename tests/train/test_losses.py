"""The loss: MSE(t) + angle_weight·MSE(angles) + λ·mean(decisions)."""

from __future__ import annotations

import pytest
import torch

from vsvio.errors import TrainingError
from vsvio.train.losses import segment_translation_mse, vio_loss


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
    assert set(parts.detached()) == {"total", "pose", "angle", "translation", "penalty", "segment"}
    # the segment term is reported, and joins the loss only with a weight
    weighted = vio_loss(pred, target, decisions, 100.0, 0.25, segment_weight=0.5)
    torch.testing.assert_close(weighted.total, parts.total + 0.5 * parts.segment)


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


def _segment_by_composition(pred, target):
    """The same term through vsvio.geometry's SE(3) accumulation (numpy, float64)."""
    import numpy as np

    from vsvio.geometry import accumulate

    total, count = 0.0, 0
    for p, t in zip(pred.numpy().astype(float), target.numpy().astype(float), strict=True):
        mixed = np.concatenate([t[:, :3], p[:, 3:]], 1)  # true rotations, predicted steps
        truth, guess = (accumulate(rel)[1:, :3, 3] for rel in (t, mixed))
        k = np.arange(1, len(t) + 1)[:, None]
        total += float(((guess - truth) ** 2 / k).sum())
        count += guess.size
    return total / count


def test_segment_term_matches_se3_composition():
    torch.manual_seed(1)
    target = torch.cat([0.3 * torch.randn(4, 7, 3), torch.randn(4, 7, 3)], -1)
    pred = target + 0.1 * torch.randn(4, 7, 6)
    value = segment_translation_mse(pred, target)
    assert float(value) == pytest.approx(_segment_by_composition(pred, target), rel=1e-5)


def test_segment_term_scores_a_repeated_error_above_an_alternating_one():
    """A scale bias drifts, alternating errors cancel; per gap they cost the same."""
    target = torch.zeros(1, 10, 6)
    target[..., 5] = 1.0  # 1 m a gap straight ahead, no rotation
    short, wobbly = target.clone(), target.clone()
    short[..., 5] = 0.9
    wobbly[..., 5] = 1.0 + 0.1 * torch.tensor([(-1.0) ** k for k in range(10)])
    per_gap = [vio_loss(p, target, torch.ones(1, 10)).translation for p in (short, wobbly)]
    torch.testing.assert_close(per_gap[0], per_gap[1])
    # the bias's k-th position error is 0.1·k, scored (0.1·k)²/k: mean over k of 0.01·k / 3 axes
    biased = segment_translation_mse(short, target)
    torch.testing.assert_close(biased, torch.tensor(0.01 * 5.5 / 3))
    assert float(segment_translation_mse(wobbly, target)) < float(biased) / 10
    # its gradient lengthens every step of the short path
    short.requires_grad_(True)
    segment_translation_mse(short, target).backward()
    assert bool((short.grad[..., 5] < 0).all())
    assert float(short.grad[..., :5].abs().max()) == 0.0
