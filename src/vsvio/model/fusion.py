"""Fusion of the visual and inertial features: concatenation or attention (paper §3.2).

A skipped frame enters fusion as a zero visual feature, exactly as in the masked
computation of the original code (``fv * decision``), so the three fusions behave the same
whether or not the encoder actually ran.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from vsvio.errors import ModelError


class CatFusion(nn.Module):
    """``[fv, fi]`` (the paper's default; no parameters)."""

    def forward(self, fv: torch.Tensor, fi: torch.Tensor) -> torch.Tensor:
        """``(B, T, v)``, ``(B, T, i)`` → ``(B, T, v+i)``."""
        return torch.cat([fv, fi], dim=-1)


class SoftFusion(nn.Module):
    """Soft attention: ``[fv, fi] * sigmoid(W [fv, fi])``."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.net = nn.Linear(dim, dim)

    def forward(self, fv: torch.Tensor, fi: torch.Tensor) -> torch.Tensor:
        """``(B, T, v)``, ``(B, T, i)`` → ``(B, T, v+i)``."""
        feat = torch.cat([fv, fi], dim=-1)
        return feat * torch.sigmoid(self.net(feat))


class HardFusion(nn.Module):
    """Hard attention: a keep/drop choice per feature channel.

    Training samples the mask with Gumbel-Softmax straight-through (temperature 1, as in
    the paper); evaluation takes the argmax, so inference is deterministic.
    """

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.net = nn.Linear(dim, 2 * dim)

    def forward(self, fv: torch.Tensor, fi: torch.Tensor) -> torch.Tensor:
        """``(B, T, v)``, ``(B, T, i)`` → ``(B, T, v+i)``."""
        feat = torch.cat([fv, fi], dim=-1)
        logits = self.net(feat).unflatten(-1, (feat.shape[-1], 2))
        if self.training:
            keep = F.gumbel_softmax(logits, tau=1.0, hard=True, dim=-1)[..., 0]
        else:
            keep = (logits[..., 0] >= logits[..., 1]).to(feat.dtype)
        return feat * keep


def build_fusion(kind: str, v_dim: int, i_dim: int) -> nn.Module:
    """The fusion module named ``kind`` (``cat``, ``soft`` or ``hard``)."""
    if kind == "cat":
        return CatFusion()
    if kind == "soft":
        return SoftFusion(v_dim + i_dim)
    if kind == "hard":
        return HardFusion(v_dim + i_dim)
    raise ModelError(f"unknown fusion {kind!r}; choose one of cat, soft, hard")
