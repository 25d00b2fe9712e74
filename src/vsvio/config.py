"""The run config: model + data + training, as structured OmegaConf dataclasses.

Defaults live in code (the dataclasses of :mod:`vsvio.config_schema`). A preset YAML in
``vsvio/presets/`` overrides them, and ``--set a.b=c`` overrides the preset. Everything is
validated in one place, :func:`validate`, and the resolved config is written as
``config.yaml`` into every run folder.

The ``model`` section is the model helper's :class:`vsvio.model.config.ModelConfig`: its
defaults come from the model preset named by ``model_preset`` and the preset YAML's ``model``
keys override single fields.

Baselines are configs, not code: ``train.selection_override`` (``full``, ``random:P``,
``regular:N``) replaces every stage's selection and freezes the policy, while the optimiser,
epochs and learning-rate schedule stay those of the adaptive run.
"""

from __future__ import annotations

import dataclasses
import enum
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from vsvio.config_schema import RunConfig
from vsvio.errors import ConfigError

# ---------------------------------------------------------------------------------------
# presets and overrides


#: The package folder of the ``vsvio train`` presets; other commands keep theirs beside it.
RUN_PRESETS = "presets"


def preset_names(folder: str = RUN_PRESETS) -> list[str]:
    """Names of the presets shipped in ``vsvio/<folder>/`` (default: the run presets)."""
    package = resources.files("vsvio").joinpath(*folder.split("/"))
    return sorted(p.name[: -len(".yaml")] for p in package.iterdir() if p.name.endswith(".yaml"))


def _preset_text(name: str, folder: str = RUN_PRESETS) -> tuple[str, str]:
    """(source name, YAML text) of a shipped preset or of a YAML file path."""
    path = Path(name)
    if name.endswith((".yaml", ".yml")) and path.exists():
        return str(path), path.read_text(encoding="utf-8")
    if name not in preset_names(folder):
        raise ConfigError(
            f"unknown preset {name!r}; choose one of {', '.join(preset_names(folder))} "
            "or give a path to a YAML file"
        )
    source = resources.files("vsvio").joinpath(*folder.split("/"), f"{name}.yaml")
    return f"{folder}/{name}.yaml", source.read_text(encoding="utf-8")


def read_preset(preset: str, folder: str = RUN_PRESETS) -> tuple[str, dict]:
    """(source name, mapping) of a shipped preset (name) or a YAML file (path)."""
    source, text = _preset_text(preset, folder)
    try:
        raw = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML ({exc})") from exc
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: a preset must be a YAML mapping")
    return source, raw


def read_yaml_mapping(path: Path) -> dict:
    """A saved run config (``config.yaml``) as a plain mapping (used by ``--resume``)."""
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the run config ({exc})") from exc
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a run config must be a YAML mapping")
    return raw


def _model_config(model_preset: str, source: str) -> DictConfig:
    """The structured ModelConfig of a model preset (defaults of the ``model`` section)."""
    from vsvio.errors import ModelError
    from vsvio.model.config import preset_config

    try:
        base = preset_config(model_preset)
    except ModelError as exc:
        raise ConfigError(f"{source}: model_preset: {exc}") from exc
    return OmegaConf.structured(base)


def _omegaconf_message(exc: OmegaConfBaseException) -> str:
    """The first line of an OmegaConf error, which names the key and the problem."""
    return str(exc).strip().splitlines()[0]


def _merge_section(target: DictConfig, data: Any, source: str, prefix: str = "") -> None:
    try:
        target.merge_with(data)
    except OmegaConfBaseException as exc:
        raise ConfigError(f"{source}: {prefix}{_omegaconf_message(exc)}") from exc


def _resolve_stage_key(cfg: DictConfig, key: str) -> str:
    """``train.stages.joint.epochs`` → ``train.stages.1.epochs`` (stages addressed by name)."""
    parts = key.split(".")
    if len(parts) >= 3 and parts[0] == "train" and parts[1] == "stages" and not parts[2].isdigit():
        names = [stage.name for stage in cfg.train.stages]
        if parts[2] not in names:
            raise ConfigError(f"--set {key}: no stage named {parts[2]!r} (stages: {names})")
        parts[2] = str(names.index(parts[2]))
    return ".".join(parts)


def _parse_value(key: str, text: str) -> Any:
    """YAML, except that sequence names stay strings: ``[00, 01]`` is not ``[0, 1]``."""
    text = text.strip()
    if key.endswith("_sequences") and not text.startswith(("'", '"')):
        inner = text[1:-1] if text.startswith("[") and text.endswith("]") else text
        return [item.strip().strip("'\"") for item in inner.split(",") if item.strip()]
    return yaml.safe_load(text) if text else None


