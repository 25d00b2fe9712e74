"""Inertial dropout: zero a share of the training windows' inertial features (opt-in).

Why: the full-modality models predict a speed that is pulled towards the training mean,
and zeroing their inertial feature at test time leaves a visual estimate that follows the
true speed (docs/generalization.md, E17). Windows without the inertial feature make the
pose head read speed from vision. The switch is ``train.inertial_dropout`` (the share of
windows, 0 = off, the paper's training). Measured on KITTI-sim over 3 training seeds (E19):
it leaves the scale where it was and costs t_rel, so no recipe turns it on.

It is a forward hook on the inertial encoder, so that neither the model nor the batch step
changes: it acts only in training mode with gradients on (not in the burn-in gaps, which
run without a graph, nor in validation or streaming). The draws come from torch's global
generator, whose state the training checkpoints save, so a resumed run stays bit-exact.
"""

from __future__ import annotations

from typing import Any

import torch

from vsvio.errors import TrainingError


def inertial_dropout_hook(share: float):
    """The forward hook: ``(B, T, i_dim)`` features times a per-window keep mask.

    Args:
        share: the probability that a window's inertial features are all zeroed, in [0, 1).
    """
    if not 0.0 <= share < 1.0:
        raise TrainingError(f"train.inertial_dropout must be in [0, 1), got {share}")

    def hook(module: torch.nn.Module, _inputs: Any, out: torch.Tensor) -> torch.Tensor | None:
        if not (module.training and torch.is_grad_enabled()) or share == 0.0:
            return None
        keep = (torch.rand(out.shape[0], device=out.device) >= share).to(out.dtype)
        return out * keep.view(-1, *([1] * (out.ndim - 1)))

    return hook


def add_inertial_dropout(model: Any, share: float) -> torch.utils.hooks.RemovableHandle:
    """Hook inertial dropout at ``share`` into ``model.inertial_encoder``; the handle."""
    return model.inertial_encoder.register_forward_hook(inertial_dropout_hook(share))
