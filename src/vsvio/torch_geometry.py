"""Batched, differentiable torch versions of :mod:`vsvio.geometry` for losses and models.

Kept apart from :mod:`vsvio.geometry` so that the numpy maths does not import torch. The
formulas are written out because torch has no Euler-angle helper; they follow the same
``R = Rz @ Ry @ Rx`` convention and are checked against scipy in the tests.
"""

from __future__ import annotations

import torch


def rotation_from_euler(angles: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` ``[rx, ry, rz]`` (rad) → ``(..., 3, 3)`` with ``R = Rz @ Ry @ Rx``."""
    cx, cy, cz = torch.cos(angles).unbind(-1)
    sx, sy, sz = torch.sin(angles).unbind(-1)
    row0 = torch.stack([cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx], dim=-1)
    row1 = torch.stack([sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx], dim=-1)
    row2 = torch.stack([-sy, cy * sx, cy * cx], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def pose_from_vector(vec: torch.Tensor) -> torch.Tensor:
    """``(..., 6)`` ``[rx, ry, rz, tx, ty, tz]`` → ``(..., 4, 4)``."""
    rot = rotation_from_euler(vec[..., :3])
    top = torch.cat([rot, vec[..., 3:, None]], dim=-1)
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def accumulate(rel: torch.Tensor, start: torch.Tensor | None = None) -> torch.Tensor:
    """Chain ``(B, T, 6)`` relative vectors into ``(B, T+1, 4, 4)`` poses (differentiable)."""
    steps = pose_from_vector(rel)
    first = torch.eye(4, dtype=rel.dtype, device=rel.device).expand(rel.shape[0], 4, 4)
    if start is not None:
        first = start.to(rel).expand(rel.shape[0], 4, 4)
    out = [first]
    for t in range(rel.shape[1]):
        out.append(out[-1] @ steps[:, t])
    return torch.stack(out, dim=1)
