"""Shipped pretrained models: a name instead of a checkpoint path.

The package carries a few small models in ``vsvio/pretrained/`` with a ``manifest.json``
that the recipe in ``bench/sim_models/`` writes beside them::

    {"models": {NAME: {"file": "sim-tiny-full.pt", "kind": "vio" | "flownet",
                       "preset": "tiny", "image_size": [64, 208], "trained_on": "...",
                       "selection": "full", "usage": 100.0, "t_rel": 4.2, ...}}}

Everywhere a checkpoint path is accepted (``--checkpoint``, ``NAME=CKPT:SELECTION``,
``StreamingVIO.from_checkpoint``, ``train.flownet``) a shipped name works too:
:func:`resolve_checkpoint` turns it into the file's path. An existing file of the same name
wins, so a user's own ``sim-tiny-full`` file is never shadowed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from vsvio.errors import CheckpointError

MANIFEST = "manifest.json"
#: The file that marks a folder written by ``vsvio export`` (:mod:`vsvio.export`).
EXPORT_MANIFEST = "vsvio_onnx.json"
#: The command-line words that choose the engine an export folder needs.
ONNX_ENGINE_OPTION = "--engine onnx"


@dataclass(frozen=True)
class ShippedModel:
    """One entry of the manifest.

    Attributes:
        name: what users type (``sim-tiny-adaptive``).
        path: the file inside the installed package.
        kind: ``vio`` (a vsvio checkpoint) or ``flownet`` (encoder weights for
            ``train.flownet``).
        info: every other manifest field (preset, image size, training data, usage, t_rel…).
    """

    name: str
    path: Path
    kind: str
    info: dict[str, Any] = field(default_factory=dict)


def _folder() -> Path:
    return Path(str(resources.files("vsvio") / "pretrained"))


def shipped_models() -> dict[str, ShippedModel]:
    """Every shipped model by name (empty when the package carries none)."""
    manifest = _folder() / MANIFEST
    if not manifest.is_file():
        return {}
    try:
        entries = json.loads(manifest.read_text(encoding="utf-8"))["models"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{manifest}: unreadable shipped-model manifest ({exc})") from None
    out = {}
    for name, entry in entries.items():
        info = {k: v for k, v in entry.items() if k not in ("file", "kind")}
        out[name] = ShippedModel(name, _folder() / entry["file"], entry.get("kind", "vio"), info)
    return out


def is_export_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder written by ``vsvio export`` (it holds the manifest)."""
    return (Path(path) / EXPORT_MANIFEST).is_file()


def export_refusal(path: str | os.PathLike) -> str:
    """The one line for an export folder given where a torch checkpoint is needed."""
    return (
        f"{path}: an ONNX export ({EXPORT_MANIFEST}), not a checkpoint; only the onnx engine "
        f"runs it ({ONNX_ENGINE_OPTION}), or give the .pt it was exported from"
    )


def resolve_checkpoint(spec: str | os.PathLike, exports: bool = False) -> Path:
    """A checkpoint path, or the file of the shipped model named ``spec``.

    Args:
        spec: a file, a shipped model's name, or (with ``exports``) an export folder.
        exports: accept a folder written by ``vsvio export`` and return it as is (for the
            onnx engine); without it such a folder is refused with :func:`export_refusal`.

    Raises:
        CheckpointError: neither a file nor a shipped name; the message lists the names, or
            says that a folder was given where a file belongs.
    """
    path = Path(spec)
    if path.is_file():
        return path
    if is_export_folder(path):
        if exports:
            return path
        raise CheckpointError(export_refusal(path))
    models = shipped_models()
    if str(spec) in models:
        shipped = models[str(spec)]
        if not shipped.path.is_file():
            raise CheckpointError(
                f"shipped model {spec!r}: its file {shipped.path.name} is missing from the "
                "installed package; reinstall vsvio"
            )
        return shipped.path
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.pt"))
        inside = f"it holds {', '.join(found)}, e.g." if found else "give a file inside it such as"
        example = path / (found or ["last.pt"])[0]
        raise CheckpointError(f"{path}: is a folder, not a checkpoint file; {inside} {example}")
    names = ", ".join(sorted(models)) or "none in this install"
    raise CheckpointError(f"{path}: checkpoint file not found (shipped models: {names})")
