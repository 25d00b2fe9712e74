"""VIO training's batch step: what an epoch needs (:class:`TrainContext`) and one step.

:class:`TrainContext` holds the model, optimiser and loaders of a run with its stage plan,
and gives the shared loop (:mod:`vsvio.train.loop`) the epochs, the stage switch and the
step; :func:`train_step` is one optimiser step under the stage's selection and Gumbel
temperature. The epoch-level hooks (summary, validation, checkpoints) are those of
:class:`vsvio.train.trainer.VIOTask`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import torch
from omegaconf import DictConfig

import vsvio.train.distributed as ddp
from vsvio.conventions import IMU_PER_FRAME
from vsvio.errors import TrainingError
from vsvio.model.selection import parse_selection
from vsvio.train.averaging import WeightAverage
from vsvio.train.logs import RunLog
from vsvio.train.loop import Epoch
from vsvio.train.losses import vio_loss
from vsvio.train.policy_teacher import policy_loss, taught_forward
from vsvio.train.runtime import set_lr, set_policy_trainable
from vsvio.train.stages import StagePlan


@dataclass
class TrainContext:
    """Everything a VIO run's epochs need, built once per run (and re-wrapped per stage)."""

    cfg: DictConfig
    info: ddp.DistInfo
    plan: StagePlan
    model: Any
    forward: Any
    optimizer: torch.optim.Optimizer
    scaler: Any
    amp: torch.dtype | None
    train_set: Any
    sampler: Any
    loader: Any
    generator: torch.Generator
    steps_per_epoch: int
    val_sequences: list
    log: RunLog | None  # set once the run folder exists
    started: list[str]  # start-up facts, logged into train.log once it exists
    progress: bool  # show a progress bar (rank 0 only)
    checkpoint_meta: dict[str, Any] | None = None
    average: WeightAverage | None = None  # train.ema_decay's average of the weights
    step_scalars: tuple[str, ...] | None = None  # every loss part
    wrapped_stage: int | None = field(default=None, repr=False)

    def trainable(self) -> list[torch.nn.Parameter]:
        """Parameters that get gradients in this stage."""
        return [p for p in self.model.parameters() if p.requires_grad]

    def wrap_for_stage(self, stage_trainable: bool) -> None:
        """Freeze/unfreeze the policy and rebuild the DDP/compile wrapper around the model.

        DDP records which parameters need gradients when it is built, so a stage that
        freezes or unfreezes the policy needs a fresh wrapper.
        """
        set_policy_trainable(self.model, stage_trainable)
        forward = self.model
        if self.info.distributed:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.info.device.index] if self.info.device.type == "cuda" else None
            forward = DistributedDataParallel(self.model, device_ids=ids)
        if self.cfg.train.compile:
            forward = torch.compile(forward)
        self.forward = forward

    # --- the loop's hooks (vsvio.train.loop.Task) ---------------------------------------

    def epochs(self, start: int) -> Iterator[Epoch]:
        """The plan's epochs from ``start``."""
        total = self.plan.total_epochs
        for p in self.plan.epochs(start):
            yield Epoch(p.epoch, total, p.stage.name, p.stage.lr, plan=p)

    def begin_epoch(self, epoch: Epoch) -> None:
        """A new stage gets its wrapper (policy frozen or not) and its learning rate."""
        if self.wrapped_stage != epoch.plan.stage_index:
            stage = epoch.plan.stage
            self.wrap_for_stage(stage.policy_trainable and stage.learned)
            set_lr(self.optimizer, stage.lr)
            self.wrapped_stage = epoch.plan.stage_index

    def step(self, batch: dict, epoch: Epoch) -> tuple[dict[str, float], int]:
        """:func:`train_step` under the epoch's selection and temperature."""
        parts = train_step(self, batch, epoch.plan.stage.selection, epoch.plan.temperature)
        if self.average is not None:
            # before train.ema_start the average follows the weights: averaging across the
            # first epochs' large moves gives a worse model than either end (E22)
            self.average.update(self.model, restart=epoch.index < self.cfg.train.ema_start)
        return parts, int(batch["poses"].shape[0])


