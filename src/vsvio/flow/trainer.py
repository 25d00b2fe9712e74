"""The flow-pretraining loop: FlowNet-S on simulated flow, resumable, scored on unseen worlds.

:func:`pretrain_flow` reads like the recipe: check the run folder, build the pairs, write the
config, build the network and Adam, restore ``last.pt`` when resuming, then for every epoch
train, score the validation worlds and checkpoint. The run-folder checks, the training
checkpoint, the trainer state, the RNG handling, the logs and the stop flag are those of
``vsvio train`` (:mod:`vsvio.train`), so a resumed run continues bit-exactly in the same way.

Run folder::

    RUN/config.yaml     the resolved config
    RUN/last.pt         training checkpoint after every epoch (and on SIGINT/SIGTERM)
    RUN/flownet.pt      the network's weights under FlowNet-S names, once the last epoch
                        is done (an interrupted run has none, so nothing looks finished):
                        vsvio train --set train.flownet=RUN/flownet.pt
    RUN/metrics.json    per-epoch loss and EPE (training, validation, zero-flow baseline)
    RUN/train.log       text log, one line per epoch
    RUN/tensorboard/    TensorBoard scalars
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from torch.utils.data import DataLoader

from vsvio import __version__
from vsvio.atomic import atomic_path, atomic_write_text
from vsvio.config import model_config, to_dict, to_yaml
from vsvio.errors import TrainingError
from vsvio.flow.loss import multiscale_epe
from vsvio.flow.metrics import FlowScores, score_flow
from vsvio.flow.network import FLOW_STRIDES, FlowNetS, build_flownet
from vsvio.progress import ProgressBar
from vsvio.train import distributed as ddp
from vsvio.train.checkpoints import (
    CONFIG_FILE,
    LAST,
    check_run_dir,
    load_training_checkpoint,
    save_training_checkpoint,
)
from vsvio.train.logs import Meter, RunLog
from vsvio.train.runtime import StopFlag
from vsvio.train.sampling import EpochSampler
from vsvio.train.state import TrainerState, capture_rng, epoch_seed, restore_rng, seed_everything

logger = logging.getLogger(__name__)

FLOWNET_FILE = "flownet.pt"
METRICS_FILE = "metrics.json"
#: ``meta["kind"]`` of a pretraining checkpoint, which is not a VIO model.
CHECKPOINT_KIND = "flownet-pretrain"


@dataclass
class PretrainResult:
    """What :func:`pretrain_flow` returns.

    Attributes:
        run_dir: the run folder.
        state: the final trainer state; ``state.history`` has one summary per epoch.
        model: the trained :class:`FlowNetS`.
        interrupted: stopped by SIGINT/SIGTERM before the last epoch ended.
    """

    run_dir: Path
    state: TrainerState
    model: FlowNetS
    interrupted: bool = False


def lr_at(epoch: int, lr: float, decay_epochs: list[int], decay: float) -> float:
    """Learning rate of 0-based ``epoch``: ``lr`` times ``decay`` for each 1-based epoch in
    ``decay_epochs`` that has been reached (FlowNet's step schedule)."""
    return lr * decay ** sum(1 for e in decay_epochs if epoch + 1 >= e)


@dataclass
class _Context:
    cfg: DictConfig
    device: torch.device
    model: FlowNetS
    optimizer: torch.optim.Optimizer
    scaler: Any
    train_set: Any
    sampler: EpochSampler
    loader: DataLoader
    val_loader: DataLoader | None
    steps_per_epoch: int
    log: RunLog
    progress: bool  # show a progress bar


def pretrain_flow(
    cfg: DictConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = False,
    stop: StopFlag | None = None,
) -> PretrainResult:
    """Pretrain (or continue) one run.

    Args:
        cfg: a validated config (:func:`vsvio.flow.config.load_flow_config`).
        run_dir: the run folder; must be empty or absent unless ``resume``.
        resume: continue from ``run_dir/last.pt`` (config unchanged).
        progress: show a progress bar.
        stop: the flag polled after every step (default: a new one); it is set by SIGINT
            and SIGTERM while the run goes.

    Raises:
        TrainingError: a foreign run folder, a checkpoint that does not fit, a diverged loss.
        DataError, ConfigError: data that cannot make pairs.
    """
    from vsvio.flow.sets import build_pair_sets

    run_dir = Path(run_dir)
    info = ddp.setup(cfg.train.device)
    if info.distributed:
        raise TrainingError("vsvio pretrain-flow runs in one process; start it without torchrun")
    deterministic, threads = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    if cfg.train.threads is not None:
        torch.set_num_threads(int(cfg.train.threads))
    try:
        problem = check_run_dir(run_dir, cfg, resume)
        if problem:
            raise TrainingError(problem)
        train_set, val_set = build_pair_sets(cfg)  # bad data fails before the folder exists
        steps = _steps_per_epoch(cfg, train_set)
        if not resume:
            atomic_write_text(run_dir / CONFIG_FILE, to_yaml(cfg))
        with RunLog(run_dir) as log:
            ctx = _build(cfg, info.device, train_set, val_set, steps, log, progress)
            state = TrainerState(best_metric="epe")
            if resume and (run_dir / LAST).is_file():
                state = load_training_checkpoint(
                    run_dir / LAST, ctx.model, ctx.optimizer, ctx.scaler
                )
                logger.info("resuming %s at epoch %d step %d", run_dir, state.epoch,
                            state.step_in_epoch)  # fmt: skip
            return _fit(ctx, state, run_dir, StopFlag() if stop is None else stop)
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)


