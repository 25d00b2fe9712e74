"""Optical-flow accuracy: mean end-point error and the share of bad pixels, and its baseline.

EPE is the Euclidean distance (px) between the predicted and the true flow, averaged over
every valid pixel of a set of pairs (pixels, not pairs, are the unit, as in the KITTI and
FlyingChairs tables). "Outliers" are the valid pixels with EPE above a threshold (3 px). The
zero-flow prediction gives the baseline a flow network has to beat: its EPE is the mean true
flow magnitude.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from vsvio.flow.loss import end_point_error


@dataclass
class EPEStats:
    """Running sums over valid pixels.

    Attributes:
        threshold: px; an EPE above it counts as an outlier.
        epe_sum: summed EPE (px).
        outliers: pixels with EPE > ``threshold``.
        pixels: valid pixels seen.
        pairs: frame pairs seen.
    """

    threshold: float = 3.0
    epe_sum: float = 0.0
    outliers: int = 0
    pixels: int = 0
    pairs: int = 0

    def add(self, pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> None:
        """Add a batch: ``pred``/``target`` ``(B, 2, h, w)`` px, ``valid`` ``(B, h, w)`` bool."""
        epe = end_point_error(pred.float(), target.float())[valid]
        # float64 sums: a run adds millions of pixels
        self.epe_sum += float(epe.double().sum())
        self.outliers += int((epe > self.threshold).sum())
        self.pixels += int(valid.sum())
        self.pairs += int(target.shape[0])

    @property
    def epe(self) -> float:
        """Mean EPE (px) over valid pixels; NaN before any."""
        return self.epe_sum / self.pixels if self.pixels else float("nan")

    @property
    def outlier_fraction(self) -> float:
        """Share of valid pixels with EPE above the threshold; NaN before any."""
        return self.outliers / self.pixels if self.pixels else float("nan")


@dataclass
class FlowScores:
    """A network's EPE on a set of pairs beside the zero-flow baseline on the same pixels."""

    model: EPEStats = field(default_factory=EPEStats)
    zero: EPEStats = field(default_factory=EPEStats)

    @classmethod
    def with_threshold(cls, threshold: float) -> FlowScores:
        return cls(EPEStats(threshold), EPEStats(threshold))

    def add(self, pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> None:
        """Score a batch (see :meth:`EPEStats.add`) and the zero flow on it."""
        self.model.add(pred, target, valid)
        self.zero.add(torch.zeros_like(target), target, valid)

    def to_dict(self, prefix: str) -> dict[str, float | int]:
        """``{prefix}epe``, ``{prefix}outliers`` (fraction), their ``zero`` twins, pairs."""
        return {
            f"{prefix}epe": self.model.epe,
            f"{prefix}outliers": self.model.outlier_fraction,
            f"{prefix}zero_epe": self.zero.epe,
            f"{prefix}zero_outliers": self.zero.outlier_fraction,
            f"{prefix}pairs": self.model.pairs,
            f"{prefix}pixels": self.model.pixels,
        }


@torch.no_grad()
def score_flow(model, loader, device: torch.device, threshold: float = 3.0) -> FlowScores:
    """EPE of ``model`` (a :class:`~vsvio.flow.network.FlowNetS`, eval mode) over ``loader``.

    Args:
        model: the network; put in eval mode here (BatchNorm running statistics).
        loader: batches of :class:`~vsvio.flow.data.FlowPairs` items.
        device: where the network runs.
        threshold: outlier threshold (px).

    Returns:
        :class:`FlowScores` at the network's input resolution.
    """
    model.eval()
    scores = FlowScores.with_threshold(threshold)
    for batch in loader:
        images = batch["images"].to(device)
        target, valid = batch["flow"].to(device), batch["valid"].to(device)
        pred = model.full_resolution(model(images)[0], tuple(target.shape[-2:]))
        scores.add(pred, target, valid)
    return scores
