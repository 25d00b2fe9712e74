"""The camera check, which takes a gap blind when its frames cannot show the motion.

Since the models of 2026-12-25 a seen gap's translation comes from vision alone
(``model.inertial_with_vision=false``), so a black or frozen camera costs more than skipping
the encoder: black frames read as no motion, and a frozen camera as a stop (docs/results.md,
robustness). Both are cheap to see on the uint8 frame before the encoder runs, so streaming
takes such a gap blind, from the IMU, whatever the selection decided:

- **blank**: the frame has (almost) no contrast: the standard deviation of a grid of its
  pixels is below :data:`BLANK_STD` digital numbers (a black, white or lens-capped frame);
- **frozen**: the frame repeats the previous one on every pixel of that grid (about 1,500
  values), which a real sensor's noise never does (a driver re-delivering its last buffer);
- **stale**: the pair's first frame was frozen or blank, so the pair spans more than one
  gap of motion, or none that can be seen (the first gap after a fault).

Both tests read the same grid of about 16 × 32 pixels per channel, so the check costs about
the same at any input size (tens of µs a frame on the 2-core EPYC of 2026-12-25: a few per
cent of a skipped frame of ``tiny``, and nothing against the encoder it saves).
"""

from __future__ import annotations

import torch

#: Below this pixel standard deviation (8-bit digital numbers) a frame shows no texture.
BLANK_STD = 2.0
#: Both tests read a grid of about this many rows and columns of the frame (every channel),
#: so that their cost does not grow with the model's input size.
GRID = (16, 32)


def grid_of(frame: torch.Tensor) -> torch.Tensor:
    """The pixels of ``frame`` ``(3, h, w)`` on the check's grid, as a new tensor."""
    h, w = frame.shape[-2:]
    return frame[..., :: max(1, h // GRID[0]), :: max(1, w // GRID[1])].clone()


def frame_fault(grid: torch.Tensor, previous: torch.Tensor | None) -> str | None:
    """``"blank"``, ``"frozen"`` or ``None`` (healthy) for one frame's :func:`grid_of`, given
    the previous frame's (``None`` for the first)."""
    if float(grid.float().std()) < BLANK_STD:
        return "blank"
    if previous is not None and torch.equal(grid, previous):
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
        """Take the next ``(3, h, w)`` uint8 frame; the fault of the gap it closes (``None``:
        vision may run).

        The first frame closes no gap; its own fault is kept for the gap after it.
        """
        grid = grid_of(frame)  # a copy: a caller may refill the same buffer for every frame
        fault = frame_fault(grid, self._previous)
        first = self._previous is None
        gap_fault = fault or ("stale" if self._previous_fault else None)
        self._previous, self._previous_fault = grid, fault
        if first:
            return None
        self.faults += gap_fault is not None
        return gap_fault
