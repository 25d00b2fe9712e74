"""The small parts of the fast step as flat lists of functional ops, and the gyro prior in numpy.

At the tiny preset a whole skipped step is under a millisecond, and most of it was call
overhead: ``nn.Module`` dispatch, no-op dropouts, BatchNorm as its own op, and the gyro
prior's ~50 tiny torch ops (bench/NOTES.md §7). Here an eval-mode stack of
``Conv1d / Linear / BatchNorm1d / LayerNorm / LeakyReLU / Dropout`` becomes a list of
functional calls with every BatchNorm folded into the convolution before it or the linear
after it (exact in real arithmetic), and the gyro's rotation of a gap is integrated with
numpy in float64, the same formulas as :func:`vsvio.model.gyro_prior.gyro_euler`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from vsvio.model.gyro_prior import CAMERA_FROM_VEHICLE, IMU_PERIOD_S
from vsvio.model.policy import RunningStandardize

Op = Callable[[torch.Tensor], torch.Tensor]
_CAMERA = np.asarray(CAMERA_FROM_VEHICLE)


def _bn_affine(bn: nn.BatchNorm1d) -> tuple[torch.Tensor, torch.Tensor]:
    scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
    return scale, bn.bias.detach() - bn.running_mean * scale


def folded_ops(modules: Iterable[nn.Module]) -> list[Op]:
    """An eval-mode stack of modules → functional ops computing the same function.

    Conv1d → BN folds into the convolution; BN (or a :class:`RunningStandardize`) → Linear
    folds into the linear; a BN with neither becomes one multiply-add. Dropout (eval: the
    identity) and ``None`` (an absent optional module) are dropped.

    Raises:
        TypeError: a module this folding does not know.
    """
    items: list[list] = []  # [kind, tensors...] before folding
    for m in modules:
        if m is None or isinstance(m, nn.Dropout | nn.Identity):
            continue
        if isinstance(m, RunningStandardize):
            items.append(["affine", *(t.detach() for t in m.affine())])
            continue
        if isinstance(m, nn.Conv1d):
            bias = m.bias.detach() if m.bias is not None else torch.zeros(m.out_channels)
            items.append(["conv", m.weight.detach(), bias, m.stride, m.padding])
        elif isinstance(m, nn.Linear):
            bias = m.bias.detach() if m.bias is not None else torch.zeros(m.out_features)
            items.append(["linear", m.weight.detach(), bias])
        elif isinstance(m, nn.BatchNorm1d):
            items.append(["affine", *_bn_affine(m)])
        elif isinstance(m, nn.LayerNorm):
            weight = None if m.weight is None else m.weight.detach()
            bias = None if m.bias is None else m.bias.detach()
            items.append(["layernorm", m.normalized_shape, weight, bias, m.eps])
        elif isinstance(m, nn.LeakyReLU):
            items.append(["leaky", m.negative_slope])
        else:
            raise TypeError(f"cannot fold {type(m).__name__}")
    out: list[list] = []
    for item in items:
        prev = out[-1] if out else None
        if item[0] == "affine" and prev is not None and prev[0] == "conv":
            scale, shift = item[1], item[2]
            prev[1] = prev[1] * scale[:, None, None]
            prev[2] = prev[2] * scale + shift
        elif item[0] == "linear" and prev is not None and prev[0] == "affine":
            scale, shift = prev[1], prev[2]
            out[-1] = ["linear", item[1] * scale[None, :], item[2] + item[1] @ shift]
        else:
            out.append(item)
    return [_op(item) for item in out]


def _op(item: list) -> Op:
    kind = item[0]
    if kind == "conv":
        return partial(F.conv1d, weight=item[1], bias=item[2], stride=item[3], padding=item[4])
    if kind == "linear":
        return partial(F.linear, weight=item[1], bias=item[2])
    if kind == "affine":
        scale, shift = item[1], item[2]
        return lambda x: torch.addcmul(shift, x, scale)
    if kind == "layernorm":
        return partial(F.layer_norm, normalized_shape=item[1], weight=item[2], bias=item[3],
                       eps=item[4])  # fmt: skip
    slope = item[1]
    return lambda x: F.leaky_relu_(x, slope)


def run_ops(ops: list[Op], x: torch.Tensor) -> torch.Tensor:
    """Apply the ops in order."""
    for op in ops:
        x = op(x)
    return x


def gyro_euler_numpy(window: np.ndarray) -> np.ndarray:
    """:func:`vsvio.model.gyro_prior.gyro_euler` of one ``(11, 6)`` window, in float64.

    Returns:
        ``(3,)`` Euler angles (rad) of the camera's rotation over the gap.
    """
    omega = np.asarray(window, dtype=np.float64)[:, 3:]
    steps = 0.5 * (omega[:-1] + omega[1:]) * IMU_PERIOD_S  # (10, 3) rotation vectors
    theta2 = (steps * steps).sum(-1)[:, None, None]
    theta = np.sqrt(np.maximum(theta2, 1e-24))
    small = theta2 < 1e-8
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(theta) / theta)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(theta)) / np.maximum(theta2, 1e-24))
    x, y, z = steps.T
    zero = np.zeros_like(x)
    skew = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(-1, 3, 3)
    parts = np.eye(3) + a * skew + b * (skew @ skew)
    rotation = parts[0]
    for part in parts[1:]:  # body-frame increments compose on the right
        rotation = rotation @ part
    m = _CAMERA @ rotation @ _CAMERA.T
    return np.array([
        np.arctan2(m[2, 1], m[2, 2]),
        np.arcsin(np.clip(-m[2, 0], -1.0, 1.0)),
        np.arctan2(m[1, 0], m[0, 0]),
    ])  # fmt: skip
