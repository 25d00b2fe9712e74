"""The run's data: training windows, their sampler and loader, and validation sequences."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from torch.utils.data import DataLoader

from vsvio.errors import ConfigError
from vsvio.train.distributed import DistInfo
from vsvio.train.sampling import EpochSampler

logger = logging.getLogger(__name__)


def build_loaders(
    cfg: DictConfig, info: DistInfo
) -> tuple[Any, EpochSampler, DataLoader, torch.Generator, list]:
    """Build ``(train windows, sampler, loader, loader generator, validation sequences)``.

    The loader's generator is re-seeded by the trainer every epoch from ``(seed, epoch)``,
    which fixes the DataLoader workers' seeds; the sampler fixes the order.
    """
    from vsvio.data.augment import Augment
    from vsvio.data.image_files import check_files
    from vsvio.data.registry import build_dataset
    from vsvio.data.windows import WindowDataset

    data = cfg.data
    if not data.root:
        raise ConfigError("data.root is not set; give --data ROOT")
    if not data.train_sequences:
        raise ConfigError("data.train_sequences is empty; give --train-seqs 00,01")
    root = Path(data.root)
    frame = str(data.imu_frame)
    train = build_dataset(
        data.dataset, root, list(data.train_sequences), imu_frame=frame, require_poses=True
    )
    windows = WindowDataset(
        list(train.sequences.values()),
        image_size=tuple(cfg.model.image_size),
        window=int(data.window),
        stride=int(data.stride),
        cache_dir=None if data.cache_dir is None else Path(data.cache_dir),
        augment=Augment() if data.augment else None,
        seed=int(cfg.train.seed),
    )
    if data.cache_dir is not None and info.is_main:
        windows.build_cache()  # once, before workers fork; other ranks reuse the files
    weights = windows.sample_weights() if data.sample_weights else None
    sampler = EpochSampler(
        windows, info.world_size, info.rank, seed=int(cfg.train.seed), weights=weights
    )
    generator = torch.Generator()
    loader = DataLoader(
        windows,
        batch_size=int(cfg.train.batch_size),
        sampler=sampler,
        num_workers=int(data.workers),
        drop_last=True,  # a batch of one would break the BatchNorm layers
        pin_memory=info.device.type == "cuda",
        generator=generator,
        persistent_workers=False,  # workers must see each epoch's set_epoch()
    )
    val = []
    if data.val_sequences:
        val_set = build_dataset(
            data.dataset, root, list(data.val_sequences), imu_frame=frame, require_poses=True
        )
        val = list(val_set.sequences.values())
    # A damaged frame must fail now, before the run folder exists, not mid-epoch; the cache
    # build above has already decoded the training frames.
    unchecked = [*([] if data.cache_dir is not None else windows.sequences), *val]
    check_files([path for seq in unchecked for path in seq.image_paths])
    return windows, sampler, loader, generator, val
