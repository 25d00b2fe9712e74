"""VIO training: one run folder, a stage plan, resumable checkpoints, DDP.

:func:`train` reads like the recipe: prepare the run folder, build data, model and
optimiser, restore a checkpoint if there is one, then hand the run to the shared loop
(:func:`vsvio.train.loop.fit`), which for every epoch of the plan trains, validates and
checkpoints. Everything that varies between the paper's stages comes from the
:class:`~vsvio.train.stages.StagePlan`; the batch step, validation and checkpoints beside
``last.pt`` are those of :class:`~vsvio.train.epoch.TrainContext`.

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

import vsvio.train.distributed as ddp
import vsvio.train.loop as loop
from vsvio.config import model_config
from vsvio.train.averaging import WeightAverage
from vsvio.train.checkpoints import BEST, CONFIG_FILE, init_from_checkpoint
from vsvio.train.data import build_loaders
from vsvio.train.epoch import TrainContext
from vsvio.train.logs import Meter, RunLog
from vsvio.train.loop import Epoch
from vsvio.train.runtime import amp_dtype, build_optimizer
from vsvio.train.stages import StagePlan, inference_selection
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
        model: the trained :class:`~vsvio.model.VIO` (unwrapped, on the training device;
            the weight average where the run keeps one).
        interrupted: stopped by SIGINT/SIGTERM; ``last.pt`` holds the mid-epoch position.
    """

    run_dir: Path
    state: TrainerState
    model: Any
    interrupted: bool = False


_LOSS_KEYS = ("loss", "pose", "angle", "translation", "segment", "penalty", "usage")
#: parts only some runs have (the teacher's cross-entropy, the untaken branch's pose loss;
#: both train in one process only, so no cross-process sum): summarised when present
_BRANCH_KEYS = ("teacher_bce", "untaken_pose")
#: validation figures also reported for the raw weights of a run that averages them
_RAW_KEYS = ("t_rel", "r_rel", "t_rmse")


