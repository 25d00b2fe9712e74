"""Frame pairs with their ground-truth optical flow, as the flow pretraining reads them.

A sequence of the KITTI layout (the simulator's ``vsvio simulate … --flow``) has N frames in
``image_2/`` and N-1 flows in ``flow_2/%06d.png`` (KITTI flow PNG, the forward flow from
frame t to t+1, see :mod:`vsvio.data.flow_io`). Pair t is ``(frame t, frame t+1, flow t)``.

The frames go through the VIO model's one image path
(:func:`vsvio.data.preprocess.resize_uint8`, then :func:`~vsvio.data.preprocess.normalize`),
so that the pretrained encoder sees what ``vsvio train`` feeds it. When the files' resolution
differs from the model's input size, the flow is resized with the frames: ``u`` scales by the
width ratio and ``v`` by the height ratio, and the valid mask is resampled by nearest
neighbour.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from vsvio.data.augment import photometric
from vsvio.data.cache import FrameCache
from vsvio.data.sequence import Sequence
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

FLOW_DIR = "flow_2"


def flow_files(sequence: Sequence) -> list[Path]:
    """The N-1 flow files of a sequence, checked to exist.

    Raises:
        DataError: no ``flow_2`` folder (a hint to simulate with ``--flow``), or a missing file.
    """
    if not sequence.has_images:
        raise DataError(f"sequence {sequence.name}: flow pretraining needs images")
    folder = sequence.image_paths[0].parent.parent / FLOW_DIR
    if not folder.is_dir():
        raise DataError(
            f"{folder}: no optical flow for sequence {sequence.name} "
            "(simulate it with `vsvio simulate … --flow`)"
        )
    paths = [folder / f"{t:06d}.png" for t in range(len(sequence) - 1)]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise DataError(
            f"{missing[0]}: flow file missing ({len(missing)} of the {len(paths)} flows from "
            f"frame t to t+1 of sequence {sequence.name} are absent)"
        )
    return paths


def resize_flow(
    flow: np.ndarray, valid: np.ndarray, size: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """A flow field at the model's input size.

    Args:
        flow: ``(H, W, 2)`` float px ``[u, v]``.
        valid: ``(H, W)`` bool.
        size: ``(h, w)`` target size.

    Returns:
        ``(flow (2, h, w) float32 px at the new size, valid (h, w) bool)``. Flow values are
        bilinear averages of the valid pixels only (antialiased when shrinking), so invalid
        zeros do not bleed into the border of a valid region.
    """
    field = torch.from_numpy(np.ascontiguousarray(flow, dtype=np.float32)).permute(2, 0, 1)
    mask = torch.from_numpy(np.ascontiguousarray(valid, dtype=bool))
    height, width = mask.shape
    h, w = int(size[0]), int(size[1])
    if (height, width) == (h, w):
        return field.contiguous(), mask
    weight = mask[None, None].float()
    kwargs = {"size": (h, w), "mode": "bilinear", "align_corners": False, "antialias": True}
    total = F.interpolate(field[None] * weight, **kwargs)[0]
    norm = F.interpolate(weight, **kwargs)[0]
    near = F.interpolate(weight, size=(h, w), mode="nearest")[0, 0] > 0.5
    ok = near & (norm[0] > 1e-6)
    scale = torch.tensor([w / width, h / height], dtype=torch.float32).view(2, 1, 1)
    resized = torch.where(ok, total / norm.clamp_min(1e-6), 0.0) * scale
    return resized, ok


def flip_pair(
    images: torch.Tensor, flow: torch.Tensor, valid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mirror a pair left↔right: ``images (2, 3, h, w)``, ``flow (2, h, w)``, ``valid (h, w)``.

    A mirrored scene moves the other way horizontally, so ``u`` changes sign; ``v`` does not.
    """
    flipped = flow.flip(-1)
    flipped = torch.stack([-flipped[0], flipped[1]])
    return images.flip(-1), flipped, valid.flip(-1)


