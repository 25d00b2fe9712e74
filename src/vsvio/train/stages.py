"""Training stages as data: a plan that maps every global epoch to its stage and settings.

The paper's recipe (warm-up with random selection and a frozen policy, joint training, a
fine-tune) is a list of ``{name, epochs, lr, selection, policy_trainable}`` in the config. The
trainer asks the plan what epoch ``e`` looks like instead of branching on ``if epoch < 40``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from vsvio.errors import TrainingError


@dataclass(frozen=True)
class Stage:
    """One stage of the schedule.

    Attributes:
        name: unique name; the end-of-stage checkpoint is ``<name>.pt``.
        epochs: number of epochs in the stage.
        lr: constant Adam learning rate of the stage.
        selection: selection strategy string (``learned``, ``random:0.5``, ...).
        policy_trainable: whether the policy's parameters get gradients.
    """

    name: str
    epochs: int
    lr: float
    selection: str
    policy_trainable: bool

    @property
    def learned(self) -> bool:
        """The stage samples decisions from the policy (Gumbel-Softmax)."""
        return self.selection.split(":")[0] == "learned"


@dataclass(frozen=True)
class EpochPlan:
    """What one global epoch looks like.

    Attributes:
        epoch: global epoch index (0-based).
        stage_index: index of the stage in the plan.
        stage: the stage.
        epoch_in_stage: 0-based epoch index inside the stage.
        temperature: Gumbel-Softmax temperature for this epoch.
        last_of_stage: this epoch closes its stage.
    """

    epoch: int
    stage_index: int
    stage: Stage
    epoch_in_stage: int
    temperature: float
    last_of_stage: bool


def gumbel_temperature(epoch: int, warmup_epochs: int, initial: float, decay: float) -> float:
    """The paper's schedule ``initial·exp(-decay·(epoch - warmup_epochs))``.

    Args:
        epoch: global epoch index (0-based).
        warmup_epochs: epochs before the first learned-selection stage; the temperature is
            held at ``initial`` until then.
        initial: starting temperature (paper: 5).
        decay: exponential decay per epoch (paper: 0.05).
    """
    return float(initial * math.exp(-decay * max(0, epoch - warmup_epochs)))


class StagePlan:
    """The ordered stages of a run, with an optional baseline selection override.

    Args:
        stages: the stages, in order.
        selection_override: a fixed strategy used in every stage instead of the stage's own
            (``full``, ``random:P``, ``regular:N``); the policy is then frozen throughout,
            because nothing would train it.
        temperature_initial: see :func:`gumbel_temperature`.
        temperature_decay: see :func:`gumbel_temperature`.
    """

    def __init__(
        self,
        stages: Sequence[Stage],
        selection_override: str | None = None,
        temperature_initial: float = 5.0,
        temperature_decay: float = 0.05,
    ) -> None:
        if not stages:
            raise TrainingError("a training plan needs at least one stage")
        if selection_override is not None:
            stages = [
                Stage(s.name, s.epochs, s.lr, selection_override, policy_trainable=False)
                for s in stages
            ]
        self.stages: list[Stage] = list(stages)
        self.selection_override = selection_override
        self.temperature_initial = temperature_initial
        self.temperature_decay = temperature_decay

    @classmethod
    def from_config(cls, train_cfg: Any) -> StagePlan:
        """Build the plan from the ``train`` section of a run config."""
        stages = [
            Stage(
                name=str(s.name),
                epochs=int(s.epochs),
                lr=float(s.lr),
                selection=str(s.selection),
                policy_trainable=bool(s.policy_trainable),
            )
            for s in train_cfg.stages
        ]
        return cls(
            stages,
            selection_override=train_cfg.selection_override,
            temperature_initial=float(train_cfg.temperature.initial),
            temperature_decay=float(train_cfg.temperature.decay),
        )

    @property
    def total_epochs(self) -> int:
        """Sum of the stages' epochs."""
        return sum(stage.epochs for stage in self.stages)

    @property
    def warmup_epochs(self) -> int:
        """Epochs before the first learned stage (all epochs when no stage is learned)."""
        count = 0
        for stage in self.stages:
            if stage.learned:
                return count
            count += stage.epochs
        return count

    def at(self, epoch: int) -> EpochPlan:
        """The plan of global epoch ``epoch`` (0-based)."""
        if not 0 <= epoch < self.total_epochs:
            raise TrainingError(f"epoch {epoch} is outside the plan's {self.total_epochs} epochs")
        start = 0
        for index, stage in enumerate(self.stages):
            if epoch < start + stage.epochs:
                inside = epoch - start
                return EpochPlan(
                    epoch=epoch,
                    stage_index=index,
                    stage=stage,
                    epoch_in_stage=inside,
                    temperature=gumbel_temperature(
                        epoch, self.warmup_epochs, self.temperature_initial, self.temperature_decay
                    ),
                    last_of_stage=inside == stage.epochs - 1,
                )
            start += stage.epochs
        raise AssertionError("unreachable: epoch inside total_epochs but in no stage")

    def epochs(self, start: int = 0) -> Iterator[EpochPlan]:
        """Plans of global epochs ``start … total_epochs - 1``."""
        for epoch in range(start, self.total_epochs):
            yield self.at(epoch)

    def same_history(self, other: StagePlan, epochs: int) -> str | None:
        """Why the first ``epochs`` epochs of ``self`` and ``other`` differ, or ``None``.

        Used when a run starts from another run's checkpoint (``--init-from``): the epochs
        already trained must be the ones this run would have trained itself.
        """
        for epoch in range(epochs):
            if epoch >= self.total_epochs or epoch >= other.total_epochs:
                return f"epoch {epoch} is beyond one of the plans"
            a, b = self.at(epoch), other.at(epoch)
            if (a.stage.name, a.stage.lr, a.stage.selection, a.stage.policy_trainable) != (
                b.stage.name,
                b.stage.lr,
                b.stage.selection,
                b.stage.policy_trainable,
            ):
                return (
                    f"epoch {epoch}: stage {b.stage.name!r} (lr {b.stage.lr}, "
                    f"{b.stage.selection}) vs {a.stage.name!r} (lr {a.stage.lr}, "
                    f"{a.stage.selection})"
                )
        return None


def inference_selection(train_cfg: Any) -> str:
    """How a model trained with ``train_cfg`` decides at inference: its last trained stage's
    selection (``full``, ``random:P`` for a baseline), and for a learned policy the rule it
    was trained to: ``learned:fire`` under the teacher's fire rule, else ``learned``.

    Checkpoints record it (``meta["selection"]``); ``vsvio run`` and ``evaluate`` use it when
    no selection is given.
    """
    stages = StagePlan.from_config(train_cfg).stages
    last = [s for s in stages if s.epochs > 0][-1:] or stages[-1:]
    last = last[0].selection
    loss = train_cfg.loss
    if last == "learned" and loss.policy_target and loss.teacher_decisions == "fire":
        return "learned:fire"
    return last