class VIOTask(TrainContext):
    """A VIO run as the shared loop's :class:`~vsvio.train.loop.Task`: the context and
    batch step of :mod:`vsvio.train.epoch`, plus the epoch's summary, validation, log line
    and the checkpoints beside ``last.pt``."""

    def summarize(self, epoch: Epoch, meter: Meter, seconds: float) -> dict[str, Any]:
        """Mean loss parts over every process's windows, and the epoch's settings."""
        sums = [meter.sums.get(k, 0.0) for k in _LOSS_KEYS] + [meter.count]
        sums = ddp.sum_across(torch.tensor(sums, dtype=torch.float64), self.info)
        count = max(1.0, float(sums[-1]))
        teacher = {k: meter.sums[k] / max(1.0, meter.count) for k in _BRANCH_KEYS
                   if k in meter.sums}  # fmt: skip
        return {
            "epoch": epoch.index + 1,
            "stage": epoch.stage,
            "selection": epoch.plan.stage.selection,
            "lr": epoch.lr,
            "temperature": epoch.plan.temperature,
            **{k: float(sums[i]) / count for i, k in enumerate(_LOSS_KEYS)},
            "windows": int(sums[-1]),
            "seconds": seconds,
            "windows_per_s": float(sums[-1]) / max(seconds, 1e-9),
            **teacher,
        }

    def validate(self, epoch: Epoch, state: TrainerState) -> dict[str, Any]:
        """Stream the validation sequences every ``val_every`` epochs and at the end.

        A run that averages its weights scores the average (what its checkpoints publish,
        and what ``best.pt`` is ranked by) and, as ``val_raw_*``, the raw weights.
        """
        due = (epoch.index + 1) % self.cfg.train.val_every == 0 or epoch.last
        if not (self.val_sequences and due):
            return {}
        scored = self.model if self.average is None else self.average.module
        val = validate_model(scored, self.val_sequences, self.cfg, epoch.plan, self.info)
        if self.average is not None:  # the raw weights too: what the average gained
            raw = validate_model(self.model, self.val_sequences, self.cfg, epoch.plan, self.info)
            val.update({f"val_raw_{k}": raw[f"val_{k}"] for k in _RAW_KEYS})
        if val.get("val_t_rel") is None and state.best_metric == "t_rel" and "val_t_rmse" in val:
            if state.best_value is None:  # no 100 m segment fits: rank by relative-pose RMSE
                state.best_metric = "t_rmse"
        return val

    def log_epoch(self, s: dict[str, Any]) -> None:
        """TensorBoard scalars and one ``train.log`` line."""
        tags = (*_LOSS_KEYS, "temperature", "lr")
        values = {f"train/{k}": s[k] for k in tags}
        values.update({f"val/{k[4:]}": s.get(k) for k in ("val_t_rel", "val_r_rel", "val_usage",
                                                            "val_t_rmse")})  # fmt: skip
        values.update({f"val_raw/{k}": s[f"val_raw_{k}"] for k in _RAW_KEYS
                       if f"val_raw_{k}" in s})  # fmt: skip
        self.log.scalars(values, s["epoch"])
        val = ""
        if "val_usage" in s:
            t_rel = "n/a" if s.get("val_t_rel") is None else f"{s['val_t_rel']:.2f}%"
            r_rel = "n/a" if s.get("val_r_rel") is None else f"{s['val_r_rel']:.2f}"
            val = (f" | val t_rel {t_rel} r_rel {r_rel} t_rmse {s['val_t_rmse']:.4f} m "
                   f"usage {s['val_usage']:.1f}%")  # fmt: skip
            if "val_raw_t_rmse" in s:
                raw = "n/a" if s.get("val_raw_t_rel") is None else f"{s['val_raw_t_rel']:.2f}%"
                val += f" (raw weights: t_rel {raw} t_rmse {s['val_raw_t_rmse']:.4f} m)"
        teacher = "".join(f", {k} {s[k]:.4g}" for k in _BRANCH_KEYS if k in s)
        logger.info(
            "epoch %d/%d [%s] loss %.5f (t %.5f, segment %.5f, angle %.3g%s) usage %.1f%% T %.3f "
            "lr %.2g%s | %.1f s, %.1f windows/s",
            s["epoch"], self.plan.total_epochs, s["stage"], s["loss"], s["translation"],
            s["segment"], s["angle"], teacher, s["usage"], s["temperature"], s["lr"], val,
            s["seconds"], s["windows_per_s"],
        )  # fmt: skip

    def save_products(
        self, run_dir: Path, epoch: Epoch, state: TrainerState, summary: dict, improved: bool
    ) -> None:
        """``best.pt`` when validation improved, ``<stage>.pt`` when a stage ends, and
        ``epochNNN.pt`` every ``train.keep_every`` epochs."""
        if improved:
            loop.save_training(self, state, run_dir / BEST)
        if epoch.plan.last_of_stage:
            loop.save_training(self, state, run_dir / f"{epoch.stage}.pt")
        keep = self.cfg.train.keep_every
        if keep and (epoch.index + 1) % keep == 0:
            loop.save_training(self, state, run_dir / f"epoch{epoch.index + 1:03d}.pt")