@dataclass
class FlowAugment:
    """Training-time augmentation of one pair.

    Attributes:
        flip_prob: probability of a horizontal flip (:func:`flip_pair`).
        brightness: see :func:`vsvio.data.augment.photometric` (one draw for both frames).
        colour: see :func:`vsvio.data.augment.photometric`.
        gamma: see :func:`vsvio.data.augment.photometric`.
    """

    flip_prob: float = 0.5
    brightness: float = 0.2
    colour: float = 0.1
    gamma: float = 0.2

    def __call__(
        self,
        images: torch.Tensor,
        flow: torch.Tensor,
        valid: torch.Tensor,
        rng: np.random.Generator,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Augment ``(images (2, 3, h, w) uint8, flow (2, h, w), valid (h, w))``."""
        if rng.random() < self.flip_prob:
            images, flow, valid = flip_pair(images, flow, valid)
        if self.brightness or self.colour or self.gamma:
            images = photometric(images, rng, self.brightness, self.colour, self.gamma)
        return images, flow, valid


class FlowPairs(torch.utils.data.Dataset):
    """The frame pairs of some sequences with their flow.

    Args:
        sequences: sequences with images and ``flow_2``.
        image_size: ``(h, w)`` model input size.
        stride: take every ``stride``-th pair of each sequence.
        cache_dir: resized-frame cache (:class:`~vsvio.data.cache.FrameCache`), or ``None``.
        augment: training augmentation, or ``None``.
        seed: each item's augmentation draws from ``(seed, epoch, index)``, so results do not
            depend on the number of workers.

    Items are dicts: ``"images"`` ``(6, h, w)`` float32 (frames t and t+1 normalised and
    stacked), ``"flow"`` ``(2, h, w)`` float32 px, ``"valid"`` ``(h, w)`` bool.
    """

    def __init__(
        self,
        sequences: list[Sequence],
        image_size: tuple[int, int],
        stride: int = 1,
        cache_dir: Path | None = None,
        augment: FlowAugment | None = None,
        seed: int = 0,
    ) -> None:
        if stride < 1:
            raise DataError(f"pair stride must be at least 1, got {stride}")
        self.sequences = list(sequences)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0
        self.flows = [flow_files(seq) for seq in self.sequences]
        index = [(s, t) for s, paths in enumerate(self.flows) for t in range(0, len(paths), stride)]
        if not index:
            raise DataError("no frame pair with flow in the given sequences")
        self._index = np.asarray(index, dtype=np.int64)
        self.caches = (
            None
            if cache_dir is None
            else [FrameCache(Path(cache_dir), seq, self.image_size) for seq in self.sequences]
        )

    def __len__(self) -> int:
        return len(self._index)

    def set_epoch(self, epoch: int) -> None:
        """Change the augmentation draws (call once per epoch, before iterating)."""
        self.epoch = int(epoch)

    def build_cache(self) -> None:
        """Build every sequence's frame cache now (otherwise the first access does it)."""
        for cache in self.caches or []:
            cache.build()

    def _frames(self, s: int, t: int) -> torch.Tensor:
        if self.caches is not None:
            return torch.from_numpy(self.caches[s].frames(t, t + 2))
        from vsvio.data.preprocess import resize_uint8

        seq = self.sequences[s]
        return torch.stack([resize_uint8(seq.load_image(k), self.image_size) for k in (t, t + 1)])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        from vsvio.data.flow_io import read_flow
        from vsvio.data.preprocess import normalize

        if not 0 <= i < len(self):
            raise IndexError(i)
        s, t = (int(v) for v in self._index[i])
        images = self._frames(s, t)
        flow, valid = resize_flow(*read_flow(self.flows[s][t]), self.image_size)
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, self.epoch, i])
            images, flow, valid = self.augment(images, flow, valid, rng)
        return {"images": normalize(images).flatten(0, 1), "flow": flow, "valid": valid}
