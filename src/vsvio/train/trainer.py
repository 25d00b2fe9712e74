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

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

import vsvio.train.distributed as ddp
from vsvio.atomic import atomic_write_text
from vsvio.config import to_yaml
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
from vsvio.train.epoch import TrainContext, build_context, train_epoch
from vsvio.train.logs import Meter, RunLog
from vsvio.train.runtime import StopFlag, set_lr
from vsvio.train.stages import EpochPlan
from vsvio.train.state import TrainerState
from vsvio.train.validation import validate_model

logger = logging.getLogger(__name__)

__all__ = ["CONFIG_FILE", "TrainResult", "train"]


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
        # Everything that can fail at start-up (data, frames, train.flownet, --init-from)
        # fails here, before the run folder is written: a retry then finds no debris.
        data = build_loaders(cfg, info)
        ctx = build_context(cfg, info, progress, data)
        state = _start_state(ctx, run_dir, resume, init_from)
        if info.is_main and not resume:
            atomic_write_text(run_dir / CONFIG_FILE, to_yaml(cfg))
        with RunLog(run_dir, enabled=info.is_main) as log:
            ctx.log = log
            for line in ctx.started:
                logger.info("%s", line)
            return _fit(ctx, state, run_dir)
    finally:
        # process-wide switches: put them back for the caller
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
        ddp.teardown(info)


def _start_state(ctx: TrainContext, run_dir: Path, resume: bool, init_from: str | Path | None):
    last = run_dir / LAST
    if resume and last.is_file():
        state = load_training_checkpoint(last, ctx.model, ctx.optimizer, ctx.scaler)
        logger.info("resuming %s at epoch %d step %d", run_dir, state.epoch, state.step_in_epoch)
        return state
    if init_from is not None:
        return init_from_checkpoint(Path(init_from), ctx.model, ctx.optimizer, ctx.scaler, ctx.plan)
    return TrainerState(world_size=ctx.info.world_size)


def _fit(ctx: TrainContext, state: TrainerState, run_dir: Path) -> TrainResult:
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


def _validation_due(ctx: TrainContext, epoch: EpochPlan) -> bool:
    last = epoch.epoch == ctx.plan.total_epochs - 1
    return bool(ctx.val_sequences) and ((epoch.epoch + 1) % ctx.cfg.train.val_every == 0 or last)


def _epoch_summary(ctx: TrainContext, epoch: EpochPlan, meter: Meter, seconds: float) -> dict:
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


def _log_epoch(ctx: TrainContext, s: dict, state: TrainerState) -> None:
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


def _checkpoints(ctx: TrainContext, epoch: EpochPlan, state: TrainerState, s: dict, run_dir: Path):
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
