"""The run folder and training checkpoints: what ``--resume`` and ``--init-from`` read.

A training checkpoint is the model checkpoint of :mod:`vsvio.model.checkpoint` plus
``"optimizer"``, ``"scaler"``, ``"trainer"`` (:class:`~vsvio.train.state.TrainerState`) and
``"run_config"``; every value is plain data, so ``torch.load(weights_only=True)`` reads it.
A run that averages its weights (``train.ema_decay``, :mod:`vsvio.train.averaging`) stores
the average as the ``state_dict`` that inference reads, and the raw weights the optimiser
trains as ``"training_state_dict"``, with ``"averaged_steps"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from vsvio.config import load_run_config, read_yaml_mapping, structured_config, to_dict, to_yaml
from vsvio.config_schema import RunConfig
from vsvio.errors import ConfigError, TrainingError
from vsvio.train.averaging import WeightAverage
from vsvio.train.stages import StagePlan
from vsvio.train.state import TrainerState

CONFIG_FILE = "config.yaml"
LAST = "last.pt"
BEST = "best.pt"


def check_run_dir(run_dir: Path, cfg: DictConfig, resume: bool) -> str | None:
    """Why ``run_dir`` cannot take this run (an error message), or ``None``; writes nothing.

    A fresh run needs an empty or absent folder; ``resume`` needs the folder's own
    ``config.yaml`` and a config equal to it.
    """
    from vsvio.atomic import unwritable_reason

    config_file = run_dir / CONFIG_FILE
    problem = unwritable_reason(run_dir)
    if problem:
        return f"{run_dir}: cannot write the run here: {problem}"
    if resume:
        if not config_file.is_file():
            return f"{run_dir}: not a vsvio run folder (no {CONFIG_FILE}); nothing to resume"
        try:
            saved = _through_schema(config_file, cfg)
        except ConfigError as exc:  # a key this version no longer has, a wrong type
            return str(exc)
        if saved != to_yaml(cfg):
            return f"{config_file}: differs from the config given to resume; resume as saved"
        return None
    # hidden names are atomic writes a kill interrupted (``.config.yaml.*.tmp``), not a run
    if run_dir.exists() and any(p.name[0] != "." for p in run_dir.iterdir()):
        hint = " (use --resume to continue it)" if config_file.is_file() else ""
        return f"{run_dir}: folder is not empty; refusing to write a new run into it{hint}"
    return None


def _through_schema(config_file: Path, cfg: DictConfig) -> str:
    """``config_file`` read into the schema of ``cfg`` (a VIO or a flow run), as YAML: a run
    saved before a new option, which then takes its default, compares equal and resumes."""
    schema = OmegaConf.get_type(cfg)
    return to_yaml(structured_config(schema, read_yaml_mapping(config_file), str(config_file)))


def load_resume_config(run_dir: str | Path) -> DictConfig:
    """The config of the run in ``run_dir`` (its ``config.yaml``), for ``--resume``."""
    config_file = Path(run_dir) / CONFIG_FILE
    if not config_file.is_file():
        raise TrainingError(
            f"{run_dir}: not a vsvio run folder (no {CONFIG_FILE}); nothing to resume"
        )
    return load_run_config(config_file)


def save_training_checkpoint(
    path: Path,
    model: Any,
    optimizer: Any,
    scaler: Any,
    state: TrainerState,
    cfg: DictConfig,
    meta: dict[str, Any] | None = None,
    average: WeightAverage | None = None,
) -> None:
    """Write the model, optimiser, scaler, trainer state and run config to ``path``.

    ``meta`` is merged into the checkpoint's ``meta`` (e.g. ``kind`` for a model that is not
    a VIO, such as flow pretraining's FlowNet-S). With ``average``, the averaged weights are
    the checkpoint's model and ``model``'s own go beside them.
    """
    from vsvio.model import save_checkpoint

    extra = {
        "optimizer": optimizer.state_dict(),
        "scaler": scaler.state_dict() if scaler.is_enabled() else {},
        "trainer": state.to_dict(),
        "run_config": to_dict(cfg),
    }
    meta = {"epoch": state.epoch, "stage": state.stage, **(meta or {})}
    published = model
    if average is not None:
        extra["training_state_dict"] = {
            k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()
        }
        extra["averaged_steps"] = average.updates
        meta["ema_decay"] = average.decay
        published = average.module
    save_checkpoint(path, published, extra=extra, meta=meta)


def load_training_checkpoint(
    path: Path,
    model: Any,
    optimizer: Any,
    scaler: Any,
    may_differ: tuple[str, ...] = (),
    average: WeightAverage | None = None,
) -> TrainerState:
    """Load ``path`` into ``model``/``optimizer``/``scaler``; return its trainer state.

    The model gets the weights the optimiser trained (a run that averaged stored them as
    ``training_state_dict``); ``average`` gets the checkpoint's average when it has one,
    and otherwise starts from the model at its first update.

    Args:
        may_differ: model config fields allowed to differ between the checkpoint and
            ``model`` (the weights must still load).
        average: this run's weight average, if it keeps one.
    """
    from vsvio.errors import ModelError
    from vsvio.model.checkpoint import read_checkpoint
    from vsvio.model.config import ModelConfig

    ckpt = read_checkpoint(path)
    try:  # through the dataclass: a field added since the checkpoint reads as its default
        theirs = ModelConfig.from_dict(ckpt["model_config"]).to_dict()
    except (ModelError, TypeError) as exc:
        raise TrainingError(f"{path}: its model config does not load here ({exc})") from None
    ours = model.config.to_dict()
    differ = sorted(k for k in set(theirs) | set(ours)
                    if k not in may_differ and theirs.get(k) != ours.get(k))  # fmt: skip
    if differ:
        raise TrainingError(
            f"{path}: its model config differs from this run's model section ({', '.join(differ)})"
        )
    if "trainer" not in ckpt or "optimizer" not in ckpt:
        raise TrainingError(f"{path}: not a training checkpoint (no trainer/optimizer state)")
    trained = ckpt.get("training_state_dict")
    model.load_state_dict(ckpt["state_dict"] if trained is None else trained)
    if average is not None and trained is not None:
        average.load(ckpt["state_dict"], int(ckpt.get("averaged_steps", 0)))
    # The moments come from the checkpoint, the hyper-parameters from this run's config
    # (they are equal on --resume; --init-from may change e.g. policy_lr_scale).
    hyper = [{k: v for k, v in g.items() if k != "params"} for g in optimizer.param_groups]
    try:
        optimizer.load_state_dict(ckpt["optimizer"])
    except (ValueError, KeyError) as exc:
        raise TrainingError(f"{path}: its optimiser state does not fit this run ({exc})") from None
    for group, values in zip(optimizer.param_groups, hyper, strict=True):
        group.update(values)
    if ckpt.get("scaler") and scaler.is_enabled():
        scaler.load_state_dict(ckpt["scaler"])
    state = TrainerState.from_dict(ckpt["trainer"])
    state.run_config = ckpt.get("run_config", {})  # type: ignore[attr-defined]
    return state


def init_from_checkpoint(
    path: Path,
    model: Any,
    optimizer: Any,
    scaler: Any,
    plan: StagePlan,
    average: WeightAverage | None = None,
) -> TrainerState:
    """Continue from another run's end-of-epoch checkpoint (e.g. a shared warm-up): its
    raw weights, moments and (when both runs average) its weight average."""
    from vsvio.model.config import POLICY_TRAINING_FIELDS

    # A warm-up never runs the policy, so the policy's training switches may change here;
    # so may which gaps the LSTM reads the inertial feature on, which owns no weights (a run
    # trained with the paper's fusion continues switched: docs/generalization.md E37).
    may_differ = (*POLICY_TRAINING_FIELDS, "inertial_with_vision")
    state = load_training_checkpoint(path, model, optimizer, scaler, may_differ, average=average)
    if state.step_in_epoch:
        raise TrainingError(f"{path}: stopped mid-epoch; --init-from needs an epoch-end checkpoint")
    theirs = OmegaConf.merge(OmegaConf.structured(RunConfig().train), state.run_config["train"])
    problem = plan.same_history(StagePlan.from_config(theirs), state.epoch)
    if problem:
        raise TrainingError(
            f"{path}: its first {state.epoch} epochs differ from this run's: {problem}"
        )
    state.rng, state.meters, state.best_value, state.best_epoch = [], [], None, -1
    return state
