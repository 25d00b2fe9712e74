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

from omegaconf import OmegaConf

from vsvio.errors import CheckpointError, ModelError
from vsvio.model.checkpoint import (
    RESERVED_KEYS,
    read_checkpoint,
    save_checkpoint,
    state_dict_mismatch,
)
from vsvio.model.config import ModelConfig
from vsvio.model.zoo import resolve_checkpoint


def model_overrides(overrides: list[str]) -> dict:
    """``["model.a=1", …]`` → ``{"a": 1, …}``; every key must be a model option.

    Raises:
        ModelError: a malformed override, a key outside ``model.``, or an unknown option.
    """
    for text in overrides:
        if "=" not in text or not text.split("=", 1)[0].startswith("model."):
            raise ModelError(f"--set {text!r}: write model.OPTION=VALUE")
    try:
        parsed = OmegaConf.to_container(OmegaConf.from_dotlist(list(overrides)))
    except Exception as exc:  # OmegaConf's grammar errors have assorted types
        raise ModelError(f"--set {' '.join(overrides)!r}: {exc}") from None
    values = parsed.get("model", {})
    known = set(ModelConfig.__dataclass_fields__)
    for key in values:
        if key not in known:
            options = ", ".join(sorted(known))
            raise ModelError(f"--set model.{key}: unknown model option (options: {options})")
    return values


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
        values = model_overrides(overrides)
        config = ModelConfig.from_dict({**ckpt["model_config"], **values})
    except (ModelError, TypeError) as exc:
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