def _unknown_key(cfg: DictConfig, typed: str, key: str) -> str:
    """Why ``typed`` (resolved to ``key``) names nothing, with the nearest real keys."""
    import difflib

    typed_parts, parts = typed.split("."), key.split(".")
    node: Any = cfg
    for depth, part in enumerate(parts):
        children = _child_keys(node)
        if part not in children:
            where = ".".join(typed_parts[:depth]) or "the config"
            near = difflib.get_close_matches(part, children, n=1, cutoff=0.6)
            hint = f"; did you mean {'.'.join([*typed_parts[:depth], near[0]])!r}?" if near else ""
            choices = ", ".join(children[:12]) + (", …" if len(children) > 12 else "")
            return f"unknown key {typed_parts[depth]!r} in {where}{hint} (keys: {choices})"
        node = node[int(part)] if isinstance(node, ListConfig) else node[part]
    return f"unknown config key {typed!r}"


def _child_keys(node: Any) -> list[str]:
    if isinstance(node, DictConfig):
        return [str(k) for k in node.keys()]
    if isinstance(node, ListConfig):
        return [str(i) for i in range(len(node))]
    return []


def apply_overrides(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """Apply ``a.b=c`` overrides (values parsed as YAML) in place and return ``cfg``.

    Raises:
        ConfigError: a malformed item, an unknown key or a value of the wrong type.
    """
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. train.batch_size=8")
        try:
            value = _parse_value(key, text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {item!r}: value is not valid YAML ({exc})") from exc
        typed, key = key, _resolve_stage_key(cfg, key)
        if OmegaConf.select(cfg, key, default="__missing__") == "__missing__":
            raise ConfigError(f"--set {item!r}: {_unknown_key(cfg, typed, key)}")
        if key.split(".")[0] in ("preset", "model_preset"):
            raise ConfigError(f"--set {item!r}: {key} names the preset; choose it with --preset")
        try:
            OmegaConf.update(cfg, key, value, merge=False)
        except OmegaConfBaseException as exc:
            raise ConfigError(f"--set {item!r}: {_omegaconf_message(exc)}") from exc
    return cfg


def load_config(preset: str = "tiny", overrides: list[str] | None = None) -> DictConfig:
    """Resolve a preset (name or YAML path) plus ``--set`` overrides into a validated config.

    Returns:
        A structured (type-checked, closed) :class:`RunConfig` ``DictConfig``.

    Raises:
        ConfigError: unknown preset or key, wrong type, invalid value.
    """
    source, raw = read_preset(preset)
    return config_from_dict(raw, source, overrides or [], default_preset=Path(preset).stem)


def structured_config(
    schema: type,
    raw: dict,
    source: str,
    overrides: list[str] | None = None,
    default_preset: str = "custom",
) -> DictConfig:
    """A ``schema`` config (with ``preset``, ``model_preset`` and a ``model`` section) from a
    plain dict plus ``--set`` overrides; type-checked but not yet validated.

    The ``model`` section starts as the ModelConfig of ``model_preset`` and the dict's
    ``model`` keys override single fields. Used by ``vsvio train`` (:class:`RunConfig`) and by
    ``vsvio pretrain-flow``.
    """
    raw = dict(raw)
    cfg = OmegaConf.structured(schema)
    cfg.preset = str(raw.pop("preset", default_preset))
    cfg.model_preset = str(raw.pop("model_preset", cfg.preset))
    cfg.model = _model_config(cfg.model_preset, source)
    model_keys = raw.pop("model", None) or {}
    if not isinstance(model_keys, dict):
        raise ConfigError(f"{source}: 'model' must be a mapping of ModelConfig fields")
    _merge_section(cfg.model, model_keys, source, "model: ")
    _merge_section(cfg, raw, source)
    apply_overrides(cfg, overrides or [])
    return cfg


def config_from_dict(
    raw: dict, source: str, overrides: list[str] | None = None, default_preset: str = "custom"
) -> DictConfig:
    """Build a validated config from a plain dict (a preset or a saved ``config.yaml``)."""
    cfg = structured_config(RunConfig, raw, source, overrides, default_preset)
    validate(cfg, f"{source} with --set" if overrides else source)
    return cfg


def load_run_config(path: Path) -> DictConfig:
    """Read a run folder's ``config.yaml`` back (used by ``--resume``)."""
    return config_from_dict(read_yaml_mapping(path), str(path))


def to_yaml(cfg: DictConfig) -> str:
    """The resolved config as YAML (what ``config.yaml`` holds)."""
    return OmegaConf.to_yaml(cfg, resolve=True)


def to_dict(cfg: DictConfig) -> dict:
    """The config as plain Python containers (enums as their values) for checkpoints."""
    return _plain(OmegaConf.to_container(cfg, resolve=True, enum_to_str=True))


def _plain(value: Any) -> Any:
    # weights_only checkpoints accept lists but not tuples of arbitrary depth reliably
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, ListConfig)):
        return [_plain(v) for v in value]
    if isinstance(value, enum.Enum):
        return value.value
    return value


