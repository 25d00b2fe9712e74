"""The training loss: pose regression plus the visual-usage penalty (pure functions)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from vsvio.errors import TrainingError
from vsvio.model.gyro_prior import matrix_from_euler


@dataclass
class LossParts:
    """The loss and its parts, all scalar tensors.

    Attributes:
        total: ``pose + usage_weight·penalty`` (what is back-propagated).
        pose: ``translation + angle_weight·angle`` (``+ segment_weight·segment``).
        angle: MSE of the Euler angles (rad²).
        translation: MSE of the translations (m²).
        penalty: mean of the decisions, i.e. the share of gaps that ran the visual encoder.
        segment: :func:`segment_translation_mse` (m², a gap's worth; in ``total`` only with a
            ``segment_weight``).
    """

    total: torch.Tensor
    pose: torch.Tensor
    angle: torch.Tensor
    translation: torch.Tensor
    penalty: torch.Tensor
    segment: torch.Tensor

    def detached(self) -> dict[str, float]:
        """Python floats of every part, for logs."""
        return {name: float(value.detach()) for name, value in vars(self).items()}


def segment_translation_mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The error of the window's accumulated positions, in a gap's units.

    The translation of gap ``j`` is rotated into the window's first frame by the *true*
    rotations of the gaps before it, and summed: ``p_k = Σ_{j<k} O_j t_j`` with
    ``O_{j+1} = O_j R_j``. The term is ``mean over k, batch and axes of |p̂_k - p_k|² / k``.
    Errors that are independent from gap to gap score as in the per-gap MSE (their sum's
    variance grows as ``k``), while an error that repeats, a scale bias, grows as ``k²`` and
    scores ``k`` times more. So it penalises what drifts, which is what t_rel measures, and
    lets the model correct a past gap's error in a later one (docs/generalization.md, E25).
    The true rotations keep the term about translation: rotation has the angle loss.

    Args:
        pred: ``(B, T, 6)`` predicted relative poses; only the translations are read.
        target: ``(B, T, 6)`` ground-truth relative poses.

    Returns:
        A scalar tensor (m²), differentiable in ``pred``'s translations.
    """
    error = (pred[..., 3:] - target[..., 3:]).float()  # (B, T, 3), each in its gap's frame
    with torch.no_grad():
        steps = matrix_from_euler(target[..., :3].float())  # (B, T, 3, 3)
        frames = [torch.eye(3, device=steps.device).expand_as(steps[:, 0])]
        for k in range(steps.shape[1] - 1):
            frames.append(frames[-1] @ steps[:, k])
        orientation = torch.stack(frames, 1)  # O_j: frame j in the window's first frame
    drift = torch.cumsum((orientation @ error[..., None])[..., 0], dim=1)  # p̂_k - p_k, k=1..T
    gaps = torch.arange(1, error.shape[1] + 1, device=error.device, dtype=error.dtype)
    return (drift.square() / gaps[None, :, None]).mean()


def vio_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    decisions: torch.Tensor,
    angle_weight: float = 100.0,
    usage_weight: float = 3e-5,
    segment_weight: float = 0.0,
) -> LossParts:
    """The paper's loss ``MSE(t) + angle_weight·MSE(angles) + usage_weight·mean(decisions)``.

    Args:
        pred: ``(B, T, 6)`` predicted relative poses ``[rx, ry, rz, tx, ty, tz]`` (rad, m).
        target: ``(B, T, 6)`` ground-truth relative poses, same convention.
        decisions: ``(B, T)`` visual decisions in {0, 1}; under ``learned`` selection they
            carry the straight-through gradient to the policy.
        angle_weight: weight of the angle MSE (paper: 100).
        usage_weight: λ, the weight of the usage penalty (paper: 3e-5).
        segment_weight: weight of :func:`segment_translation_mse` (not the paper's; 0 leaves
            its loss).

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
    segment = segment_translation_mse(pred, target)
    pose = translation + angle_weight * angle
    if segment_weight:
        pose = pose + segment_weight * segment
    penalty = decisions.float().mean()
    return LossParts(
        total=pose + usage_weight * penalty,
        pose=pose,
        angle=angle,
        translation=translation,
        penalty=penalty,
        segment=segment,
    )
