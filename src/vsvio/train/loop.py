"""The one resumable training loop, shared by ``vsvio train`` and ``vsvio pretrain-flow``.

The loop owns what makes a run resumable bit-exactly: the epochs, the sampler's position,
the random streams, the running meters, the stop flag (SIGINT/SIGTERM) and ``last.pt``. A
trainer is a :class:`Task`: its parts (model, optimiser, loader …) and a few hooks, of which
the batch step and the validation are the ones that differ in substance.

A position is ``(state.epoch, state.step_in_epoch)``. Every epoch starts from random
streams derived from ``(seed, epoch, rank)``; a stop mid-epoch saves every rank's streams
and meters with it, so that the resumed epoch draws and sums what the uninterrupted one
would have.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import torch
from omegaconf import DictConfig

import vsvio.train.distributed as ddp
from vsvio.atomic import atomic_write_text
from vsvio.config import to_yaml
from vsvio.errors import TrainingError
from vsvio.progress import ProgressBar
from vsvio.train.checkpoints import (
    CONFIG_FILE,
    LAST,
    check_run_dir,
    load_training_checkpoint,
    save_training_checkpoint,
)
from vsvio.train.logs import Meter, RunLog
from vsvio.train.runtime import StopFlag
from vsvio.train.state import TrainerState, capture_rng, epoch_seed, restore_rng, seed_everything

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Epoch:
    """One epoch as the loop sees it.

    Attributes:
        index: global epoch index (0-based).
        total: epochs in the whole run.
        stage: the name saved in the trainer state (and shown in the progress bar).
        lr: the learning rate of the epoch (logged with every step).
        plan: the trainer's own description of the epoch (VIO: its
            :class:`~vsvio.train.stages.EpochPlan`), or ``None``.
    """

    index: int
    total: int
    stage: str
    lr: float
    plan: Any = None

    @property
    def last(self) -> bool:
        """This is the run's last epoch."""
        return self.index + 1 == self.total


class Task(Protocol):
    """What a trainer gives the loop: its parts and its hooks."""

    cfg: DictConfig  # train.seed, train.batch_size and train.log_every are read here
    info: ddp.DistInfo
    model: Any  # unwrapped; what the checkpoints hold
    optimizer: torch.optim.Optimizer
    scaler: Any
    train_set: Any  # has set_epoch (augmentation streams)
    sampler: Any  # an EpochSampler
    loader: Any
    generator: torch.Generator | None  # the DataLoader's generator, re-seeded every epoch
    steps_per_epoch: int
    log: RunLog | None  # set once the run folder exists
    progress: bool
    checkpoint_meta: dict[str, Any] | None  # merged into every checkpoint's meta
    # the weight average the checkpoints publish (vsvio.train.averaging), or None
    average: Any
    step_scalars: tuple[str, ...] | None  # step values logged every log_every (None: all)

    def epochs(self, start: int) -> Iterator[Epoch]:
        """The epochs from ``start`` to the end of the run."""

    def begin_epoch(self, epoch: Epoch) -> None:
        """Set the learning rate (and whatever else changes) before the epoch's first step."""

    def step(self, batch: dict, epoch: Epoch) -> tuple[dict[str, float], int]:
        """One optimiser step: its values (``loss`` among them) and the batch size."""

    def summarize(self, epoch: Epoch, meter: Meter, seconds: float) -> dict[str, Any]:
        """The epoch's summary (one entry of ``state.history``)."""

    def validate(self, epoch: Epoch, state: TrainerState) -> dict[str, Any]:
        """``val_*`` summary keys, or ``{}`` where no validation is due (main process).

        It may change ``state.best_metric``, the ``val_*`` key ``best.pt`` is ranked by.
        """

    def log_epoch(self, summary: dict[str, Any]) -> None:
        """Write the epoch's summary line and scalars."""

    def save_products(
        self, run_dir: Path, epoch: Epoch, state: TrainerState, summary: dict, improved: bool
    ) -> None:
        """Files beside ``last.pt`` at an epoch end (main process)."""