def model_config(cfg: DictConfig, source: str = "config") -> Any:
    """The ``model`` section as a :class:`vsvio.model.config.ModelConfig` instance."""
    from vsvio.errors import ModelError

    try:
        obj = OmegaConf.to_object(cfg.model)
    except (ModelError, OmegaConfBaseException) as exc:  # __post_init__ validates sizes
        raise ConfigError(f"{source}: {exc}") from exc
    if not dataclasses.is_dataclass(obj):
        raise ConfigError(f"{source}: the model section did not resolve to a ModelConfig")
    return obj


# ---------------------------------------------------------------------------------------
# validation: every rule in one place


def _check_selection(text: str, where: str, source: str) -> None:
    from vsvio.model import parse_selection
    from vsvio.model.selection import privileged_refusal

    try:
        privileged = parse_selection(text).privileged
    except Exception as exc:  # ModelError from the selection registry
        raise ConfigError(f"{source}: {where}: {exc}") from exc
    if privileged:  # training has the GT, but a policy trained on an oracle learns nothing
        raise ConfigError(f"{source}: {where}: {privileged_refusal(text)}")


def check_training_rules(cfg: DictConfig, source: str, betas: str) -> None:
    """The rules every training run shares: ``vsvio train`` (:func:`validate`) and
    ``vsvio pretrain-flow`` (:func:`vsvio.flow.config.validate_flow_config`).

    Args:
        cfg: a config with ``train`` (batch size, Adam's betas, grad_clip, device, threads,
            the step counts) and ``data`` (stride, workers) sections.
        source: where the config came from, for the message.
        betas: the key of Adam's betas in this config (e.g. ``train.optimizer.betas``).

    Raises:
        ConfigError: naming ``source`` and the offending key.
    """
    train, data = cfg.train, cfg.data

    def bad(key: str, problem: str) -> ConfigError:
        return ConfigError(f"{source}: {key}: {problem}")

    for key in ("batch_size", "val_every", "log_every"):
        if train[key] < 1:
            raise bad(f"train.{key}", f"must be ≥ 1, got {train[key]}")
    for key in ("max_steps_per_epoch", "threads"):
        if train[key] is not None and train[key] < 1:
            raise bad(f"train.{key}", f"must be ≥ 1 or null, got {train[key]}")
    beta1, beta2 = OmegaConf.select(cfg, betas)
    if not (0 <= beta1 < 1 and 0 <= beta2 < 1):
        raise bad(betas, f"must lie in [0, 1), got {[beta1, beta2]}")
    if train.grad_clip is not None and not train.grad_clip > 0:
        raise bad("train.grad_clip", f"must be > 0 or null, got {train.grad_clip}")
    if not (train.device == "cpu" or train.device.startswith(("cuda", "mps"))):
        raise bad("train.device", f"expected cpu, cuda or cuda:N, got {train.device!r}")
    if data.stride < 1:
        raise bad("data.stride", f"must be ≥ 1, got {data.stride}")
    if data.workers < 0:
        raise bad("data.workers", f"must be ≥ 0, got {data.workers}")


