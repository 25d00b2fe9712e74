"""The model's one config dataclass and its presets.

Sizes follow the paper (Yang et al., "Efficient Deep Visual and Inertial Odometry with
Adaptive Visual Modality Selection", ECCV 2022) for ``paper``; ``tiny`` is small enough to
train on two CPU cores in minutes. A config round-trips through a plain dict
(:meth:`ModelConfig.to_dict` / :meth:`ModelConfig.from_dict`) so that checkpoints stay
loadable with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from vsvio.errors import ModelError

FusionKind = Literal["cat", "soft", "hard"]
FUSIONS: tuple[str, ...] = ("cat", "soft", "hard")
PolicyNorm = Literal["batch", "layer"]
POLICY_NORMS: tuple[str, ...] = ("batch", "layer")
RotationPrior = Literal["none", "gyro"]
ROTATION_PRIORS: tuple[str, ...] = ("none", "gyro")


@dataclass
class ModelConfig:
    """Every size of the VIO network.

    Attributes:
        image_size: ``(h, w)`` model input in pixels (both frames of a pair).
        visual_width: channel multiplier of the FlowNet-S encoder (1.0 = 64 … 1024).
        visual_dropout: dropout after each conv block of the encoder.
        v_dim: visual feature length.
        imu_channels: output channels of the three inertial conv1d layers.
        imu_dropout: dropout after each inertial conv block.
        i_dim: inertial feature length.
        fusion: ``cat`` (paper default), ``soft`` or ``hard`` attention fusion.
        lstm_hidden: hidden size of every LSTM layer.
        lstm_layers: number of stacked LSTM layers.
        lstm_dropout: dropout between LSTM layers and on the LSTM output.
        regressor_hidden: hidden width of the pose MLP (→ 6).
        policy_hidden: the two hidden widths of the policy MLP (→ 2 logits).
        policy_norm: normalisation inside the policy MLP: ``batch`` (the paper's BatchNorm,
            needed to import its checkpoints) or ``layer``. BatchNorm over small batches makes
            the policy's training-mode probabilities (batch statistics) differ from its
            inference-mode ones (running statistics); LayerNorm behaves the same in both.
        policy_standardize: standardise each policy input feature with running statistics
            before the MLP (:class:`vsvio.model.policy.RunningStandardize`); the paper feeds
            the raw ``[x_imu, h_prev]``.
        policy_detach_inertial: the policy's gradient stops at the inertial feature, as in
            the paper (``false``: the usage penalty also trains the inertial encoder).
        policy_correction: the policy also reads the last visual gap's correction: the
            pose of that gap with vision minus its pose without (``(6,)``, zeros before the
            first). Every visual gap then runs one blind LSTM step and regressor more (no
            encoder); docs/policy.md P10.
        rotation_prior: ``none`` (the paper: the regressor outputs the whole rotation) or
            ``gyro`` (it outputs a correction to the gyro's integrated rotation of the gap;
            :mod:`vsvio.model.gyro_prior`).
        rotation_residual_scale: under ``rotation_prior=gyro``, the regressor's three angle
            outputs are multiplied by this before the gyro's angles are added. The correction
            a gyro needs is ~1e-4 rad a gap, while Adam moves every weight by about its
            learning rate a step, whatever the gradient's size: at scale 1 the regressed
            correction jitters by ~1e-3 rad a gap and its drift dominates t_rel
            (docs/generalization.md, E24). A small scale shrinks that jitter and the untrained
            correction by the same factor; 1.0 keeps older checkpoints' behaviour.
        rotation_residual_full_gradient: the scale acts on the forward pass only: the
            rotation loss reaches the regressor and the LSTM as if unscaled (its gradient is
            otherwise divided by the scale too). Inference is the same either way; an
            experiment of E24 (docs/generalization.md).
        inertial_with_vision: the LSTM reads the inertial feature on every gap (the paper);
            ``false``: only on the gaps whose frame pair is not encoded, so a seen gap's
            input is ``[fv, 0]`` and its translation comes from vision alone (the gyro prior
            still adds its rotation, the policy still reads the inertial feature). No
            parameter depends on it, so a trained model can be switched either way. On
            unseen drives the inertial feature on a seen gap pulls the speed towards the
            training mean (docs/generalization.md, E31–E34).
    """

    image_size: tuple[int, int] = (256, 512)
    visual_width: float = 1.0
    visual_dropout: float = 0.2
    v_dim: int = 512
    imu_channels: tuple[int, int, int] = (64, 128, 256)
    imu_dropout: float = 0.0
    i_dim: int = 256
    fusion: FusionKind = "cat"
    lstm_hidden: int = 1024
    lstm_layers: int = 2
    lstm_dropout: float = 0.2
    regressor_hidden: int = 128
    policy_hidden: tuple[int, int] = field(default=(256, 32))
    policy_norm: PolicyNorm = "batch"
    policy_standardize: bool = False
    policy_detach_inertial: bool = True
    policy_correction: bool = False
    rotation_prior: RotationPrior = "none"
    rotation_residual_scale: float = 1.0
    rotation_residual_full_gradient: bool = False
    inertial_with_vision: bool = True

    def __post_init__(self) -> None:
        # Plain dicts (YAML, checkpoints) carry lists; normalise to tuples first.
        self.image_size = tuple(int(v) for v in self.image_size)  # type: ignore[assignment]
        self.imu_channels = tuple(int(v) for v in self.imu_channels)  # type: ignore[assignment]
        self.policy_hidden = tuple(int(v) for v in self.policy_hidden)  # type: ignore[assignment]
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ModelError` for any size that cannot build a model."""
        h_w = self.image_size
        if len(h_w) != 2 or min(h_w) < 16:
            raise ModelError(f"model.image_size must be (h, w) with both >= 16, got {h_w}")
        if not 0.0 < self.visual_width <= 4.0:
            raise ModelError(f"model.visual_width must be in (0, 4], got {self.visual_width}")
        for name in ("v_dim", "i_dim", "lstm_hidden", "lstm_layers", "regressor_hidden"):
            if int(getattr(self, name)) < 1:
                raise ModelError(f"model.{name} must be a positive integer")
        if len(self.imu_channels) != 3 or min(self.imu_channels) < 1:
            raise ModelError(f"model.imu_channels must be 3 positive ints, got {self.imu_channels}")
        if len(self.policy_hidden) != 2 or min(self.policy_hidden) < 1:
            raise ModelError(
                f"model.policy_hidden must be 2 positive ints, got {self.policy_hidden}"
            )
        for name in ("visual_dropout", "imu_dropout", "lstm_dropout"):
            if not 0.0 <= float(getattr(self, name)) < 1.0:
                raise ModelError(f"model.{name} must be in [0, 1)")
        if self.policy_norm not in POLICY_NORMS:
            raise ModelError(
                f"model.policy_norm must be one of {', '.join(POLICY_NORMS)}, "
                f"got {self.policy_norm!r}"
            )
        if self.rotation_prior not in ROTATION_PRIORS:
            raise ModelError(
                f"model.rotation_prior must be one of {', '.join(ROTATION_PRIORS)}, "
                f"got {self.rotation_prior!r}"
            )
        if not 0.0 < float(self.rotation_residual_scale) <= 1.0:
            raise ModelError(
                "model.rotation_residual_scale must be in (0, 1], "
                f"got {self.rotation_residual_scale}"
            )
        for name in ("policy_standardize", "policy_detach_inertial", "policy_correction",
                     "rotation_residual_full_gradient", "inertial_with_vision"):  # fmt: skip
            if not isinstance(getattr(self, name), bool):
                raise ModelError(f"model.{name} must be true or false, got {getattr(self, name)!r}")
        if self.fusion not in FUSIONS:
            raise ModelError(
                f"model.fusion must be one of {', '.join(FUSIONS)}, got {self.fusion!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists, not tuples) for checkpoints and YAML."""
        out = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`ModelError`."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ModelError(
                f"unknown model config key(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(names))}"
            )
        return cls(**data)

    def replace(self, **overrides: Any) -> ModelConfig:
        """A copy with some fields changed (unknown names raise :class:`ModelError`)."""
        return ModelConfig.from_dict({**self.to_dict(), **overrides})


