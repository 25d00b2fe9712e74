"""The pretraining run's pairs: training pairs and unseen-world validation pairs from a config."""

from __future__ import annotations

import logging
from pathlib import Path

import yaml
from omegaconf import DictConfig

from vsvio.errors import ConfigError
from vsvio.flow.data import FlowAugment, FlowPairs

logger = logging.getLogger(__name__)


def world_seeds(root: Path) -> dict[str, int]:
    """``{sequence: world seed}`` from a simulated root's ``sim.yaml`` (empty if none)."""
    path = Path(root) / "sim.yaml"
    if not path.is_file():
        return {}
    try:
        records = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("sequences") or {}
    except (OSError, yaml.YAMLError, AttributeError):
        logger.warning("%s: unreadable; cannot check that validation worlds are new", path)
        return {}
    return {
        str(name): int(rec["world_seed"])
        for name, rec in records.items()
        if isinstance(rec, dict) and "world_seed" in rec
    }


def split_sequences(cfg: DictConfig) -> tuple[Path, list[str], Path | None, list[str]]:
    """``(root, training names, validation root or None, validation names)`` of a config.

    Raises:
        ConfigError: no root, or a validation world that is also a training world (by
            sequence name within one root, by ``sim.yaml`` world seed across roots).
        DataError: a root that is not a KITTI-layout dataset.
    """
    from vsvio.data.kitti import discover_sequences
    from vsvio.errors import DataError

    data = cfg.data
    if not data.root:
        raise ConfigError("data.root is not set; give --data ROOT")
    root = Path(data.root)
    if not root.is_dir():
        raise DataError(f"{root}: dataset folder does not exist")
    val_root = Path(data.val_root) if data.val_root else None
    if val_root is not None and not val_root.is_dir():
        raise DataError(f"{val_root}: validation dataset folder does not exist")
    val_names = list(data.val_sequences)
    if val_root is not None and not val_names:
        val_names = discover_sequences(val_root)
    train_names = list(data.train_sequences)
    if not train_names:
        same_root = val_root is None
        train_names = [n for n in discover_sequences(root) if not same_root or n not in val_names]
    if val_root is not None and val_root.resolve() == root.resolve():
        shared_names = sorted(set(train_names) & set(val_names))
        if shared_names:
            raise ConfigError(
                f"data.val_root is data.root and {shared_names} are training sequences; "
                "validation must be unseen worlds"
            )
    elif val_root is not None:
        ours, theirs = world_seeds(root), world_seeds(val_root)
        train_worlds = {ours[n]: n for n in train_names if n in ours}
        shared = [(n, train_worlds[theirs[n]]) for n in val_names if theirs.get(n) in train_worlds]
        if shared:
            val, train = shared[0]
            raise ConfigError(
                f"{val_root}/sequences/{val}: the same world (sim.yaml world_seed) as training "
                f"sequence {train} of {root}; simulate the validation root with another seed"
            )
    return root, train_names, val_root, val_names


def build_pair_sets(cfg: DictConfig) -> tuple[FlowPairs, FlowPairs | None]:
    """``(training pairs, validation pairs or None)`` for a validated config."""
    from vsvio.data.kitti import KITTIOdometry

    root, train_names, val_root, val_names = split_sequences(cfg)
    data, size = cfg.data, tuple(cfg.model.image_size)
    cache = None if data.cache_dir is None else Path(data.cache_dir)
    aug = data.augment
    augment = (
        FlowAugment(aug.flip_prob, aug.brightness, aug.colour, aug.gamma) if aug.enabled else None
    )
    train_seqs = list(KITTIOdometry(root, train_names).sequences.values())
    train = FlowPairs(train_seqs, size, int(data.stride), cache, augment, int(cfg.train.seed))
    val = None
    if val_names:
        val_seqs = list(KITTIOdometry(val_root or root, val_names).sequences.values())
        val = FlowPairs(val_seqs, size, int(data.val_stride), cache)
    else:
        logger.warning("no validation pairs: set data.val_root or data.val_sequences")
    logger.info(
        "%d training pairs (%s), %d validation pairs (%s)",
        len(train), ",".join(train_names), 0 if val is None else len(val), ",".join(val_names),
    )  # fmt: skip
    return train, val