# ---------------------------------------------------------------------------------------
# starting a run


@contextlib.contextmanager
def run_process(cfg: DictConfig) -> Iterator[ddp.DistInfo]:
    """This process for one run: its rank and device, and ``train.threads`` while it lasts.

    The process-wide switches (thread count, deterministic algorithms) are put back for
    the caller afterwards.
    """
    info = ddp.setup(cfg.train.device)
    deterministic, threads = torch.are_deterministic_algorithms_enabled(), torch.get_num_threads()
    if cfg.train.threads is not None:
        # On a shared CPU fewer threads than cores avoids OpenMP oversubscription stalls.
        torch.set_num_threads(int(cfg.train.threads))
    try:
        yield info
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
        ddp.teardown(info)


def check_run_folder(run_dir: Path, cfg: DictConfig, resume: bool, info: ddp.DistInfo) -> None:
    """Refuse a folder that cannot take this run (checked on rank 0, raised on every rank).

    Raises:
        TrainingError: a foreign or non-empty folder, or a resume with another config.
    """
    problem = check_run_dir(run_dir, cfg, resume) if info.is_main else None
    problem = ddp.broadcast_object(problem, info)
    if problem:
        raise TrainingError(str(problem))


def write_run_config(run_dir: Path, cfg: DictConfig, resume: bool, info: ddp.DistInfo) -> None:
    """``config.yaml`` of a new run, once everything that can fail at start-up has passed."""
    if info.is_main and not resume:
        atomic_write_text(run_dir / CONFIG_FILE, to_yaml(cfg))


def seed_run(cfg: DictConfig) -> None:
    """Deterministic algorithms if asked, and the seed the initial weights depend on."""
    if cfg.train.deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.benchmark = False
    seed_everything(epoch_seed(cfg.train.seed, -1))


def steps_per_epoch(cfg: DictConfig, sampler: Any, items: str) -> int:
    """Full batches per process and epoch (capped by ``train.max_steps_per_epoch``).

    Raises:
        TrainingError: fewer ``items`` (e.g. "training windows") than one batch.
    """
    steps = len(sampler) // int(cfg.train.batch_size)
    if cfg.train.max_steps_per_epoch is not None:
        steps = min(steps, int(cfg.train.max_steps_per_epoch))
    if steps < 1:
        raise TrainingError(
            f"{len(sampler)} {items} are fewer than one batch of {cfg.train.batch_size} per "
            "process; lower train.batch_size or data.stride"
        )
    return steps


def start_state(
    task: Task, run_dir: Path, resume: bool, fresh: Callable[[], TrainerState]
) -> TrainerState:
    """The position to continue from: ``last.pt`` when resuming one, else ``fresh()``."""
    last = run_dir / LAST
    if resume and last.is_file():
        state = load_training_checkpoint(
            last, task.model, task.optimizer, task.scaler, average=task.average
        )
        logger.info("resuming %s at epoch %d step %d", run_dir, state.epoch, state.step_in_epoch)
        return state
    return fresh()


def save_training(task: Task, state: TrainerState, path: Path) -> None:
    """The training checkpoint (model, optimiser, scaler, position, config) at ``path``."""
    save_training_checkpoint(path, task.model, task.optimizer, task.scaler, state, task.cfg,
                             meta=task.checkpoint_meta, average=task.average)  # fmt: skip


# ---------------------------------------------------------------------------------------
# the loop