def _steps_per_epoch(cfg: DictConfig, train_set: Any) -> int:
    steps = len(train_set) // int(cfg.train.batch_size)
    if cfg.train.max_steps_per_epoch is not None:
        steps = min(steps, int(cfg.train.max_steps_per_epoch))
    if steps < 1:
        raise TrainingError(
            f"{len(train_set)} training pairs are fewer than one batch of "
            f"{cfg.train.batch_size}; lower train.batch_size or data.stride"
        )
    return steps


def _build(cfg, device, train_set, val_set, steps, log, progress) -> _Context:
    if cfg.train.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.benchmark = False
    seed_everything(epoch_seed(cfg.train.seed, -1))  # the initial weights depend on the seed
    model = build_flownet(
        model_config(cfg), cfg.model_preset, float(cfg.train.div_flow), device=device
    )
    tc = cfg.train
    optimizer = torch.optim.Adam(
        model.parameters(),
        lr=float(tc.lr),
        betas=tuple(float(b) for b in tc.betas),
        weight_decay=float(tc.weight_decay),
    )
    sampler = EpochSampler(train_set, seed=int(tc.seed))
    pin = device.type == "cuda"
    workers = int(cfg.data.workers)
    loader = DataLoader(train_set, batch_size=int(tc.batch_size), sampler=sampler,
                        num_workers=workers, drop_last=True, pin_memory=pin)  # fmt: skip
    val_loader = None
    if val_set is not None:
        val_loader = DataLoader(val_set, batch_size=int(tc.val_batch_size), shuffle=False,
                                num_workers=workers, pin_memory=pin)  # fmt: skip
    logger.info("%d training pairs, %d steps per epoch, device %s", len(train_set), steps, device)
    return _Context(
        cfg=cfg, device=device, model=model, optimizer=optimizer,
        scaler=torch.amp.GradScaler(device.type, enabled=False), train_set=train_set,
        sampler=sampler, loader=loader, val_loader=val_loader, steps_per_epoch=steps, log=log,
        progress=progress,
    )  # fmt: skip


def _fit(ctx: _Context, state: TrainerState, run_dir: Path, stop: StopFlag) -> PretrainResult:
    tc = ctx.cfg.train
    with stop.installed():
        for epoch in range(state.epoch, int(tc.epochs)):
            lr = lr_at(epoch, float(tc.lr), list(tc.lr_decay_epochs), float(tc.lr_decay))
            for group in ctx.optimizer.param_groups:
                group["lr"] = lr
            state.stage = "flow"
            started = time.perf_counter()
            meter, stopped = _train_epoch(ctx, epoch, state, stop, lr)
            if stopped:
                _save_training(ctx, state, run_dir / LAST)
                logger.warning("interrupted at epoch %d step %d; continue with --resume %s",
                               epoch + 1, state.step_in_epoch, run_dir)  # fmt: skip
                return PretrainResult(run_dir, state, ctx.model, interrupted=True)
            summary = _summary(epoch, lr, meter, time.perf_counter() - started)
            last = epoch + 1 == int(tc.epochs)
            if ctx.val_loader is not None and ((epoch + 1) % int(tc.val_every) == 0 or last):
                scores = score_flow(ctx.model, ctx.val_loader, ctx.device, float(tc.outlier_px))
                summary.update(scores.to_dict("val_"))
            state.epoch, state.step_in_epoch = epoch + 1, 0
            value = summary.get("val_epe")
            if value is not None and (state.best_value is None or value < state.best_value):
                state.best_value, state.best_epoch = float(value), epoch + 1
            state.history.append(summary)
            _log_epoch(ctx, summary)
            _save_training(ctx, state, run_dir / LAST)
            if last:  # the product appears only when it is finished
                save_flownet(run_dir / FLOWNET_FILE, ctx.model, ctx.cfg, summary)
            _write_metrics(run_dir / METRICS_FILE, ctx, state)
            ctx.log.flush()
            if stop:
                logger.warning("stopped after epoch %d; continue with --resume", state.epoch)
                return PretrainResult(run_dir, state, ctx.model, interrupted=not last)
    state.stage = "done"
    return PretrainResult(run_dir, state, ctx.model)


