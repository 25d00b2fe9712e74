"""The reference engine: ``VIO.step`` itself, in fp32, exactly as training and evaluation.

Every other engine is checked against this one. It reads the model's live weights, so it
stays right while the model trains (training validation streams through it).
"""

from __future__ import annotations

import torch

from vsvio.data.preprocess import normalize
from vsvio.engine.base import StepEngine
from vsvio.errors import ModelError
from vsvio.model.vio import VIO, VIOState


class ReferenceEngine(StepEngine):
    """``VIO.step`` on normalised float32 frames (the numerics of ``vsvio evaluate``).

    Args:
        model: the network (used as it is: its mode and live weights).
        dtype: only ``"fp32"``.
        device: where the model is.
    """

    name = "reference"

    def __init__(self, model: VIO, dtype: str = "fp32", device: torch.device | str = "cpu"):
        if dtype != "fp32":
            raise ModelError(f"the reference engine runs fp32 only, not {dtype}; use the fast "
                             "engine for bf16")  # fmt: skip
        super().__init__(dtype, torch.device(device))
        self.model = model
        self.reset()

    def reset(self) -> None:
        self._prev: torch.Tensor | None = None
        self._current: torch.Tensor | None = None
        self._state: VIOState | None = None

    def push_frame(self, frame: torch.Tensor) -> None:
        self._prev = self._current
        self._current = normalize(frame.to(self.device))[None]

    def step(self, imu, selection, step, generator, temperature):
        window = imu.to(self.device)[None]
        rel, decision, prob, self._state = self.model.step(
            self._prev, self._current, window, selection, self._state,
            temperature=temperature, generator=generator,
        )  # fmt: skip
        return rel[0].to("cpu", torch.float64).numpy(), bool(decision[0] > 0.5), float(prob[0])

    def encoder_only(self) -> None:
        pairs = torch.cat([self._prev, self._current], dim=1)
        self.model.visual_encoder(pairs)
