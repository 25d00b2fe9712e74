"""The training loop: one run folder, a stage plan, resumable checkpoints, DDP.

:func:`train` reads like the recipe: prepare the run folder, build data, model and
optimiser, restore a checkpoint if there is one, then for every epoch of the plan train,
validate and checkpoint. Everything that varies between the paper's stages comes from the
:class:`~vsvio.train.stages.StagePlan`.

Run folder::

    RUN/config.yaml       the resolved run config
    RUN/last.pt           after every epoch (and on SIGINT/SIGTERM, mid-epoch)
    RUN/best.pt           lowest validation t_rel (t_rmse where no 100 m segment fits)
    RUN/<stage>.pt        at the end of each stage (``warmup.pt`` …; ``--init-from`` input)
    RUN/train.log         text log, one summary line per epoch
    RUN/tensorboard/      TensorBoard scalars
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

import vsvio.train.distributed as ddp
from vsvio.atomic import atomic_write_text
from vsvio.config import model_config, to_yaml
from vsvio.errors import TrainingError
from vsvio.train.checkpoints import (
    BEST,
    CONFIG_FILE,
    LAST,
    check_run_dir,
    init_from_checkpoint,
    load_training_checkpoint,
    save_training_checkpoint,
)
from vsvio.train.data import build_loaders
from vsvio.train.logs import EpochProgress, Meter, RunLog
from vsvio.train.losses import vio_loss
from vsvio.train.runtime import StopFlag, amp_dtype, build_optimizer, set_lr, set_policy_trainable
from vsvio.train.stages import EpochPlan, StagePlan
from vsvio.train.state import TrainerState, capture_rng, epoch_seed, restore_rng, seed_everything
from vsvio.train.validation import validate_model

logger = logging.getLogger(__name__)

__all__ = ["CONFIG_FILE", "TrainResult", "amp_dtype", "train"]


@dataclass
class TrainResult:
    """What :func:`train` returns (on every rank).

    Attributes:
        run_dir: the run folder.
        state: the final :class:`TrainerState` (history, best, position).
        model: the trained :class:`~vsvio.model.VIO` (unwrapped, on the training device).
        interrupted: stopped by SIGINT/SIGTERM; ``last.pt`` holds the mid-epoch position.
    """

    run_dir: Path
    state: TrainerState
    model: Any
    interrupted: bool = False


# ---------------------------------------------------------------------------------------
# one epoch


def train_epoch(
    ctx: _Context, epoch: EpochPlan, state: TrainerState, stop: StopFlag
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
    ctx.progress.start(
        f"epoch {epoch.epoch + 1}/{ctx.plan.total_epochs} {epoch.stage.name}",
        total,
        state.step_in_epoch,
    )
    ctx.model.train()
    stopped = False
    try:
        for batch in ctx.loader:
            if state.step_in_epoch >= total:
                break
            parts = train_step(ctx, batch, selection, epoch.temperature)
            meter.add(parts, int(batch["poses"].shape[0]))
            state.step_in_epoch += 1
            state.global_step += 1
            ctx.progress.advance(meter.mean("loss"))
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
    finally:
        ctx.progress.stop()
    return meter, stopped


def train_step(ctx: _Context, batch: dict, selection: str, temperature: float) -> dict[str, float]:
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
    with autocast:
        out = ctx.forward(images, imu, selection=selection, temperature=temperature)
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


@dataclass
class _Context:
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
    log: RunLog
    progress: EpochProgress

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


# ---------------------------------------------------------------------------------------
# the recipe


def train(
    cfg: DictConfig,
    run_dir: str | Path,
    resume: bool = False,
    init_from: str | Path | None = None,
    progress: bool = False,
) -> TrainResult:
    """Train (or continue) one run; launched by ``vsvio train`` or ``torchrun -m vsvio train``.

    Args:
        cfg: a validated run config (:func:`vsvio.config.load_config`).
        run_dir: the run folder; must be empty or absent unless ``resume``.
        resume: continue the run in ``run_dir`` from its ``last.pt`` (config unchanged).
        init_from: start from another run's end-of-epoch checkpoint, e.g. its
            ``warmup.pt``; the epochs it already trained must match this run's plan.
        progress: show a rich progress bar (rank 0).

    Returns:
        :class:`TrainResult`.

    Raises:
        TrainingError: a foreign run folder, a checkpoint that does not fit, a diverged loss.
    """
    run_dir = Path(run_dir)
    info = ddp.setup(cfg.train.device)
    deterministic, threads = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    if cfg.train.threads is not None:
        # On a shared CPU fewer threads than cores avoids OpenMP oversubscription stalls.
        torch.set_num_threads(int(cfg.train.threads))
    try:
        problem = check_run_dir(run_dir, cfg, resume) if info.is_main else None
        problem = ddp.broadcast_object(problem, info)
        if problem:
            raise TrainingError(str(problem))
        data = build_loaders(cfg, info)  # bad data fails here, before the folder is written
        steps_per_epoch(cfg, data[0], data[1])
        if info.is_main and not resume:
            atomic_write_text(run_dir / CONFIG_FILE, to_yaml(cfg))
        with RunLog(run_dir, enabled=info.is_main) as log:
            ctx = _build(cfg, info, log, progress, data)
            state = _start_state(ctx, run_dir, resume, init_from)
            return _fit(ctx, state, run_dir)
    finally:
        # process-wide switches: put them back for the caller
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
        ddp.teardown(info)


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


def _build(
    cfg: DictConfig, info: ddp.DistInfo, log: RunLog, progress: bool, data: tuple
) -> _Context:
    from vsvio.model import build_model, load_flownet

    if cfg.train.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.benchmark = False
    seed_everything(epoch_seed(cfg.train.seed, -1))  # the initial weights depend on the seed
    model = build_model(model_config(cfg), device=info.device)
    if cfg.train.flownet:
        report = load_flownet(cfg.train.flownet, model)
        logger.info("visual encoder initialised from %s: %s", cfg.train.flownet, report)
    optimizer = build_optimizer(model, cfg)
    amp = amp_dtype(cfg.train.amp, info.device)
    scaler = torch.amp.GradScaler(info.device.type, enabled=amp == torch.float16)
    train_set, sampler, loader, generator, val_sequences = data
    steps = steps_per_epoch(cfg, train_set, sampler)
    logger.info(
        "%d training windows, %d steps per epoch, %d process(es), device %s, amp %s",
        len(train_set), steps, info.world_size, info.device, amp,
    )  # fmt: skip
    return _Context(
        cfg=cfg, info=info, plan=StagePlan.from_config(cfg.train), model=model, forward=model,
        optimizer=optimizer, scaler=scaler, amp=amp, train_set=train_set, sampler=sampler,
        loader=loader, generator=generator, steps_per_epoch=steps, val_sequences=val_sequences,
        log=log, progress=EpochProgress(progress and info.is_main),
    )  # fmt: skip


def _start_state(ctx: _Context, run_dir: Path, resume: bool, init_from: str | Path | None):
    last = run_dir / LAST
    if resume and last.is_file():
        state = load_training_checkpoint(last, ctx.model, ctx.optimizer, ctx.scaler)
        logger.info("resuming %s at epoch %d step %d", run_dir, state.epoch, state.step_in_epoch)
        return state
    if init_from is not None:
        return init_from_checkpoint(Path(init_from), ctx.model, ctx.optimizer, ctx.scaler, ctx.plan)
    return TrainerState(world_size=ctx.info.world_size)


def _fit(ctx: _Context, state: TrainerState, run_dir: Path) -> TrainResult:
    stop = StopFlag()
    wrapped_stage = None
    with stop.installed():
        for epoch in ctx.plan.epochs(state.epoch):
            stage = epoch.stage
            if wrapped_stage != epoch.stage_index:
                ctx.wrap_for_stage(stage.policy_trainable and stage.learned)
                set_lr(ctx.optimizer, stage.lr)
                wrapped_stage = epoch.stage_index
            state.stage, state.world_size = stage.name, ctx.info.world_size
            started = time.perf_counter()
            meter, stopped = train_epoch(ctx, epoch, state, stop)
            if stopped:
                if ctx.info.is_main:
                    save = (ctx.model, ctx.optimizer, ctx.scaler, state, ctx.cfg)
                    save_training_checkpoint(run_dir / LAST, *save)
                    logger.warning(
                        "interrupted at epoch %d step %d; continue with --resume %s",
                        epoch.epoch + 1, state.step_in_epoch, run_dir,
                    )  # fmt: skip
                return TrainResult(run_dir, state, ctx.model, interrupted=True)
            summary = _epoch_summary(ctx, epoch, meter, time.perf_counter() - started)
            if ctx.info.is_main and _validation_due(ctx, epoch):
                val = validate_model(ctx.model, ctx.val_sequences, ctx.cfg, epoch, ctx.info)
                summary.update(val)
            state.epoch, state.step_in_epoch = epoch.epoch + 1, 0
            state.history.append(summary)
            _log_epoch(ctx, summary, state)
            if ctx.info.is_main:
                _checkpoints(ctx, epoch, state, summary, run_dir)
            ddp.barrier(ctx.info)
            if ddp.any_rank(bool(stop), ctx.info):
                unfinished = state.epoch < ctx.plan.total_epochs
                logger.warning("stopped after epoch %d; continue with --resume", state.epoch)
                return TrainResult(run_dir, state, ctx.model, interrupted=unfinished)
    state.stage = "done"
    return TrainResult(run_dir, state, ctx.model)


def _validation_due(ctx: _Context, epoch: EpochPlan) -> bool:
    last = epoch.epoch == ctx.plan.total_epochs - 1
    return bool(ctx.val_sequences) and ((epoch.epoch + 1) % ctx.cfg.train.val_every == 0 or last)


def _epoch_summary(ctx: _Context, epoch: EpochPlan, meter: Meter, seconds: float) -> dict:
    keys = ("loss", "pose", "angle", "translation", "penalty", "usage")
    sums = torch.tensor([meter.sums.get(k, 0.0) for k in keys] + [meter.count], dtype=torch.float64)
    sums = ddp.sum_across(sums, ctx.info)
    count = max(1.0, float(sums[-1]))
    summary: dict[str, Any] = {
        "epoch": epoch.epoch + 1,
        "stage": epoch.stage.name,
        "selection": epoch.stage.selection,
        "lr": epoch.stage.lr,
        "temperature": epoch.temperature,
        **{k: float(sums[i]) / count for i, k in enumerate(keys)},
        "windows": int(sums[-1]),
        "seconds": seconds,
        "windows_per_s": float(sums[-1]) / max(seconds, 1e-9),
    }
    return summary


def _log_epoch(ctx: _Context, s: dict, state: TrainerState) -> None:
    tags = ("loss", "pose", "angle", "translation", "penalty", "usage", "temperature", "lr")
    values = {f"train/{k}": s[k] for k in tags}
    values.update({f"val/{k[4:]}": s.get(k) for k in ("val_t_rel", "val_r_rel", "val_usage",
                                                        "val_t_rmse")})  # fmt: skip
    ctx.log.scalars(values, s["epoch"])
    val = ""
    if "val_usage" in s:
        t_rel = "n/a" if s.get("val_t_rel") is None else f"{s['val_t_rel']:.2f}%"
        r_rel = "n/a" if s.get("val_r_rel") is None else f"{s['val_r_rel']:.2f}"
        val = (f" | val t_rel {t_rel} r_rel {r_rel} t_rmse {s['val_t_rmse']:.4f} m "
               f"usage {s['val_usage']:.1f}%")  # fmt: skip
    logger.info(
        "epoch %d/%d [%s] loss %.5f (t %.5f, angle %.3g) usage %.1f%% T %.3f lr %.2g%s | "
        "%.1f s, %.1f windows/s",
        s["epoch"], ctx.plan.total_epochs, s["stage"], s["loss"], s["translation"], s["angle"],
        s["usage"], s["temperature"], s["lr"], val, s["seconds"], s["windows_per_s"],
    )  # fmt: skip


def _checkpoints(ctx: _Context, epoch: EpochPlan, state: TrainerState, s: dict, run_dir: Path):
    metric_key = f"val_{state.best_metric}"
    if s.get("val_t_rel") is None and state.best_metric == "t_rel" and "val_t_rmse" in s:
        if state.best_value is None:  # no 100 m segment fits: rank by relative-pose RMSE
            state.best_metric, metric_key = "t_rmse", "val_t_rmse"
    value = s.get(metric_key)
    improved = value is not None and (state.best_value is None or value < state.best_value)
    if improved:
        state.best_value, state.best_epoch = float(value), epoch.epoch + 1
    save = (ctx.model, ctx.optimizer, ctx.scaler, state, ctx.cfg)
    save_training_checkpoint(run_dir / LAST, *save)
    if improved:
        save_training_checkpoint(run_dir / BEST, *save)
    if epoch.last_of_stage:
        save_training_checkpoint(run_dir / f"{epoch.stage.name}.pt", *save)
    ctx.log.flush()