def _train_epoch(
    ctx: _Context, epoch: int, state: TrainerState, stop: StopFlag, lr: float
) -> tuple[Meter, bool]:
    tc = ctx.cfg.train
    ctx.sampler.set_epoch(epoch)
    ctx.train_set.set_epoch(epoch)
    ctx.sampler.set_start(state.step_in_epoch * int(tc.batch_size))
    meter = Meter()
    if state.rng and state.step_in_epoch:
        restore_rng(state.rng[0])
        if state.meters:
            meter = Meter.from_dict(state.meters[0])
    else:
        seed_everything(epoch_seed(tc.seed, epoch))
    state.rng, state.meters = [], []
    ctx.model.train()
    stopped = False
    with ProgressBar(ctx.progress, fields=("loss",)) as bar:
        task = bar.add_task(
            f"epoch {epoch + 1}/{tc.epochs}", ctx.steps_per_epoch, completed=state.step_in_epoch
        )
        for batch in ctx.loader:
            if state.step_in_epoch >= ctx.steps_per_epoch:
                break
            values = _train_step(ctx, batch)
            meter.add(values, int(batch["flow"].shape[0]))
            state.step_in_epoch += 1
            state.global_step += 1
            bar.advance(task, loss=f"{meter.mean('loss'):.4g}")
            if state.global_step % int(tc.log_every) == 0:
                ctx.log.scalars({"step/loss": values["loss"], "step/lr": lr}, state.global_step)
            if stop:
                stopped = state.step_in_epoch < ctx.steps_per_epoch
                if stopped:
                    state.rng, state.meters = [capture_rng()], [meter.to_dict()]
                break
    return meter, stopped


def _train_step(ctx: _Context, batch: dict) -> dict[str, float]:
    """One optimiser step; per-pair means, and the full-resolution EPE sums of the batch."""
    tc = ctx.cfg.train
    images = batch["images"].to(ctx.device, non_blocking=True)
    target = batch["flow"].to(ctx.device, non_blocking=True)
    valid = batch["valid"].to(ctx.device, non_blocking=True)
    flows = ctx.model(images)
    loss = multiscale_epe(flows, target, valid, FLOW_STRIDES, list(tc.loss_weights), tc.div_flow)
    ctx.optimizer.zero_grad(set_to_none=True)
    loss.total.backward()
    if tc.grad_clip is not None:
        torch.nn.utils.clip_grad_norm_(ctx.model.parameters(), float(tc.grad_clip))
    ctx.optimizer.step()
    value = float(loss.total.detach())
    if not math.isfinite(value):
        raise TrainingError(f"the training loss became {value}; lower train.lr")
    with torch.no_grad():
        scores = FlowScores.with_threshold(float(tc.outlier_px))
        pred = ctx.model.full_resolution(flows[0].detach(), tuple(target.shape[-2:]))
        scores.add(pred, target, valid)
    # Meter weighs every value by the batch size; the pixel sums are divided by it here so
    # that their running sums stay sums over pixels.
    batch_size = float(target.shape[0])
    pixel_sums = {
        "epe_sum": scores.model.epe_sum, "outliers": scores.model.outliers,
        "zero_sum": scores.zero.epe_sum, "zero_outliers": scores.zero.outliers,
        "pixels": scores.model.pixels,
    }  # fmt: skip
    values = {"loss": value} | {f"flow{k + 2}": v for k, v in enumerate(loss.per_scale)}
    return values | {k: v / batch_size for k, v in pixel_sums.items()}


