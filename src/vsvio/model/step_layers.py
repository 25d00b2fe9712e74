"""The modules of the step's parts, for an engine that compiles its own copy of them.

The fast engine (:mod:`vsvio.engine.fast`) folds and packs these; this module is where the
model's internal layout (the inertial encoder's ``encoder_conv``, the policy's ``net``, the
pose network's ``regressor``) is read, so no engine reaches into it.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import nn

from vsvio.model.vio import VIO
from vsvio.model.visual import VisualEncoder


@dataclass
class StepLayers:
    """The modules of the step's parts, for an engine that compiles its own copy of them
    (:mod:`vsvio.engine.fast`); all are the model's own, to be copied, not changed.

    Attributes:
        inertial_conv: the inertial encoder's convolutions over time, in order: they take
            ``(B, 6, 11)`` (channels = the IMU columns) and give ``(B, C, 11)``.
        inertial_proj: the linear after them, over the flattened ``(B, 11C)``.
        policy: the policy's stack over ``[inertial, h_prev]`` (``None`` entries are absent
            optional modules).
        visual: the visual encoder.
        fusion: the fusion module (``(B, T, v)``, ``(B, T, i)`` → ``(B, T, v+i)``).
        lstm: the pose LSTM.
        regressor: the stack from the LSTM's top output to the 6 pose numbers (before the
            rotation prior).
    """

    inertial_conv: list[nn.Module]
    inertial_proj: list[nn.Module]
    policy: list[nn.Module | None]
    visual: VisualEncoder
    fusion: nn.Module
    lstm: nn.LSTM
    regressor: list[nn.Module]


def step_layers(model: VIO) -> StepLayers:
    """The model's own modules of each part, in order (see :class:`StepLayers`)."""
    inertial = model.inertial_encoder
    return StepLayers(
        inertial_conv=[*inertial.encoder_conv],
        inertial_proj=[inertial.proj],
        policy=[model.policy.input_norm, *model.policy.net],
        visual=model.visual_encoder,
        fusion=model.fusion,
        lstm=model.pose_net.rnn,
        regressor=[model.pose_net.dropout, *model.pose_net.regressor],
    )
