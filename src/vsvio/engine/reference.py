"""The reference engine: the model's own step parts, in fp32, exactly as training has them.

Every other engine is checked against this one. It reads the model's live weights, so it
stays right while the model trains (training validation streams through it), and it runs
the model in the mode it is in, which must be eval: streaming is inference (dropout off,
BatchNorm on its running statistics), and the caller's mode is the caller's to set.
"""

from __future__ import annotations

import numpy as np
import torch

from vsvio.data.preprocess import normalize
from vsvio.engine.base import DecideFirstEngine
from vsvio.errors import ModelError
from vsvio.model.vio import VIO


class ReferenceEngine(DecideFirstEngine):
    """:class:`~vsvio.model.vio.VIO`'s step parts on normalised float32 frames (the
    numerics of ``vsvio evaluate``).

    Args:
        model: the network in eval mode (used as it is: its live weights).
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
        self.tracks_correction = model.tracks_correction
        self._zero_visual = torch.zeros(1, 1, model.config.v_dim, device=self.device)
        self.reset()

    def reset(self) -> None:
        self._prev: torch.Tensor | None = None
        self._current: torch.Tensor | None = None
        self._hc: tuple[torch.Tensor, torch.Tensor] | None = None
        self._correction: torch.Tensor | None = None

    def push_frame(self, frame: torch.Tensor) -> None:
        self._prev = self._current
        self._current = normalize(frame.to(self.device))[None]

    def begin(self, imu: torch.Tensor) -> None:
        if self.model.training:
            raise ModelError("streaming runs a model in eval mode; call model.eval() first")
        self._window = imu.to(self.device)[None, None]  # (1, 1, 11, 6)
        self._inertial = self.model.inertial_feature(self._window)

    def logits(self) -> torch.Tensor:
        return self.model.policy_logits(self._inertial[:, 0], None if self._hc is None
                                        else self._hc[0], self._correction)  # fmt: skip

    def encode(self) -> None:
        self._visual = self.model.encode(self._prev, self._current)[:, None]

    def update(self, visual: bool) -> np.ndarray:
        pose, self._hc = self.advance(visual)
        return pose

    def blind(self) -> np.ndarray:
        return self.advance(False)[0]

    def correct(self, delta: np.ndarray) -> None:
        self._correction = torch.as_tensor(delta, dtype=torch.float32, device=self.device)[None]

    def advance(self, visual: bool) -> tuple[np.ndarray, tuple[torch.Tensor, torch.Tensor]]:
        """:meth:`update` without keeping the new state: the pose ``(6,)`` and ``(h, c)``."""
        feature = self._visual if visual else self._zero_visual
        poses, hc = self.model.update(feature, self._inertial, self._window, self._hc)
        return poses[0, 0].to("cpu", torch.float64).numpy(), hc
