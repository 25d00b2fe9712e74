"""The camera check, which takes a gap blind when its frames cannot show the motion.

Since the models of 2026-12-25 a seen gap's translation comes from vision alone
(``model.inertial_with_vision=false``), so a black or frozen camera costs more than skipping
the encoder: black frames read as no motion, and a frozen camera as a stop (docs/results.md,
robustness). Both are cheap to see on the uint8 frame before the encoder runs, so streaming
takes such a gap blind, from the IMU, whatever the selection decided:

- **blank**: the frame has (almost) no contrast: its pixels' standard deviation is below
  :data:`BLANK_STD` digital numbers (a black, white or lens-capped frame);
- **frozen**: the frame repeats the previous one to the bit, which a real sensor's noise
  never does (a driver re-delivering its last buffer);
- **stale**: the pair's first frame was frozen or blank, so the pair spans more than one
  gap of motion, or none that can be seen (the first gap after a fault).

The check costs one pass over the frame at the model's size (64×208×3 for ``tiny``), against
millions of multiply-adds for the encoder, and nothing when the camera is healthy beyond
that pass.
"""

from __future__ import annotations

import torch

#: Below this pixel standard deviation (8-bit digital numbers) a frame shows no texture.
BLANK_STD = 2.0


def frame_fault(frame: torch.Tensor, previous: torch.Tensor | None) -> str | None:
    """``"blank"``, ``"frozen"`` or ``None`` (healthy) for one ``(3, h, w)`` uint8 frame."""
    if float(frame.float().std()) < BLANK_STD:
        return "blank"
    if previous is not None and torch.equal(frame, previous):
        return "frozen"
    return None


class CameraCheck:
    """Follows a stream's frames and says, for each gap, why vision cannot see it.

    Attributes:
        faults: gaps taken blind by the check since :meth:`reset`.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._previous: torch.Tensor | None = None
        self._previous_fault: str | None = None
        self.faults = 0

    def push(self, frame: torch.Tensor) -> str | None:
        """Take the next frame; the fault of the gap it closes (``None``: vision may run).

        The first frame closes no gap; its own fault is kept for the gap after it.
        """
        fault = frame_fault(frame, self._previous)
        first = self._previous is None
        gap_fault = fault or ("stale" if self._previous_fault else None)
        # a copy: a caller may refill the same buffer for every frame
        self._previous, self._previous_fault = frame.clone(), fault
        if first:
            return None
        self.faults += gap_fault is not None
        return gap_fault