def validate(cfg: DictConfig, source: str = "config") -> None:
    """Check the values that types alone cannot (ranges, names, selection strings).

    Raises:
        ConfigError: naming ``source`` and the offending key.
    """
    train, data = cfg.train, cfg.data
    model_config(cfg, source)

    def bad(key: str, problem: str) -> ConfigError:
        return ConfigError(f"{source}: {key}: {problem}")

    if not train.stages:
        raise bad("train.stages", "needs at least one stage")
    names = [stage.name for stage in train.stages]
    if len(set(names)) != len(names):
        raise bad("train.stages", f"stage names must be unique, got {names}")
    for stage in train.stages:
        key = f"train.stages.{stage.name}"  # as --set addresses it
        if not stage.name or not stage.name.replace("-", "").replace("_", "").isalnum():
            raise bad(key, f"name {stage.name!r} must be letters, digits, '-' or '_'")
        if stage.epochs < 0:
            raise bad(key, f"epochs must be ≥ 0, got {stage.epochs}")
        if not stage.lr > 0:
            raise bad(key, f"lr must be > 0, got {stage.lr}")
        _check_selection(stage.selection, f"{key}.selection", source)
    if sum(stage.epochs for stage in train.stages) < 1:
        raise bad("train.stages", "the stages must add up to at least one epoch")
    if train.selection_override is not None:
        _check_selection(train.selection_override, "train.selection_override", source)
        if train.selection_override.startswith("learned"):
            raise bad("train.selection_override", "a baseline override must be a fixed strategy")
    if train.val_selection is not None:
        _check_selection(train.val_selection, "train.val_selection", source)
    check_training_rules(cfg, source, betas="train.optimizer.betas")
    if not train.optimizer.policy_lr_scale > 0:
        raise bad("train.optimizer.policy_lr_scale", "must be > 0")
    if train.loss.segment_weight < 0:
        raise bad("train.loss.segment_weight", f"must be ≥ 0, got {train.loss.segment_weight}")
    if train.loss.angle_weight < 0 or train.loss.usage_weight < 0:
        raise bad("train.loss", "weights must be ≥ 0")
    if train.loss.policy_target not in (None, "gain"):
        raise bad(
            "train.loss.policy_target", f"expected null or gain, got {train.loss.policy_target!r}"
        )
    if train.loss.policy_target is not None and not 0 < train.loss.target_usage < 1:
        raise bad("train.loss.target_usage", f"must be in (0, 1), got {train.loss.target_usage}")
    if train.loss.policy_weight < 0:
        raise bad("train.loss.policy_weight", "must be ≥ 0")
    if train.loss.teacher_decisions not in ("sample", "fire"):
        raise bad("train.loss.teacher_decisions",
                  f"expected sample or fire, got {train.loss.teacher_decisions!r}")  # fmt: skip
    if train.loss.branches not in ("taken", "both"):
        raise bad("train.loss.branches", f"expected taken or both, got {train.loss.branches!r}")
    learned = any(
        (train.selection_override or s.selection).startswith("learned")
        for s in train.stages
        if s.epochs > 0
    )
    if train.loss.branches == "both" and learned and train.loss.policy_target != "gain":
        raise bad(
            "train.loss.branches",
            "both branches in a learned stage need the teacher "
            "(train.loss.policy_target=gain): λ's Gumbel estimate runs one branch",
        )
    if train.loss.teacher_horizon < 1:
        raise bad("train.loss.teacher_horizon", f"must be ≥ 1, got {train.loss.teacher_horizon}")
    if not train.temperature.initial > 0 or train.temperature.decay < 0:
        raise bad("train.temperature", "initial must be > 0 and decay ≥ 0")
    if data.window < 2:
        raise bad("data.window", f"a window needs at least 2 frames, got {data.window}")
    if train.keep_every is not None and train.keep_every < 1:
        raise bad("train.keep_every", f"must be ≥ 1 or null, got {train.keep_every}")
    if not 0 <= train.inertial_dropout < 1:
        raise bad("train.inertial_dropout", f"must be in [0, 1), got {train.inertial_dropout}")
    if train.ema_decay is not None and not 0 < train.ema_decay < 1:
        raise bad("train.ema_decay", f"must be in (0, 1) or null, got {train.ema_decay}")
    if train.ema_start < 0:
        raise bad("train.ema_start", f"must be ≥ 0, got {train.ema_start}")
    from vsvio.model.init import INITS

    if train.init not in INITS:
        raise bad("train.init", f"must be one of {', '.join(INITS)}, got {train.init!r}")
    if not 0 <= train.burn_in <= data.window - 2:
        raise bad("train.burn_in", f"must be in [0, data.window - 2] = [0, {data.window - 2}] "
                  f"(at least one gap left to train), got {train.burn_in}")  # fmt: skip
    from vsvio.data.registry import DATASETS

    if data.dataset not in DATASETS:
        raise bad("data.dataset", f"unknown dataset {data.dataset!r}; choose {sorted(DATASETS)}")
    if data.imu_frame not in ("imu", "vehicle"):
        raise bad("data.imu_frame", f"expected imu or vehicle, got {data.imu_frame!r}")