#: Fields that change how the policy trains but not the weights a run starts from: a run
#: may start from another's checkpoint (``--init-from``, e.g. a shared warm-up) across them.
#: The standardisation statistics, and the correction's input columns, load either way only
#: while the policy is untrained (:class:`vsvio.model.policy.Policy` refuses trained ones).
POLICY_TRAINING_FIELDS: tuple[str, ...] = (
    "policy_standardize", "policy_detach_inertial", "policy_correction",
)  # fmt: skip

#: Named configs. ``tiny`` was sized so that one training step of 16 windows of 11 frames
#: takes well under 0.5 s on two CPU cores (``vsvio bench --train`` measures it).
MODEL_PRESETS: dict[str, ModelConfig] = {
    "paper": ModelConfig(),
    "tiny": ModelConfig(
        image_size=(64, 208),
        visual_width=0.125,
        visual_dropout=0.0,
        v_dim=64,
        imu_channels=(16, 32, 64),
        i_dim=32,
        lstm_hidden=96,
        lstm_layers=2,
        lstm_dropout=0.0,
        regressor_hidden=64,
        policy_hidden=(64, 16),
        # small CPU batches: BatchNorm's batch statistics would make training-mode and
        # inference-mode usage disagree (measured: p 0.33 in training, 0.003 at inference)
        policy_norm="layer",
        # the shipped sim-tiny models were trained so; detaching (the paper's choice) alone
        # changes nothing measurable (docs/policy.md, P1), and the recipes stay regenerable
        policy_detach_inertial=False,
        # a 96-unit LSTM regresses rotation far less precisely than the gyro integrates it
        # (docs/generalization.md, E5)
        rotation_prior="gyro",
        # Adam's per-step weight moves put ~1e-3 rad of jitter on an unscaled correction, ten
        # times what the gyro needs (docs/generalization.md, E24)
        rotation_residual_scale=0.01,
    ),
}


def preset_config(name: str) -> ModelConfig:
    """A fresh copy of a preset; unknown names raise :class:`ModelError` listing the choices."""
    if name not in MODEL_PRESETS:
        raise ModelError(
            f"unknown model preset {name!r}; choose one of {', '.join(sorted(MODEL_PRESETS))}"
        )
    return dataclasses.replace(MODEL_PRESETS[name])
