"""Training: stages as data, the loss, the resumable (DDP) trainer.

>>> from vsvio.config import load_config
>>> from vsvio.train import train
>>> cfg = load_config("tiny", ["data.root=sim", "train.stages.warmup.epochs=1"])  # doctest: +SKIP
>>> result = train(cfg, "runs/tiny")  # doctest: +SKIP
"""

from __future__ import annotations

from vsvio.train.losses import LossParts, vio_loss
from vsvio.train.runtime import amp_dtype
from vsvio.train.stages import EpochPlan, Stage, StagePlan, gumbel_temperature
from vsvio.train.state import TrainerState
from vsvio.train.trainer import TrainResult, train

__all__ = [
    "EpochPlan",
    "LossParts",
    "Stage",
    "StagePlan",
    "TrainResult",
    "TrainerState",
    "amp_dtype",
    "gumbel_temperature",
    "train",
    "vio_loss",
]