def build_context(cfg: DictConfig, info: ddp.DistInfo, progress: bool, data: tuple) -> VIOTask:
    """The model, optimiser and loaders of a run, with its stage plan, on this process."""
    from vsvio.evaluate.sensor_check import measured_setup
    from vsvio.model import build_model, load_flownet
    from vsvio.model.init import paper_init

    loop.seed_run(cfg)
    model = build_model(model_config(cfg), device=info.device)
    if cfg.train.init == "paper":
        paper_init(model)
    # the preset it was made from, as build_model("tiny", **overrides) names it: a policy
    # switch does not make the tiny model "custom"
    model.preset = str(cfg.get("model_preset") or model.preset)
    if cfg.train.channels_last:  # the convolutions' outputs follow their weights' layout
        model.visual_encoder.to(memory_format=torch.channels_last)
    if cfg.train.inertial_dropout:
        from vsvio.train.inertial_dropout import add_inertial_dropout

        add_inertial_dropout(model, float(cfg.train.inertial_dropout))
    started = []  # logged once the run folder (and train.log) exists
    if cfg.train.flownet:
        report = load_flownet(cfg.train.flownet, model)
        started.append(f"visual encoder initialised from {cfg.train.flownet}: {report}")
    # after every change to the model, so that the averaged copy has them too
    average = None if cfg.train.ema_decay is None else WeightAverage(model, cfg.train.ema_decay)
    if average is not None:
        started.append(f"weights averaged (EMA decay {cfg.train.ema_decay} per step): "
                       "validation and checkpoints use the average")  # fmt: skip
    optimizer = build_optimizer(model, cfg)
    amp = amp_dtype(cfg.train.amp, info.device)
    scaler = torch.amp.GradScaler(info.device.type, enabled=amp == torch.float16)
    train_set, sampler, loader, generator, val_sequences = data
    steps = loop.steps_per_epoch(cfg, sampler, "training windows")
    started.append(
        f"{len(train_set)} training windows, {steps} steps per epoch, {info.world_size} "
        f"process(es), device {info.device}, amp {amp}"
    )
    return VIOTask(
        cfg=cfg, info=info, plan=StagePlan.from_config(cfg.train), model=model, forward=model,
        optimizer=optimizer, scaler=scaler, amp=amp, train_set=train_set, sampler=sampler,
        loader=loader, generator=generator, steps_per_epoch=steps, val_sequences=val_sequences,
        log=None, started=started, progress=progress and info.is_main, average=average,
        # what run and evaluate check their data against (vsvio.evaluate.sensor_check)
        # and how the model decides when they give no selection
        checkpoint_meta={"sensor": measured_setup(train_set.sequences).to_dict(),
                         "selection": inference_selection(cfg.train)},
    )  # fmt: skip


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
    with loop.run_process(cfg) as info:
        loop.check_run_folder(run_dir, cfg, resume, info)
        # Everything that can fail at start-up (data, frames, train.flownet, --init-from)
        # fails here, before the run folder is written: a retry then finds no debris.
        ctx = build_context(cfg, info, progress, build_loaders(cfg, info))
        state = loop.start_state(ctx, run_dir, resume, lambda: _fresh_state(ctx, init_from))
        # last.pt's (or another run's) weights replaced the train.flownet start: say so in
        # train.log, not that the encoder was initialised (which reads as a reset)
        origin = _weights_origin(run_dir, resume, init_from, state)
        if origin is not None:
            ctx.started = [
                origin if line.startswith("visual encoder initialised") else line
                for line in ctx.started
            ]
            if not resume and origin not in ctx.started:  # no encoder line to replace
                ctx.started.insert(0, origin)
        loop.write_run_config(run_dir, cfg, resume, info)
        with RunLog(run_dir, enabled=info.is_main) as log:
            ctx.log = log
            for line in ctx.started:
                logger.info("%s", line)
            interrupted = loop.fit(ctx, state, run_dir)
            published = ctx.model if ctx.average is None else ctx.average.module
            return TrainResult(run_dir, state, published, interrupted=interrupted)


def _weights_origin(
    run_dir: Path, resume: bool, init_from: str | Path | None, state: TrainerState
) -> str | None:
    """Where a continued run's weights came from, for its start-up lines; ``None`` when
    they are the config's own start."""
    if resume:
        return (f"weights, optimiser and random state from {run_dir / loop.LAST} "
                "(train.flownet was only the first epoch's start)")  # fmt: skip
    if init_from is not None:
        return (f"starting from {init_from} at epoch {state.epoch} (stage {state.stage}): its "
                "weights and optimiser replace the train.flownet start")  # fmt: skip
    return None


def _fresh_state(ctx: VIOTask, init_from: str | Path | None) -> TrainerState:
    if init_from is not None:
        return init_from_checkpoint(Path(init_from), ctx.model, ctx.optimizer, ctx.scaler,
                                    ctx.plan, average=ctx.average)  # fmt: skip
    return TrainerState(world_size=ctx.info.world_size)
