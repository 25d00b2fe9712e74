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
        pose: ``translation + angle_weight·angle + speed_weight·speed``.
        angle: MSE of the Euler angles (rad²).
        translation: MSE of the translations (m²).
        speed: MSE of the per-gap translation norms (m²), logged whatever its weight.
        penalty: mean of the decisions, i.e. the share of gaps that ran the visual encoder.
    """

    total: torch.Tensor
    pose: torch.Tensor
    angle: torch.Tensor
    translation: torch.Tensor
    speed: torch.Tensor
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
    speed_weight: float = 0.0,
) -> LossParts:
    """The paper's loss ``MSE(t) + angle_weight·MSE(angles) + usage_weight·mean(decisions)``,
    plus ``speed_weight·MSE(|t|)`` where asked.

    The speed term is opt-in (``train.loss.speed_weight``; 0, the paper's loss, by
    default). Under MSE a model unsure of a gap's translation predicts its mean, whose
    norm is shorter than the mean norm where the directions vary (``|E t| ≤ E|t|``); a
    loss on the norm itself asks for the mean norm, i.e. an unbiased path length
    (docs/generalization.md, E17).

    Args:
        pred: ``(B, T, 6)`` predicted relative poses ``[rx, ry, rz, tx, ty, tz]`` (rad, m).
        target: ``(B, T, 6)`` ground-truth relative poses, same convention.
        decisions: ``(B, T)`` visual decisions in {0, 1}; under ``learned`` selection they
            carry the straight-through gradient to the policy.
        angle_weight: weight of the angle MSE (paper: 100).
        usage_weight: λ, the weight of the usage penalty (paper: 3e-5).
        speed_weight: weight of the MSE of the translation norms (paper: none, 0).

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
    speed = F.mse_loss(_norm(pred[..., 3:]), _norm(target[..., 3:]))
    pose = translation + angle_weight * angle
    if speed_weight:  # (a zero weight leaves the paper's loss and its gradients bit-exact)
        pose = pose + speed_weight * speed
    penalty = decisions.float().mean()
    return LossParts(
        total=pose + usage_weight * penalty,
        pose=pose,
        angle=angle,
        translation=translation,
        speed=speed,
        penalty=penalty,
    )


def _norm(t: torch.Tensor) -> torch.Tensor:
    """``(..., 3) → (...)`` Euclidean norms, with a finite gradient at a zero vector."""
    return torch.sqrt((t * t).sum(-1) + 1e-12)
