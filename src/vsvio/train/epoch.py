"""One training epoch: what it needs (:class:`TrainContext`) and the loop over its steps.

:func:`train_epoch` continues from ``state.step_in_epoch`` (a mid-epoch resume), restores
or re-seeds the random streams, and stops early on SIGINT/SIGTERM with the position and
RNG states saved in ``state``; :func:`train_step` is one optimiser step under the stage's
selection and Gumbel temperature.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import DictConfig

import vsvio.train.distributed as ddp
from vsvio.config import model_config
from vsvio.conventions import IMU_PER_FRAME
from vsvio.errors import TrainingError
from vsvio.progress import ProgressBar
from vsvio.train.logs import Meter, RunLog
from vsvio.train.losses import vio_loss
from vsvio.train.runtime import StopFlag, amp_dtype, build_optimizer, set_policy_trainable
from vsvio.train.stages import EpochPlan, StagePlan
from vsvio.train.state import TrainerState, capture_rng, epoch_seed, restore_rng, seed_everything


@dataclass
class TrainContext:
    """Everything an epoch needs, built once per run (and re-wrapped per stage)."""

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


def steps_per_epoch(cfg: DictConfig, train_set: Any, sampler: Any) -> int:
    """Full batches per process and epoch (capped by ``train.max_steps_per_epoch``)."""
    steps = len(sampler) // int(cfg.train.batch_size)
    if cfg.train.max_steps_per_epoch is not None:
        steps = min(steps, int(cfg.train.max_steps_per_epoch))
    if steps < 1:
        raise TrainingError(
            f"{len(train_set)} training windows are fewer than one batch of "
            f"{cfg.train.batch_size} per process; lower train.batch_size or data.stride"
        )
    return steps


def build_context(cfg: DictConfig, info: ddp.DistInfo, progress: bool, data: tuple) -> TrainContext:
    """The model, optimiser and loaders of a run, with its stage plan, on this process."""
    from vsvio.model import build_model, load_flownet

    if cfg.train.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.benchmark = False
    seed_everything(epoch_seed(cfg.train.seed, -1))  # the initial weights depend on the seed
    model = build_model(model_config(cfg), device=info.device)
    started = []  # logged once the run folder (and train.log) exists
    if cfg.train.flownet:
        report = load_flownet(cfg.train.flownet, model)
        started.append(f"visual encoder initialised from {cfg.train.flownet}: {report}")
    optimizer = build_optimizer(model, cfg)
    amp = amp_dtype(cfg.train.amp, info.device)
    scaler = torch.amp.GradScaler(info.device.type, enabled=amp == torch.float16)
    train_set, sampler, loader, generator, val_sequences = data
    steps = steps_per_epoch(cfg, train_set, sampler)
    started.append(
        f"{len(train_set)} training windows, {steps} steps per epoch, {info.world_size} "
        f"process(es), device {info.device}, amp {amp}"
    )
    return TrainContext(
        cfg=cfg, info=info, plan=StagePlan.from_config(cfg.train), model=model, forward=model,
        optimizer=optimizer, scaler=scaler, amp=amp, train_set=train_set, sampler=sampler,
        loader=loader, generator=generator, steps_per_epoch=steps, val_sequences=val_sequences,
        log=None, started=started, progress=progress and info.is_main,
    )  # fmt: skip


def train_epoch(
    ctx: TrainContext, epoch: EpochPlan, state: TrainerState, stop: StopFlag
) -> tuple[Meter, bool]:
    """Train one epoch from ``state.step_in_epoch``; return its meter and whether it stopped."""
    cfg, info = ctx.cfg, ctx.info
    bs = int(cfg.train.batch_size)
    ctx.sampler.set_epoch(epoch.epoch)
    ctx.train_set.set_epoch(epoch.epoch)
    ctx.sampler.set_start(state.step_in_epoch * bs)
    ctx.generator.manual_seed(epoch_seed(cfg.train.seed, epoch.epoch, info.rank) + 17)
    total = ctx.steps_per_epoch
    meter = Meter()
    if state.rng and state.step_in_epoch:
        if len(state.rng) != info.world_size:
            raise TrainingError(
                f"the checkpoint stopped mid-epoch with {len(state.rng)} processes; "
                f"resume it with the same number (got {info.world_size})"
            )
        restore_rng(state.rng[info.rank])
        if len(state.meters) == info.world_size:
            meter = Meter.from_dict(state.meters[info.rank])
    else:
        seed_everything(epoch_seed(cfg.train.seed, epoch.epoch, info.rank))
    state.rng, state.meters = [], []
    selection = epoch.stage.selection
    label = f"epoch {epoch.epoch + 1}/{ctx.plan.total_epochs} {epoch.stage.name}"
    ctx.model.train()
    stopped = False
    with ProgressBar(ctx.progress, fields=("loss",)) as bar:
        task = bar.add_task(label, total, completed=state.step_in_epoch)
        for batch in ctx.loader:
            if state.step_in_epoch >= total:
                break
            parts = train_step(ctx, batch, selection, epoch.temperature)
            meter.add(parts, int(batch["poses"].shape[0]))
            state.step_in_epoch += 1
            state.global_step += 1
            bar.advance(task, loss=f"{meter.mean('loss'):.4g}")
            if state.global_step % cfg.train.log_every == 0:
                ctx.log.scalars(
                    {f"step/{k}": v for k, v in parts.items()} | {"step/lr": epoch.stage.lr},
                    state.global_step,
                )
            if ddp.any_rank(bool(stop), info):
                stopped = state.step_in_epoch < total
                if stopped:
                    state.rng = [dict(s) for s in ddp.gather_objects(capture_rng(), info)]
                    state.meters = [dict(m) for m in ddp.gather_objects(meter.to_dict(), info)]
                break
    return meter, stopped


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
    with autocast:
        state = None
        if burn:
            # The first gaps run without loss or gradient: the trained gaps then start from
            # an LSTM state that has seen the drive, as every streaming step does, instead of
            # a fresh one just handed a free visual frame, which taught the policy that
            # vision pays most right after vision (docs/policy.md, P2).
            with torch.no_grad():
                state = ctx.forward(images[:, : burn + 1], imu[:, : IMU_PER_FRAME * burn + 1],
                                    selection=selection, temperature=temperature).state  # fmt: skip
            images, imu, target = images[:, burn:], imu[:, IMU_PER_FRAME * burn :], target[:, burn:]
        out = ctx.forward(images, imu, selection=selection, temperature=temperature, state=state)
    parts = vio_loss(out.poses, target, out.decisions, lc.angle_weight, lc.usage_weight)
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
    return {"loss": loss, **values, "usage": 100.0 * values["penalty"]}
