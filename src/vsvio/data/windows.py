"""Training windows: sub-sequences of T+1 frames with their IMU and relative GT poses."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from vsvio.conventions import IMU_PER_FRAME
from vsvio.data.augment import Augment
from vsvio.data.cache import FrameCache
from vsvio.data.sequence import Sequence
from vsvio.errors import DataError

logger = logging.getLogger(__name__)


def window_slices(
    seq: Sequence, rel_poses: np.ndarray, start: int, gaps: int
) -> tuple[np.ndarray, np.ndarray]:
    """The IMU and relative GT of the window of ``gaps`` frame gaps starting at frame ``start``.

    This is the one place that pairs IMU samples with frames: sample ``10k`` is frame ``k``.

    Returns:
        ``(imu (10·gaps+1, 6), rel_poses (gaps, 6))`` views.
    """
    imu = seq.imu[IMU_PER_FRAME * start : IMU_PER_FRAME * (start + gaps) + 1]
    return imu, rel_poses[start : start + gaps]


def rotation_magnitudes(rel_poses: np.ndarray, starts: np.ndarray, gaps: int) -> np.ndarray:
    """Mean rotation angle (degrees) per frame gap of each window.

    Args:
        rel_poses: ``(N-1, 6)`` relative poses of one sequence.
        starts: ``(W,)`` first gap of each window.
        gaps: T, gaps per window.

    Returns:
        ``(W,)`` degrees.
    """
    from vsvio.geometry import rotation_angle, rotation_from_euler

    angles = np.degrees(rotation_angle(rotation_from_euler(rel_poses[:, :3])))
    csum = np.concatenate([[0.0], np.cumsum(angles)])
    return (csum[starts + gaps] - csum[starts]) / gaps


def inverse_density_weights(values: np.ndarray, bins: int = 10, sigma: float = 2.0) -> np.ndarray:
    """Weights ∝ 1 / (Gaussian-smoothed histogram density) of each value's bin.

    Rare values (sharp turns) get large weights, common ones (straight driving) small ones;
    the smoothing stops an almost-empty bin from getting an absurd weight. The weights are
    scaled to mean 1.

    Args:
        values: ``(W,)`` one scalar per sample.
        bins: histogram bins over ``[min, max]``.
        sigma: Gaussian smoothing in bins.

    Returns:
        ``(W,)`` float64, positive, mean 1.
    """
    from scipy.ndimage import gaussian_filter1d

    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return values
    counts, edges = np.histogram(values, bins=bins)
    smoothed = gaussian_filter1d(counts.astype(np.float64), sigma=sigma, mode="constant")
    which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
    density = np.maximum(smoothed[which], 1e-12)
    weights = 1.0 / density
    return weights / weights.mean()


class WindowDataset(torch.utils.data.Dataset):
    """Windows of ``window = T+1`` frames for training.

    Args:
        sequences: sequences with images and GT poses.
        image_size: ``(h, w)`` model input size.
        window: frames per window (T+1); default 11.
        stride: frames between the starts of consecutive windows.
        cache_dir: folder for the resized-frame cache (:class:`FrameCache`); ``None``
            decodes the PNGs for every window.
        augment: training augmentation, or ``None``.
        seed: seeds the augmentation; each item draws from ``(seed, epoch, index)`` so that
            results do not depend on the number of workers.

    Items are dicts: ``"images"`` ``(T+1, 3, h, w)`` float32 ``x/255 - 0.5``, ``"imu"``
    ``(10T+1, 6)`` float32, ``"poses"`` ``(T, 6)`` float32 relative GT.
    """

    def __init__(
        self,
        sequences: list[Sequence],
        image_size: tuple[int, int],
        window: int = 11,
        stride: int = 1,
        cache_dir: Path | None = None,
        augment: Augment | None = None,
        seed: int = 0,
    ) -> None:
        if window < 2:
            raise DataError(f"window must hold at least 2 frames, got {window}")
        if stride < 1:
            raise DataError(f"stride must be at least 1, got {stride}")
        self.sequences = list(sequences)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.window = window
        self.stride = stride
        self.augment = augment
        self.seed = seed
        self.epoch = 0
        self._rel: list[np.ndarray] = []
        index: list[tuple[int, int]] = []
        for s, seq in enumerate(self.sequences):
            if seq.poses is None:
                raise DataError(f"sequence {seq.name}: training windows need ground-truth poses")
            if not seq.has_images:
                raise DataError(f"sequence {seq.name}: training windows need images")
            self._rel.append(seq.relative_poses())
            if len(seq) < window:
                logger.warning("sequence %s: %d frames < window %d", seq.name, len(seq), window)
            index.extend((s, start) for start in range(0, len(seq) - window + 1, stride))
        if not index:
            raise DataError(f"no window of {window} frames fits the given sequences")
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

    def build_cache(self, progress: bool = False) -> None:
        """Build every sequence's frame cache now (otherwise the first access does it)."""
        for cache in self.caches or []:
            cache.build(progress=progress)

    def _images(self, s: int, start: int) -> torch.Tensor:
        stop = start + self.window
        if self.caches is not None:
            return torch.from_numpy(self.caches[s].frames(start, stop))
        from vsvio.data.preprocess import resize_uint8

        seq = self.sequences[s]
        frames = [resize_uint8(seq.load_image(k), self.image_size) for k in range(start, stop)]
        return torch.stack(frames)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        from vsvio.data.preprocess import normalize

        if not 0 <= i < len(self):
            raise IndexError(i)
        s, start = (int(v) for v in self._index[i])
        gaps = self.window - 1
        seq = self.sequences[s]
        images = self._images(s, start)
        imu, poses = window_slices(seq, self._rel[s], start, gaps)
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, self.epoch, i])
            images, imu, poses = self.augment(images, imu, poses, rng)
        return {
            "images": normalize(images),
            "imu": torch.as_tensor(imu, dtype=torch.float32),
            "poses": torch.as_tensor(poses, dtype=torch.float32),
        }

    def rotation_magnitudes(self) -> np.ndarray:
        """``(len(self),)`` mean GT rotation per gap (degrees) of each window."""
        out = np.empty(len(self))
        for s in range(len(self.sequences)):
            mask = self._index[:, 0] == s
            out[mask] = rotation_magnitudes(self._rel[s], self._index[mask, 1], self.window - 1)
        return out

    def sample_weights(self, bins: int = 10, sigma: float = 2.0) -> np.ndarray:
        """Per-window sampling weights: inverse smoothed histogram of rotation magnitude.

        Use with ``torch.utils.data.WeightedRandomSampler``. See
        :func:`inverse_density_weights`.
        """
        return inverse_density_weights(self.rotation_magnitudes(), bins=bins, sigma=sigma)
