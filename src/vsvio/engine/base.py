"""What every streaming engine does: take frames, decide before vision, step the state.

An engine computes one frame gap of :class:`~vsvio.model.vio.VIO` for
:class:`~vsvio.inference.StreamingVIO`. Each one (the reference step on the live model, the
fast torch copy, onnxruntime) gives the step's four parts, which ``VIO`` defines, and
:class:`DecideFirstEngine` runs them in the decision-first order, the one place that order
is written:

1. ``begin(imu)``: the inertial feature of the gap (kept for the other parts);
2. ``logits()``: the policy's logits from it and the previous LSTM state (learned only);
3. ``encode()``: the visual feature of the previous and current frames (only when chosen);
4. ``update(visual)``: fusion, the LSTM step and the pose regressor; the new state.

A policy that reads the last visual gap's correction (``model.policy_correction``) also
needs, at every visual gap, ``blind()``: the gap's pose without vision from the same state
(the state unchanged); ``correct(delta)`` hands the engine the difference for the next
``logits()``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import torch

from vsvio.errors import ModelError
from vsvio.model.selection import Selection

#: Precisions an engine may run at.
DTYPES: dict[str, torch.dtype] = {"fp32": torch.float32, "bf16": torch.bfloat16}


def torch_dtype(name: str) -> torch.dtype:
    """``"fp32"`` / ``"bf16"`` → the torch dtype; anything else raises :class:`ModelError`."""
    if name not in DTYPES:
        raise ModelError(f"unknown dtype {name!r}; choose one of {', '.join(DTYPES)}")
    return DTYPES[name]


class StepEngine(ABC):
    """One frame gap at a time, with the LSTM state kept inside.

    Attributes:
        name: the engine's registry name.
        dtype: ``"fp32"`` or ``"bf16"``.
        device: where it computes.
    """

    name: str = "?"

    def __init__(self, dtype: str, device: torch.device) -> None:
        torch_dtype(dtype)
        self.dtype = dtype
        self.device = torch.device(device)

    @abstractmethod
    def reset(self) -> None:
        """Forget the frames and the LSTM state (a new sequence)."""

    @abstractmethod
    def push_frame(self, frame: torch.Tensor) -> None:
        """Make ``frame`` ``(3, h, w)`` uint8 the current frame; the old one becomes the
        previous frame."""

    @abstractmethod
    def step(
        self,
        imu: torch.Tensor,
        selection: Selection,
        step: int,
        generator: torch.Generator,
        camera_ok: bool = True,
    ) -> tuple[np.ndarray, bool, float]:
        """The gap from the previous to the current frame.

        Args:
            imu: ``(11, 6)`` float32 CPU samples of the gap.
            selection: the strategy deciding whether the encoder runs.
            step: frame gaps already processed in this sequence.
            generator: random source of sampling strategies (on :attr:`device`).
            camera_ok: ``False`` takes the gap blind whatever the selection decides (the
                frames cannot show it: :mod:`vsvio.camera_check`).

        Returns:
            ``rel_pose (6,)`` float64, whether vision was used, and the probability of
            using vision.
        """

    def encoder_only(self) -> None:
        """Run the visual encoder once on the current pair, as a step does (for timing)."""
        raise ModelError(f"the {self.name} engine cannot time its encoder alone")

    def synchronize(self) -> None:
        """Wait for queued device work (CUDA); a no-op on the CPU."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)


class DecideFirstEngine(StepEngine):
    """An engine made of the four parts, run in the decision-first order.

    Attributes:
        tracks_correction: the policy reads the last visual gap's correction (set by the
            engine from the model's config).
    """

    tracks_correction: bool = False

    @abstractmethod
    def begin(self, imu: torch.Tensor) -> None:
        """Compute and keep the inertial feature of the gap from ``(11, 6)`` samples."""

    @abstractmethod
    def logits(self) -> torch.Tensor:
        """``(1, 2)`` policy logits from the kept inertial feature and the LSTM state."""

    @abstractmethod
    def encode(self) -> None:
        """Compute and keep the visual feature of the previous and current frames."""

    @abstractmethod
    def update(self, visual: bool) -> np.ndarray:
        """Fuse (the kept visual feature, or zeros), step the LSTM, regress; ``(6,)``."""

    def blind(self) -> np.ndarray:
        """The gap's pose ``(6,)`` without vision, from the current state, which stays as it
        is (``tracks_correction`` only)."""
        raise ModelError(f"the {self.name} engine cannot run a policy that reads the correction")

    def correct(self, delta: np.ndarray) -> None:
        """Keep ``delta`` ``(6,)``, the last visual gap's correction, for the next logits."""
        raise ModelError(f"the {self.name} engine cannot run a policy that reads the correction")

    def encoder_only(self) -> None:
        self.encode()

    def step(self, imu, selection, step, generator, camera_ok=True):
        self.begin(imu)
        logits = self.logits() if selection.uses_policy and step > 0 else None
        # streaming is inference: ``learned`` draws from its probability, no Gumbel-Softmax
        decision, prob = selection.decide(
            step, 1, logits=logits, training=False, generator=generator, device=self.device
        )
        used = bool(decision[0] > 0.5) and camera_ok
        blind = None
        if used:
            self.encode()
            if self.tracks_correction and selection.uses_policy:  # only the policy reads it
                blind = self.blind()
        pose = self.update(used)
        if blind is not None:
            self.correct(pose - blind)
        return pose, used, float(prob[0])