def fit(task: Task, state: TrainerState, run_dir: Path, stop: StopFlag | None = None) -> bool:
    """Train from ``state``'s position to the end of the run; return whether it was stopped.

    The stop flag is polled once after every step and once after every epoch end; a stop
    mid-epoch saves ``last.pt`` at that step, a stop at an epoch end after its checkpoints.
    """
    stop = StopFlag() if stop is None else stop
    info = task.info
    with stop.installed():
        for epoch in task.epochs(state.epoch):
            task.begin_epoch(epoch)
            state.stage, state.world_size = epoch.stage, info.world_size
            started = time.perf_counter()
            meter, stopped = run_epoch(task, epoch, state, stop)
            if stopped:
                if info.is_main:
                    save_training(task, state, run_dir / LAST)
                    # debug: the command says it once (vsvio train / pretrain-flow print a line)
                    logger.debug(
                        "interrupted at epoch %d step %d; continue with --resume %s",
                        epoch.index + 1, state.step_in_epoch, run_dir,
                    )  # fmt: skip
                return True
            summary = task.summarize(epoch, meter, time.perf_counter() - started)
            if info.is_main:
                summary.update(task.validate(epoch, state))
            state.epoch, state.step_in_epoch = epoch.index + 1, 0
            state.history.append(summary)
            task.log_epoch(summary)
            if info.is_main:
                improved = _improved(state, summary, epoch)
                save_training(task, state, run_dir / LAST)
                task.save_products(run_dir, epoch, state, summary, improved)
                task.log.flush()
            ddp.barrier(info)
            if ddp.any_rank(bool(stop), info):
                logger.debug("stopped after epoch %d; continue with --resume", state.epoch)
                return not epoch.last
    state.stage = "done"
    return False


def _improved(state: TrainerState, summary: dict[str, Any], epoch: Epoch) -> bool:
    """Whether ``val_<best_metric>`` (lower is better) beat the best so far; records it."""
    value = summary.get(f"val_{state.best_metric}")
    if value is None or not (state.best_value is None or value < state.best_value):
        return False
    state.best_value, state.best_epoch = float(value), epoch.index + 1
    return True


def run_epoch(task: Task, epoch: Epoch, state: TrainerState, stop: StopFlag) -> tuple[Meter, bool]:
    """Train one epoch from ``state.step_in_epoch``; return its meter and whether it stopped."""
    cfg, info = task.cfg, task.info
    task.sampler.set_epoch(epoch.index)
    task.train_set.set_epoch(epoch.index)
    task.sampler.set_start(state.step_in_epoch * int(cfg.train.batch_size))
    if task.generator is not None:
        task.generator.manual_seed(epoch_seed(cfg.train.seed, epoch.index, info.rank) + 17)
    meter = _restore_streams(state, epoch, cfg, info)
    total = task.steps_per_epoch
    task.model.train()
    stopped = False
    label = f"epoch {epoch.index + 1}/{epoch.total} {epoch.stage}"
    with ProgressBar(task.progress, fields=("loss",)) as bar:
        progress = bar.add_task(label, total, completed=state.step_in_epoch)
        for batch in task.loader:
            if state.step_in_epoch >= total:
                break
            values, size = task.step(batch, epoch)
            meter.add(values, size)
            state.step_in_epoch += 1
            state.global_step += 1
            bar.advance(progress, loss=f"{meter.mean('loss'):.4g}")
            if state.global_step % int(cfg.train.log_every) == 0:
                keys = values if task.step_scalars is None else task.step_scalars
                scalars = {f"step/{k}": values[k] for k in keys} | {"step/lr": epoch.lr}
                task.log.scalars(scalars, state.global_step)
            if ddp.any_rank(bool(stop), info):
                stopped = state.step_in_epoch < total
                if stopped:
                    state.rng = [dict(s) for s in ddp.gather_objects(capture_rng(), info)]
                    state.meters = [dict(m) for m in ddp.gather_objects(meter.to_dict(), info)]
                break
    return meter, stopped


def _restore_streams(
    state: TrainerState, epoch: Epoch, cfg: DictConfig, info: ddp.DistInfo
) -> Meter:
    """The random streams and the meter where the epoch stands (saved ones mid-epoch)."""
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
        seed_everything(epoch_seed(cfg.train.seed, epoch.index, info.rank))
    state.rng, state.meters = [], []
    return meter