def train_step(
    ctx: TrainContext, batch: dict, selection: str, temperature: float
) -> dict[str, float]:
    """One optimiser step on one batch; returns the loss parts as floats."""
    device, lc = ctx.info.device, ctx.cfg.train.loss
    images = batch["images"].to(device, non_blocking=True)
    imu = batch["imu"].to(device, non_blocking=True)
    target = batch["poses"].to(device, non_blocking=True)
    autocast = (
        torch.autocast(device.type, dtype=ctx.amp)
        if ctx.amp is not None
        else contextlib.nullcontext()
    )
    burn = int(ctx.cfg.train.burn_in)
    teach = lc.policy_target == "gain" and selection == "learned"
    # both branches of every gap where a fixed schedule skips (a baseline trained alike)
    both_fixed = (lc.branches == "both" and not teach
                  and selection.split(":")[0] in ("random", "regular"))  # fmt: skip
    if (teach or both_fixed) and ctx.info.distributed:  # the bare model, outside DDP's sync
        raise TrainingError(
            "train.loss.policy_target=gain and train.loss.branches=both train in one process only"
        )
    # under the teacher's fire rule each window starts at a random phase of the charge
    charge = (torch.rand(target.shape[0], device=device)
              if teach and lc.teacher_decisions == "fire" else None)  # fmt: skip
    with autocast:
        state = None
        if burn:
            # The first gaps run without loss or gradient: the trained gaps then start from
            # an LSTM state that has seen the drive, as every streaming step does, instead of
            # a fresh one just handed a free visual frame, which taught the policy that
            # vision pays most right after vision (docs/policy.md, P2).
            head = images[:, : burn + 1], imu[:, : IMU_PER_FRAME * burn + 1]
            with torch.no_grad():
                if charge is not None:  # the fire rule of the trained gaps, charge and all
                    warm = taught_forward(
                        ctx.model,
                        *head,
                        target[:, :burn],
                        None,
                        lc.angle_weight,
                        lc.target_usage,
                        charge=charge,
                    )
                    state, charge = warm.out.state, warm.charge
                else:
                    state = ctx.forward(*head, selection=selection, temperature=temperature).state
            images, imu, target = images[:, burn:], imu[:, IMU_PER_FRAME * burn :], target[:, burn:]
        taught = None
        if teach or both_fixed:
            schedule = parse_selection(selection) if both_fixed else None
            taught = taught_forward(ctx.model, images, imu, target, state, lc.angle_weight,
                                    lc.target_usage, lc.teacher_horizon, charge=charge,
                                    schedule=schedule)  # fmt: skip
            out = taught.out
        else:
            out = ctx.forward(images, imu, selection=selection, temperature=temperature,
                              state=state)  # fmt: skip
    # under the teacher the policy learns its labels, not λ's straight-through penalty
    usage_weight = 0.0 if teach else lc.usage_weight
    parts = vio_loss(out.poses, target, out.decisions, lc.angle_weight, usage_weight,
                     lc.segment_weight)  # fmt: skip
    extra = {}
    if teach:
        teacher = policy_loss(taught)
        parts.total = parts.total + lc.policy_weight * teacher
        extra = {"teacher_bce": float(teacher.detach())}
    if taught is not None and lc.branches == "both":
        # the untaken branch of every gap is supervised too: the pose network learns to use
        # vision after blind runs of any length, and to go blind from any state, not only
        # where the decisions went (docs/policy.md P8)
        other = vio_loss(taught.untaken, target, out.decisions, lc.angle_weight, 0.0).pose
        parts.total = parts.total + other
        extra["untaken_pose"] = float(other.detach())
    ctx.optimizer.zero_grad(set_to_none=True)
    ctx.scaler.scale(parts.total).backward()
    if ctx.cfg.train.grad_clip is not None:
        ctx.scaler.unscale_(ctx.optimizer)
        torch.nn.utils.clip_grad_norm_(ctx.trainable(), float(ctx.cfg.train.grad_clip))
    ctx.scaler.step(ctx.optimizer)
    ctx.scaler.update()
    values = parts.detached()
    loss = values.pop("total")
    if not math.isfinite(loss):
        raise TrainingError(f"the training loss became {loss}; lower the stage's lr")
    return {"loss": loss, **values, **extra, "usage": 100.0 * values["penalty"]}
