"""Checkpoints: one plain dict, written atomically, read with ``weights_only=True``.

Layout::

    {"format": "vsvio-checkpoint", "version": 1, "preset": str, "model_config": dict,
     "state_dict": dict[str, Tensor], "meta": dict, ...}

Training adds ``"optimizer"``, ``"trainer"`` and ``"run_config"``; :func:`load_checkpoint`
keeps and returns every extra key. Only tensors, dicts, lists, str, int, float and bool go
in, so loading never unpickles code: a file that needs it is refused.
"""

from __future__ import annotations

import logging
import os
import pickle
from pathlib import Path
from typing import Any

import torch

from vsvio import __version__
from vsvio.atomic import atomic_path
from vsvio.errors import CheckpointError, ModelError
from vsvio.model.config import ModelConfig
from vsvio.model.zoo import resolve_checkpoint

logger = logging.getLogger(__name__)

FORMAT = "vsvio-checkpoint"
VERSION = 1
RESERVED_KEYS = ("format", "version", "preset", "model_config", "state_dict")


def checkpoint_dict(model: Any, extra: dict[str, Any] | None = None,
                    meta: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """The checkpoint dict of ``model`` (a :class:`~vsvio.model.vio.VIO`), tensors on CPU."""
    extra = dict(extra or {})
    clash = sorted(set(extra) & set(RESERVED_KEYS))
    if clash:
        raise CheckpointError(f"extra checkpoint keys {clash} would overwrite the model's own")
    state = {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}
    merged_meta = {"vsvio_version": __version__, **extra.pop("meta", {}), **(meta or {})}
    return {
        "format": FORMAT,
        "version": VERSION,
        "preset": str(getattr(model, "preset", "custom")),
        "model_config": model.config.to_dict(),
        "state_dict": state,
        "meta": merged_meta,
        **extra,
    }


def save_checkpoint(
    path: str | os.PathLike,
    model: Any,
    extra: dict[str, Any] | None = None,
    meta: dict[str, Any] | None = None,
) -> Path:
    """Write ``model`` (and ``extra`` top-level keys) to ``path`` atomically.

    Args:
        path: destination file (``.pt``).
        model: a :class:`~vsvio.model.vio.VIO`.
        extra: more top-level keys (``optimizer``, ``trainer``, ``run_config`` …); plain
            data only.
        meta: merged into ``ckpt["meta"]`` (e.g. source file, metrics).

    Returns:
        ``path`` as a :class:`Path`.
    """
    target = Path(path)
    ckpt = checkpoint_dict(model, extra=extra, meta=meta)
    with atomic_path(target) as tmp:
        torch.save(ckpt, tmp)
    logger.info("saved checkpoint %s", target)
    return target


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read and validate a checkpoint dict (no model built), tensors on CPU.

    Raises:
        CheckpointError: missing, not a torch file, carrying pickled code, or not a vsvio
            checkpoint; the message names the file.
    """
    source = resolve_checkpoint(path)
    ckpt = safe_torch_load(source)
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        found = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        hint = ""
        if isinstance(ckpt, dict) and "Feature_net.conv1.0.weight" in ckpt:
            hint = "; it looks like an original Visual-Selective-VIO model (vsvio import-original)"
        raise CheckpointError(f"{source}: not a vsvio checkpoint (format {found!r}){hint}")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(
            f"{source}: checkpoint version {ckpt.get('version')!r}, this vsvio reads {VERSION}"
        )
    for key in ("model_config", "state_dict"):
        if not isinstance(ckpt.get(key), dict):
            raise CheckpointError(f"{source}: checkpoint has no {key!r} dict")
    return ckpt


def safe_torch_load(source: Path) -> Any:
    """``torch.load(weights_only=True)`` with clear errors for unsafe or foreign files."""
    try:
        with open(source, "rb") as handle:
            magic = handle.read(2)
    except OSError as exc:
        raise CheckpointError(f"{source}: cannot read checkpoint ({exc.strerror})") from None
    # torch.save writes a zip archive ("PK"); the legacy format is a pickle (protocol byte 0x80)
    if magic != b"PK" and not magic.startswith(b"\x80"):
        raise CheckpointError(f"{source}: not a PyTorch checkpoint (not a torch.save file)")
    try:
        return torch.load(source, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        globals_ = [line for line in lines if "global" in line.lower()]
        if globals_:
            # weights_only refuses globals (classes, functions): the file carries code.
            raise CheckpointError(
                f"{source}: refused to load: the file carries pickled Python objects or code, "
                f"which weights_only=True does not execute ({globals_[0]})"
            ) from None
        raise CheckpointError(
            f"{source}: not a readable torch checkpoint ({lines[-1] if lines else exc!r})"
        ) from None
    except Exception as exc:  # torch raises assorted types (KeyError, EOFError, …) on junk
        raise CheckpointError(
            f"{source}: not a readable torch checkpoint ({type(exc).__name__}: {exc})"
        ) from None


def load_checkpoint(
    path: str | os.PathLike, device: torch.device | str = "cpu"
) -> tuple[Any, dict[str, Any]]:
    """Build the model stored in ``path`` (a file, or a shipped model's name).

    Returns:
        ``(model, ckpt)``: the :class:`~vsvio.model.vio.VIO` in eval mode on ``device``,
        and the whole checkpoint dict (extra keys such as ``optimizer`` included).

    Raises:
        CheckpointError: see :func:`read_checkpoint`, or weights that do not fit the config.
    """
    from vsvio.model.vio import VIO

    source = resolve_checkpoint(path)
    ckpt = read_checkpoint(source)
    kind = (ckpt.get("meta") or {}).get("kind")
    if kind is not None and kind != "vio":
        raise CheckpointError(
            f"{source}: a {kind} checkpoint, not a VIO model"
            + (
                f"; start a VIO from its encoder with vsvio train --set "
                f"train.flownet={source.parent / 'flownet.pt'}"
                if kind == "flownet-pretrain"
                else ""
            )
        )
    try:
        config = ModelConfig.from_dict(ckpt["model_config"])
    except (ModelError, TypeError) as exc:
        raise CheckpointError(f"{source}: bad model_config: {exc}") from None
    model = VIO(config, preset=str(ckpt.get("preset", "custom")))
    problem = state_dict_mismatch(model.state_dict(), ckpt["state_dict"])
    if problem:
        raise CheckpointError(f"{source}: weights do not fit its model config: {problem}")
    try:
        model.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as exc:
        message = " ".join(str(exc).split())[:300]
        raise CheckpointError(f"{source}: weights do not fit its model config: {message}") from None
    return model.to(device).eval(), ckpt


def state_dict_mismatch(expected: dict, found: dict) -> str | None:
    """A short account of how ``found`` weights differ from the model's, or ``None``."""
    missing = [k for k in expected if k not in found]
    extra = [k for k in found if k not in expected]
    shapes = [
        k
        for k in expected
        if k in found
        and hasattr(found[k], "shape")
        and tuple(found[k].shape) != tuple(expected[k].shape)
    ]
    parts = []
    if shapes:
        k = shapes[0]
        parts.append(
            f"{len(shapes)} tensor(s) of another shape, e.g. {k} is "
            f"{tuple(found[k].shape)} in the file but {tuple(expected[k].shape)} in the model"
        )
    if missing:
        parts.append(f"{len(missing)} missing, e.g. {missing[0]}")
    if extra:
        parts.append(f"{len(extra)} unexpected, e.g. {extra[0]}")
    return "; ".join(parts) or None
