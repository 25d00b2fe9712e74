"""Flow pretraining: FlowNet-S on simulated flow, resumable, scored on unseen worlds.

:func:`pretrain_flow` reads like the recipe: check the run folder, build the pairs, the
network and Adam, restore ``last.pt`` when resuming, write the config, then hand the run to
the loop ``vsvio train`` uses (:func:`vsvio.train.loop.fit`), which for every epoch trains,
scores the validation worlds and checkpoints. The epochs, the sampler position, the RNG
handling, the meters, the stop flag and ``last.pt`` are that loop's, so a resumed run
continues bit-exactly in the same way; :class:`FlowTask` gives it the batch step, the
validation and the products.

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
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from torch.utils.data import DataLoader

import vsvio.train.loop as loop
from vsvio import __version__
from vsvio.atomic import atomic_path, atomic_write_text
from vsvio.config import model_config, to_dict
from vsvio.errors import TrainingError
from vsvio.flow.loss import multiscale_epe
from vsvio.flow.metrics import FlowScores, score_flow
from vsvio.flow.network import FLOW_STRIDES, FlowNetS, build_flownet
from vsvio.train import distributed as ddp
from vsvio.train.logs import Meter, RunLog
from vsvio.train.loop import Epoch
from vsvio.train.runtime import StopFlag
from vsvio.train.sampling import EpochSampler
from vsvio.train.state import TrainerState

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
class FlowTask:
    """A pretraining run as the shared loop's :class:`~vsvio.train.loop.Task`."""

    cfg: DictConfig
    info: ddp.DistInfo
    model: FlowNetS
    optimizer: torch.optim.Optimizer
    scaler: Any
    train_set: Any
    sampler: EpochSampler
    loader: DataLoader
    val_loader: DataLoader | None
    steps_per_epoch: int
    progress: bool  # show a progress bar
    started: list[str]  # start-up facts, logged into train.log once it exists
    log: RunLog | None = None  # set once the run folder exists
    generator: torch.Generator | None = None  # the loader's workers are seeded by torch
    checkpoint_meta: dict[str, Any] = field(default_factory=lambda: {"kind": CHECKPOINT_KIND})
    average: None = None  # flow pretraining publishes its raw weights
    step_scalars: tuple[str, ...] = ("loss",)

    def epochs(self, start: int) -> Iterator[Epoch]:
        """Epochs ``start`` … ``train.epochs - 1`` under the step schedule."""
        tc = self.cfg.train
        for epoch in range(start, int(tc.epochs)):
            lr = lr_at(epoch, float(tc.lr), list(tc.lr_decay_epochs), float(tc.lr_decay))
            yield Epoch(epoch, int(tc.epochs), "flow", lr)

    def begin_epoch(self, epoch: Epoch) -> None:
        """The epoch's learning rate."""
        for group in self.optimizer.param_groups:
            group["lr"] = epoch.lr

    def step(self, batch: dict, epoch: Epoch) -> tuple[dict[str, float], int]:
        """:func:`train_step` on the batch."""
        return train_step(self, batch), int(batch["flow"].shape[0])

    def summarize(self, epoch: Epoch, meter: Meter, seconds: float) -> dict[str, Any]:
        """Mean loss parts, and the EPE over every pixel of the epoch."""
        sums, pixels = meter.sums, max(1.0, meter.sums.get("pixels", 0.0))
        return {
            "epoch": epoch.index + 1,
            "lr": epoch.lr,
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

    def validate(self, epoch: Epoch, state: TrainerState) -> dict[str, Any]:
        """EPE on the validation worlds every ``val_every`` epochs and at the end."""
        due = (epoch.index + 1) % int(self.cfg.train.val_every) == 0 or epoch.last
        if self.val_loader is None or not due:
            return {}
        outlier_px = float(self.cfg.train.outlier_px)
        return score_flow(self.model, self.val_loader, self.info.device, outlier_px).to_dict("val_")

    def log_epoch(self, s: dict[str, Any]) -> None:
        """TensorBoard scalars and one ``train.log`` line."""
        values = {f"train/{k}": s[k] for k in ("loss", "lr", "train_epe", "train_outliers")}
        for key in ("val_epe", "val_outliers", "val_zero_epe", "val_zero_outliers"):
            values[f"val/{key[4:]}"] = s.get(key)
        self.log.scalars(values, s["epoch"])
        val = ""
        if "val_epe" in s:
            outlier_px = self.cfg.train.outlier_px
            val = (
                f" | val EPE {s['val_epe']:.3f} px (zero flow {s['val_zero_epe']:.3f}), "
                f">{outlier_px:g} px {100 * s['val_outliers']:.1f}% "
                f"(zero {100 * s['val_zero_outliers']:.1f}%) on {s['val_pairs']} pairs"
            )
        logger.info(
            "epoch %d/%d loss %.4g lr %.2g | train EPE %.3f px (zero flow %.3f)%s | %.1f s, "
            "%.1f pairs/s",
            s["epoch"], self.cfg.train.epochs, s["loss"], s["lr"], s["train_epe"],
            s["train_zero_epe"], val, s["seconds"], s["pairs_per_s"],
        )  # fmt: skip

    def save_products(
        self, run_dir: Path, epoch: Epoch, state: TrainerState, summary: dict, improved: bool
    ) -> None:
        """``flownet.pt`` once the last epoch is done, and ``metrics.json`` every epoch."""
        if epoch.last:  # the product appears only when it is finished
            save_flownet(run_dir / FLOWNET_FILE, self.model, self.cfg, summary)
        _write_metrics(run_dir / METRICS_FILE, self, state)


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
    with loop.run_process(cfg) as info:
        if info.distributed:
            raise TrainingError(
                "vsvio pretrain-flow runs in one process; start it without torchrun"
            )
        loop.check_run_folder(run_dir, cfg, resume, info)
        task = _build(cfg, info, *build_pair_sets(cfg), progress)  # bad data fails here
        state = loop.start_state(task, run_dir, resume, lambda: TrainerState(best_metric="epe"))
        loop.write_run_config(run_dir, cfg, resume, info)
        with RunLog(run_dir) as log:
            task.log = log
            for line in task.started:
                logger.info("%s", line)
            interrupted = loop.fit(task, state, run_dir, stop)
            return PretrainResult(run_dir, state, task.model, interrupted=interrupted)


def _build(cfg: DictConfig, info: ddp.DistInfo, train_set, val_set, progress: bool) -> FlowTask:
    loop.seed_run(cfg)
    device = info.device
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
    steps = loop.steps_per_epoch(cfg, sampler, "training pairs")
    pin = device.type == "cuda"
    workers = int(cfg.data.workers)
    loader = DataLoader(train_set, batch_size=int(tc.batch_size), sampler=sampler,
                        num_workers=workers, drop_last=True, pin_memory=pin)  # fmt: skip
    val_loader = None
    if val_set is not None:
        val_loader = DataLoader(val_set, batch_size=int(tc.val_batch_size), shuffle=False,
                                num_workers=workers, pin_memory=pin)  # fmt: skip
    started = [f"{len(train_set)} training pairs, {steps} steps per epoch, device {device}"]
    return FlowTask(
        cfg=cfg, info=info, model=model, optimizer=optimizer,
        scaler=torch.amp.GradScaler(device.type, enabled=False), train_set=train_set,
        sampler=sampler, loader=loader, val_loader=val_loader, steps_per_epoch=steps,
        progress=progress, started=started,
    )  # fmt: skip


def train_step(task: FlowTask, batch: dict) -> dict[str, float]:
    """One optimiser step; per-pair means, and the full-resolution EPE sums of the batch."""
    tc, device = task.cfg.train, task.info.device
    images = batch["images"].to(device, non_blocking=True)
    target = batch["flow"].to(device, non_blocking=True)
    valid = batch["valid"].to(device, non_blocking=True)
    flows = task.model(images)
    loss = multiscale_epe(flows, target, valid, FLOW_STRIDES, list(tc.loss_weights), tc.div_flow)
    task.optimizer.zero_grad(set_to_none=True)
    loss.total.backward()
    if tc.grad_clip is not None:
        torch.nn.utils.clip_grad_norm_(task.model.parameters(), float(tc.grad_clip))
    task.optimizer.step()
    value = float(loss.total.detach())
    if not math.isfinite(value):
        raise TrainingError(f"the training loss became {value}; lower train.lr")
    with torch.no_grad():
        scores = FlowScores.with_threshold(float(tc.outlier_px))
        pred = task.model.full_resolution(flows[0].detach(), tuple(target.shape[-2:]))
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


def _write_metrics(path: Path, ctx: FlowTask, state: TrainerState) -> None:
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
