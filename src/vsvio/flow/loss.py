"""FlowNet's multi-scale end-point-error loss, masked by the ground truth's valid pixels.

Each of the network's five flows (stride 4 … 64) is compared with the ground truth pooled
onto its grid: the mean of the *valid* pixels of each ``s×s`` cell (a cell with none is
invalid), flow divided by ``div_flow`` as the network predicts it. The per-scale EPE is
summed over valid cells and averaged over the batch, as FlowNet's training did, so a finer
scale weighs by its cell count as well as by its weight; the weights are the FlowNet paper's
0.005, 0.01, 0.02, 0.08, 0.32 from flow2 to flow6.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F

#: FlowNet's loss weights of flow2 … flow6.
MULTISCALE_WEIGHTS: tuple[float, ...] = (0.005, 0.01, 0.02, 0.08, 0.32)


def downsample_flow(
    flow: torch.Tensor, valid: torch.Tensor, stride: int, size: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pool a flow field onto the grid of a stride-``stride`` output of size ``size``.

    The field is padded (as invalid) to ``size · stride`` so that cell ``(i, j)`` covers the
    input pixels ``[i·s, (i+1)·s) × [j·s, (j+1)·s)``, the receptive grid of a stack of
    "same"-padded stride-2 convs.

    Args:
        flow: ``(B, 2, H, W)`` float.
        valid: ``(B, H, W)`` bool.
        stride: input pixels per output pixel.
        size: ``(h, w)`` output size; must equal ``(ceil(H/s), ceil(W/s))``.

    Returns:
        ``(flow (B, 2, h, w), valid (B, h, w) bool)``: the mean over each cell's valid pixels
        (zero where a cell has none, which is then invalid). Values are not rescaled.
    """
    height, width = flow.shape[-2:]
    h, w = size
    if (h, w) != (-(-height // stride), -(-width // stride)):
        raise ValueError(f"a stride-{stride} grid of a {height}x{width} field is not {h}x{w}")
    if stride == 1:
        return flow * valid[:, None], valid
    mask = valid[:, None].to(flow.dtype)
    pad = (0, w * stride - width, 0, h * stride - height)
    weight = F.avg_pool2d(F.pad(mask, pad), stride)
    total = F.avg_pool2d(F.pad(flow * mask, pad), stride)
    pooled_valid = weight[:, 0] > 0
    return total / weight.clamp_min(1e-12), pooled_valid


def end_point_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``(B, 2, h, w)`` flows → ``(B, h, w)`` Euclidean distance per pixel."""
    return torch.linalg.vector_norm(pred - target, dim=1)


@dataclass
class FlowLoss:
    """The loss of one batch.

    Attributes:
        total: the weighted sum (scalar tensor, the thing to backpropagate).
        per_scale: each scale's masked EPE sum per pair (flow2 … flow6, detached floats),
            in ``flow / div_flow`` units.
    """

    total: torch.Tensor
    per_scale: list[float]


def multiscale_epe(
    flows: Sequence[torch.Tensor],
    target: torch.Tensor,
    valid: torch.Tensor,
    strides: Sequence[int],
    weights: Sequence[float] = MULTISCALE_WEIGHTS,
    div_flow: float = 20.0,
) -> FlowLoss:
    """FlowNet's multi-scale EPE loss.

    Args:
        flows: ``[flow2, …, flow6]``, each ``(B, 2, h_k, w_k)`` in ``flow / div_flow`` units.
        target: ``(B, 2, H, W)`` ground-truth flow in pixels.
        valid: ``(B, H, W)`` bool.
        strides: input pixels per output pixel of each flow.
        weights: one weight per flow.
        div_flow: the network's flow scaling.

    Returns:
        :class:`FlowLoss`.
    """
    if not len(flows) == len(strides) == len(weights):
        raise ValueError(
            f"{len(flows)} flows, {len(strides)} strides and {len(weights)} weights differ"
        )
    batch = target.shape[0]
    scaled = target / div_flow
    total = target.new_zeros(())
    per_scale = []
    for flow, stride, weight in zip(flows, strides, weights, strict=True):
        goal, ok = downsample_flow(scaled, valid, stride, tuple(flow.shape[-2:]))
        term = (end_point_error(flow.float(), goal) * ok).sum() / batch
        total = total + weight * term
        per_scale.append(float(term.detach()))
    return FlowLoss(total=total, per_scale=per_scale)
