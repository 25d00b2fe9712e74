"""The training loss: pose regression plus the visual-usage penalty (pure functions)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from vsvio.errors import TrainingError


@dataclass
class LossParts:
    """The loss and its parts, all scalar tensors.

    Attributes:
        total: ``pose + usage_weight·penalty`` (what is back-propagated).
        pose: ``translation + angle_weight·angle``.
        angle: MSE of the Euler angles (rad²).
        translation: MSE of the translations (m²).
        penalty: mean of the decisions, i.e. the share of gaps that ran the visual encoder.
    """

    total: torch.Tensor
    pose: torch.Tensor
    angle: torch.Tensor
    translation: torch.Tensor
    penalty: torch.Tensor

    def detached(self) -> dict[str, float]:
        """Python floats of every part, for logs."""
        return {name: float(value.detach()) for name, value in vars(self).items()}


def vio_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    decisions: torch.Tensor,
    angle_weight: float = 100.0,
    usage_weight: float = 3e-5,
) -> LossParts:
    """The paper's loss ``MSE(t) + angle_weight·MSE(angles) + usage_weight·mean(decisions)``.

    Args:
        pred: ``(B, T, 6)`` predicted relative poses ``[rx, ry, rz, tx, ty, tz]`` (rad, m).
        target: ``(B, T, 6)`` ground-truth relative poses, same convention.
        decisions: ``(B, T)`` visual decisions in {0, 1}; under ``learned`` selection they
            carry the straight-through gradient to the policy.
        angle_weight: weight of the angle MSE (paper: 100).
        usage_weight: λ, the weight of the usage penalty (paper: 3e-5).

    Returns:
        The loss parts. Computed in float32 whatever the autocast dtype, because the angle
        errors (≈1e-3 rad) are near bf16's resolution.
    """
    if pred.shape != target.shape or pred.ndim != 3 or pred.shape[-1] != 6:
        raise TrainingError(
            f"poses must both be (B, T, 6), got {tuple(pred.shape)} and {tuple(target.shape)}"
        )
    if decisions.shape != pred.shape[:2]:
        raise TrainingError(
            f"decisions must be (B, T) = {tuple(pred.shape[:2])}, got {tuple(decisions.shape)}"
        )
    pred = pred.float()
    target = target.float()
    angle = F.mse_loss(pred[..., :3], target[..., :3])
    translation = F.mse_loss(pred[..., 3:], target[..., 3:])
    pose = translation + angle_weight * angle
    penalty = decisions.float().mean()
    return LossParts(
        total=pose + usage_weight * penalty,
        pose=pose,
        angle=angle,
        translation=translation,
        penalty=penalty,
    )
