"""The run config's schema: every key of ``vsvio train``'s config, its type and default.

Plain dataclasses that OmegaConf turns into a typed, closed config (:mod:`vsvio.config`
loads presets and overrides onto them and validates the values). Units are in the comments.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any


class AmpMode(str, enum.Enum):
    """Mixed precision. ``auto``: bf16 on CPU where supported, fp16 on CUDA."""

    off = "off"
    auto = "auto"
    bf16 = "bf16"
    fp16 = "fp16"


@dataclass
class StageConfig:
    """One training stage: ``epochs`` at a constant ``lr`` with one selection strategy."""

    name: str = "stage"
    epochs: int = 1
    lr: float = 1e-4
    selection: str = "learned"
    policy_trainable: bool = True


@dataclass
class DataConfig:
    """Where the training windows come from."""

    dataset: str = "kitti"
    root: str | None = None
    imu_frame: str = "imu"  # "vehicle": rotate the IMU into KITTI's axes through T_cam_imu
    train_sequences: list[str] = field(default_factory=list)
    val_sequences: list[str] = field(default_factory=list)
    window: int = 11  # frames per training window (window - 1 relative poses)
    stride: int = 10  # frames between window starts
    cache_dir: str | None = None  # pre-resized uint8 frame cache; None = decode PNGs
    augment: bool = False
    sample_weights: bool = False  # WindowDataset.sample_weights(): rotation-balanced draws
    workers: int = 0


@dataclass
class OptimizerConfig:
    """Adam.

    ``policy_lr_scale`` multiplies the stage lr for the policy's parameters. The paper uses
    1 over ~56k joint steps; a CPU-sized run has a few hundred steps, and Adam moves each
    logit by about lr per step, so the tiny preset lets the policy learn faster.
    """

    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    weight_decay: float = 0.0
    policy_lr_scale: float = 1.0


@dataclass
class LossConfig:
    """``MSE(t) + angle_weight·MSE(angles) + usage_weight·mean(decisions)``."""

    angle_weight: float = 100.0
    usage_weight: float = 3e-5  # the paper's λ
    # weight of the accumulated-position error over each window's trained gaps, in a gap's
    # units (vsvio.train.losses.segment_translation_mse; not the paper's, 0: off)
    segment_weight: float = 0.0
    # "gain": in learned stages the policy learns each gap's measured gain of vision (both
    # branches run; vsvio.train.policy_teacher) instead of λ's straight-through estimate
    policy_target: str | None = None
    target_usage: float = 0.2  # the share of gaps the teacher gives vision
    policy_weight: float = 1.0  # weight of the policy's cross-entropy against the teacher
    teacher_horizon: int = 1  # gaps over which the teacher measures a gap's gain
    # how training decides under the teacher: "sample" (Bernoulli of p, the paper's
    # inference) or "fire" (integrate-and-fire on p, vsvio.train.policy_teacher.fire)
    teacher_decisions: str = "sample"
    # what the pose network learns from where a stage skips: "taken" (the branch each
    # decision took, as the paper) or "both" (every gap also run and supervised the other
    # way, one step from the same state; under the teacher or a fixed skipping schedule)
    branches: str = "taken"


@dataclass
class TemperatureConfig:
    """Gumbel temperature ``initial·exp(-decay·(epoch - warmup_epochs))``.

    ``warmup_epochs`` is the number of epochs before the first stage whose selection is
    ``learned``; before it the temperature stays at ``initial``.
    """

    initial: float = 5.0
    decay: float = 0.05


@dataclass
class TrainConfig:
    """The loop, its stages and everything the trainer needs to reproduce a run."""

    stages: list[StageConfig] = field(default_factory=lambda: [StageConfig()])
    batch_size: int = 16
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    temperature: TemperatureConfig = field(default_factory=TemperatureConfig)
    selection_override: str | None = None  # baseline: this selection in every stage
    grad_clip: float | None = None  # max global L2 norm of the gradients
    # frame gaps at each window's start run without loss or gradient, so that the trained
    # gaps start from a state that has seen the drive, as in streaming (docs/policy.md)
    burn_in: int = 0
    amp: AmpMode = AmpMode.off
    compile: bool = False
    # the visual encoder's weights stored channels-last, so that oneDNN's convolutions run
    # without re-laying NCHW out on every call (bench/NOTES.md, training speed)
    channels_last: bool = False
    # share of training windows whose inertial feature is zeroed (opt-in): the pose head
    # must then read speed from vision (docs/generalization.md E17; E19 measured that it
    # does not fix the shrunk scale)
    inertial_dropout: float = 0.0
    # exponential moving average of the weights, decay per optimiser step (None: off); the
    # average is what validation scores and the checkpoints publish (vsvio.train.averaging)
    ema_decay: float | None = None
    ema_start: int = 0  # epochs (of the whole run) before the average starts; it copies till then
    # the fresh weights: "torch" (PyTorch's defaults) or "paper" (Kaiming-normal, zero
    # biases, LSTM forget-gate bias 1; vsvio.model.init); a train.flownet encoder replaces
    # its part either way
    init: str = "torch"
    seed: int = 0
    deterministic: bool = True  # torch.use_deterministic_algorithms (exact on CPU)
    device: str = "cpu"
    threads: int | None = None  # torch intra-op CPU threads; None = torch's default
    flownet: str | None = None  # FlowNet-S checkpoint for the visual encoder
    max_steps_per_epoch: int | None = None  # cap (smoke runs, benchmarks)
    val_every: int = 1  # validate every k epochs (and after the last one)
    # keep RUN/epochNNN.pt every k epochs (learning curves, late model selection); None: only
    # last.pt, best.pt and one checkpoint at the end of each stage
    keep_every: int | None = None
    val_selection: str | None = None  # None: the stage's own selection
    val_seed: int = 0
    log_every: int = 10  # TensorBoard scalars every k steps


@dataclass
class RunConfig:
    """Everything one training run needs; saved as ``config.yaml`` in the run folder."""

    preset: str = "tiny"
    model_preset: str = "tiny"
    model: Any = None  # a ModelConfig structured config, filled by :func:`load_config`
    data: DataConfig = field(default_factory=DataConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