def _summary(epoch: int, lr: float, meter: Meter, seconds: float) -> dict[str, Any]:
    sums, pixels = meter.sums, max(1.0, meter.sums.get("pixels", 0.0))
    return {
        "epoch": epoch + 1,
        "lr": lr,
        "loss": meter.mean("loss"),
        **{f"loss_flow{k}": meter.mean(f"flow{k}") for k in range(2, 7)},
        "train_epe": sums.get("epe_sum", 0.0) / pixels,
        "train_outliers": sums.get("outliers", 0.0) / pixels,
        "train_zero_epe": sums.get("zero_sum", 0.0) / pixels,
        "train_zero_outliers": sums.get("zero_outliers", 0.0) / pixels,
        "pairs": meter.count,
        "seconds": seconds,
        "pairs_per_s": meter.count / max(seconds, 1e-9),
    }


def _log_epoch(ctx: _Context, s: dict[str, Any]) -> None:
    values = {f"train/{k}": s[k] for k in ("loss", "lr", "train_epe", "train_outliers")}
    for key in ("val_epe", "val_outliers", "val_zero_epe", "val_zero_outliers"):
        values[f"val/{key[4:]}"] = s.get(key)
    ctx.log.scalars(values, s["epoch"])
    val = ""
    if "val_epe" in s:
        val = (f" | val EPE {s['val_epe']:.3f} px (zero flow {s['val_zero_epe']:.3f}), "
               f">{ctx.cfg.train.outlier_px:g} px {100 * s['val_outliers']:.1f}% "
               f"(zero {100 * s['val_zero_outliers']:.1f}%) on {s['val_pairs']} pairs")  # fmt: skip
    logger.info(
        "epoch %d/%d loss %.4g lr %.2g | train EPE %.3f px (zero flow %.3f)%s | %.1f s, "
        "%.1f pairs/s",
        s["epoch"], ctx.cfg.train.epochs, s["loss"], s["lr"], s["train_epe"],
        s["train_zero_epe"], val, s["seconds"], s["pairs_per_s"],
    )  # fmt: skip


def _save_training(ctx: _Context, state: TrainerState, path: Path) -> None:
    save_training_checkpoint(
        path, ctx.model, ctx.optimizer, ctx.scaler, state, ctx.cfg,
        meta={"kind": CHECKPOINT_KIND},
    )  # fmt: skip


def save_flownet(path: Path, model: FlowNetS, cfg: DictConfig, summary: dict[str, Any]) -> None:
    """Write the weights in the published FlowNet-S file's layout, atomically.

    ``{"arch", "state_dict", "div_flow", "epoch", "best_EPE"}`` like
    ``flownets_bn_EPE2.459.pth.tar`` (``best_EPE`` is the validation EPE of these weights,
    ``None`` without validation), plus the model config and the run's provenance; plain
    data only, so ``torch.load(weights_only=True)`` reads it.
    """
    val_epe = summary.get("val_epe")
    ckpt = {
        "arch": "flownets_bn",
        "state_dict": {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()},
        "div_flow": float(model.div_flow),
        "epoch": int(summary["epoch"]),
        "best_EPE": None if val_epe is None else float(val_epe),
        "preset": str(cfg.model_preset),
        "model_config": model.config.to_dict(),
        "meta": {
            "kind": CHECKPOINT_KIND,
            "vsvio_version": __version__,
            "source": "vsvio pretrain-flow",
            "metrics": {k: v for k, v in summary.items() if isinstance(v, (int, float))},
            "run_config": to_dict(cfg),
        },
    }
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def _write_metrics(path: Path, ctx: _Context, state: TrainerState) -> None:
    data = ctx.cfg.data
    report = {
        "preset": ctx.cfg.preset,
        "image_size": list(ctx.cfg.model.image_size),
        "train_root": data.root,
        "train_pairs": len(ctx.train_set),
        "val_root": data.val_root or data.root,
        "val_sequences": None if ctx.val_loader is None else [
            s.name for s in ctx.val_loader.dataset.sequences],
        "val_pairs": None if ctx.val_loader is None else len(ctx.val_loader.dataset),
        "outlier_px": float(ctx.cfg.train.outlier_px),
        "best_val_epe": state.best_value,
        "best_epoch": state.best_epoch if state.best_value is not None else None,
        "epochs": state.history,
    }  # fmt: skip
    atomic_write_text(path, json.dumps(_finite(report), indent=2, allow_nan=False) + "\n")


def _finite(value: Any) -> Any:
    """NaN and infinities → ``None`` (JSON has no NaN), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value
