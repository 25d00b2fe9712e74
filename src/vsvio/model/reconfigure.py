"""A trained model with options that own no parameters changed (``vsvio reconfigure``).

Some model options change what the network computes without adding or reshaping a single
weight: ``model.inertial_with_vision`` (which gaps the LSTM reads the inertial feature on),
``model.rotation_residual_scale``. A trained checkpoint can be switched on those and
evaluated as it is, without training again. Anything that changes the parameters (a size,
another fusion with weights) is refused: the weights would not fit.
"""

from __future__ import annotations

import os
from pathlib import Path

from vsvio.errors import CheckpointError, ConfigError, ModelError
from vsvio.model.checkpoint import (
    RESERVED_KEYS,
    read_checkpoint,
    save_checkpoint,
    state_dict_mismatch,
)
from vsvio.model.config import ModelConfig
from vsvio.model.zoo import resolve_checkpoint


def overridden_config(config: dict, overrides: list[str]) -> ModelConfig:
    """The model config ``config`` with ``["model.a=1", …]`` applied by the run configs'
    own ``--set`` rules (:func:`vsvio.config.apply_overrides`: typed values, known keys).

    Raises:
        ModelError: a key outside ``model.``; ConfigError: a malformed or unknown override,
            or a value of the wrong type.
    """
    from omegaconf import OmegaConf

    from vsvio.config import apply_overrides, model_config

    for text in overrides:
        if not text.split("=", 1)[0].strip().startswith("model."):
            raise ModelError(f"--set {text!r}: write model.OPTION=VALUE")
    cfg = OmegaConf.create({"model": OmegaConf.structured(ModelConfig.from_dict(config))})
    return model_config(apply_overrides(cfg, list(overrides)), "--set")


def reconfigure_checkpoint(
    source: str | os.PathLike, out: str | os.PathLike, overrides: list[str]
) -> Path:
    """Write ``source`` (a file or a shipped model's name) to ``out`` with the model
    options ``overrides`` changed and the same weights; the meta records what was done.

    Raises:
        CheckpointError: ``out`` exists, a bad override, or one that would change the
            parameters; the message names the file.
    """
    from vsvio.model.vio import VIO

    path = resolve_checkpoint(source)
    target = Path(out)
    if target.exists():
        raise CheckpointError(f"{target}: exists; choose another --out")
    ckpt = read_checkpoint(path)
    try:
        config = overridden_config(ckpt["model_config"], overrides)
    except (ModelError, ConfigError, TypeError) as exc:
        raise CheckpointError(f"{path}: {exc}") from None
    model = VIO(config, preset=str(ckpt.get("preset", "custom")))
    problem = state_dict_mismatch(model.state_dict(), ckpt["state_dict"])
    if problem:
        raise CheckpointError(
            f"{path}: {' '.join(overrides)} changes the model's parameters ({problem}); only "
            "options that own no weights can be changed on a trained model"
        )
    model.load_state_dict(ckpt["state_dict"], strict=True)
    extra = {k: v for k, v in ckpt.items() if k not in RESERVED_KEYS and k != "meta"}
    done = {"from": str(path), "set": list(overrides)}
    meta = {**(ckpt.get("meta") or {}), "reconfigured": done}
    return save_checkpoint(target, model, extra=extra, meta=meta)
