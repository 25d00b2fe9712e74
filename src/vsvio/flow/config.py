"""The flow-pretraining config: model + data + training, as structured OmegaConf dataclasses.

It is built like ``vsvio train``'s run config (:mod:`vsvio.config`): defaults in code, a
preset YAML from ``vsvio/presets/flow/`` over them, ``--set a.b=c`` over that, every rule
checked in :func:`validate_flow_config`, and the result saved as ``config.yaml`` in the run
folder. The ``model`` section is the VIO :class:`~vsvio.model.config.ModelConfig` of
``model_preset``, so that the encoder pretrained here is the one ``vsvio train`` builds; of
it the flow network uses ``image_size``, ``visual_width`` and ``visual_dropout``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from vsvio.config import (
    check_training_rules,
    model_config,
    read_preset,
    read_yaml_mapping,
    structured_config,
)
from vsvio.errors import ConfigError
from vsvio.flow.loss import MULTISCALE_WEIGHTS
from vsvio.flow.network import DIV_FLOW

#: Package folder of the flow presets (``tiny``, ``paper``).
FLOW_PRESETS = "presets/flow"


@dataclass
class FlowAugmentConfig:
    """Training augmentation (:class:`vsvio.flow.data.FlowAugment`)."""

    enabled: bool = True
    flip_prob: float = 0.5
    brightness: float = 0.2
    colour: float = 0.1
    gamma: float = 0.2


@dataclass
class FlowDataConfig:
    """Where the pairs come from.

    Validation measures worlds the training never saw: either the sequences of another root
    (``val_root``, e.g. simulated with another seed; all of them unless ``val_sequences``
    names some) or ``val_sequences`` of ``root`` that are not training sequences.
    """

    root: str | None = None
    train_sequences: list[str] = field(default_factory=list)  # empty: all of root but val
    val_root: str | None = None
    val_sequences: list[str] = field(default_factory=list)
    stride: int = 1  # every k-th training pair of each sequence
    val_stride: int = 1  # every k-th validation pair
    cache_dir: str | None = None  # pre-resized uint8 frame cache; None = decode PNGs
    augment: FlowAugmentConfig = field(default_factory=FlowAugmentConfig)
    workers: int = 0


@dataclass
class FlowTrainConfig:
    """The loop: Adam, a step learning-rate schedule, FlowNet's multi-scale EPE loss."""

    epochs: int = 10
    lr: float = 1e-4
    lr_decay_epochs: list[int] = field(default_factory=list)  # multiply lr by lr_decay here
    lr_decay: float = 0.5
    batch_size: int = 8
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 4e-4
    loss_weights: list[float] = field(default_factory=lambda: list(MULTISCALE_WEIGHTS))
    div_flow: float = DIV_FLOW
    grad_clip: float | None = None
    outlier_px: float = 3.0  # EPE above which a pixel counts as an outlier
    seed: int = 0
    deterministic: bool = True
    device: str = "cpu"
    threads: int | None = None
    max_steps_per_epoch: int | None = None
    val_every: int = 1
    val_batch_size: int = 16
    log_every: int = 10


@dataclass
class FlowPretrainConfig:
    """Everything one pretraining run needs; saved as ``config.yaml`` in the run folder."""

    preset: str = "tiny"
    model_preset: str = "tiny"
    model: Any = None  # a ModelConfig structured config, filled from model_preset
    data: FlowDataConfig = field(default_factory=FlowDataConfig)
    train: FlowTrainConfig = field(default_factory=FlowTrainConfig)


def load_flow_config(preset: str = "tiny", overrides: list[str] | None = None) -> DictConfig:
    """Resolve a flow preset (name or YAML path) plus ``--set`` overrides; validated.

    Raises:
        ConfigError: unknown preset or key, wrong type, invalid value.
    """
    source, raw = read_preset(preset, FLOW_PRESETS)
    cfg = structured_config(
        FlowPretrainConfig, raw, source, overrides, default_preset=Path(preset).stem
    )
    validate_flow_config(cfg, f"{source} with --set" if overrides else source)
    return cfg


def load_flow_run_config(path: Path) -> DictConfig:
    """Read a pretraining run's ``config.yaml`` back (``--resume``)."""
    cfg = structured_config(FlowPretrainConfig, read_yaml_mapping(path), str(path))
    validate_flow_config(cfg, str(path))
    return cfg


def validate_flow_config(cfg: DictConfig, source: str = "config") -> None:
    """Check what types alone cannot (ranges, lengths); the rules ``vsvio train`` shares
    are :func:`vsvio.config.check_training_rules`.

    Raises:
        ConfigError: naming ``source`` and the offending key.
    """
    model_config(cfg, source)
    train, data = cfg.train, cfg.data

    def bad(key: str, problem: str) -> ConfigError:
        return ConfigError(f"{source}: {key}: {problem}")

    if train.epochs < 1:
        raise bad("train.epochs", f"must be ≥ 1, got {train.epochs}")
    if not train.lr > 0:
        raise bad("train.lr", f"must be > 0, got {train.lr}")
    if any(e < 1 for e in train.lr_decay_epochs):
        raise bad("train.lr_decay_epochs", "epochs are counted from 1")
    if not 0 < train.lr_decay <= 1:
        raise bad("train.lr_decay", f"must be in (0, 1], got {train.lr_decay}")
    check_training_rules(cfg, source, betas="train.betas")
    if train.val_batch_size < 1:
        raise bad("train.val_batch_size", f"must be ≥ 1, got {train.val_batch_size}")
    if train.weight_decay < 0:
        raise bad("train.weight_decay", "must be ≥ 0")
    if len(train.loss_weights) != len(MULTISCALE_WEIGHTS) or min(train.loss_weights) < 0:
        raise bad("train.loss_weights", "needs 5 weights ≥ 0 (flow2 … flow6)")
    if not train.div_flow > 0:
        raise bad("train.div_flow", "must be > 0")
    if not train.outlier_px > 0:
        raise bad("train.outlier_px", "must be > 0")
    if data.val_stride < 1:
        raise bad("data.val_stride", f"must be ≥ 1, got {data.val_stride}")
    aug = data.augment
    if not 0 <= aug.flip_prob <= 1:
        raise bad("data.augment.flip_prob", f"must be in [0, 1], got {aug.flip_prob}")
    for key in ("brightness", "colour", "gamma"):
        if not 0 <= aug[key] < 1:
            raise bad(f"data.augment.{key}", f"must be in [0, 1), got {aug[key]}")
    if data.val_root is None:
        shared = sorted(set(data.train_sequences) & set(data.val_sequences))
        if shared:
            raise bad(
                "data.val_sequences",
                f"{shared} are also training sequences; validation must be unseen worlds",
            )
