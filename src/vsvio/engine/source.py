"""What a ``--checkpoint`` names, and which engines can run it.

A checkpoint file or a shipped model's name gives a :class:`~vsvio.model.vio.VIO`, which
every engine runs (the onnx engine exports it once, cached by its content). A folder written
by ``vsvio export`` holds only graphs: its ``vsvio_onnx.json`` says so, the onnx engine runs
it as it is, and any other engine refuses it in one line. ``run``, ``evaluate``, ``bench``
and :meth:`vsvio.inference.StreamingVIO.from_checkpoint` all load through here, so the same
words mean the same model everywhere.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from vsvio.errors import CheckpointError
from vsvio.model.zoo import export_refusal, is_export_folder, resolve_checkpoint


def resolve_source(spec: str | os.PathLike, engine: str = "reference") -> Path:
    """The checkpoint file or export folder that ``spec`` names, checked against ``engine``.

    Args:
        spec: a checkpoint file, a shipped model's name or an export folder.
        engine: the engine that will run it (a key of :data:`vsvio.engine.ENGINES`).

    Raises:
        CheckpointError: nothing of the kind, or an export folder for an engine other than
            onnx.
    """
    path = resolve_checkpoint(spec, exports=True)
    if engine != "onnx" and is_export_folder(path):
        raise CheckpointError(export_refusal(path))
    return path


def load_source(
    spec: str | os.PathLike, engine: str = "reference", device: torch.device | str = "cpu"
) -> tuple[Any, dict]:
    """The model ``spec`` names, as the engine will take it, and its ``meta``.

    Returns:
        ``(model, meta)``: a :class:`~vsvio.model.vio.VIO` in eval mode on ``device`` for a
        checkpoint, or an :class:`~vsvio.export.ExportedModel` for an export folder; ``meta``
        is the checkpoint's (the sensor setup it was trained with, among others).

    Raises:
        CheckpointError: see :func:`resolve_source` and
            :func:`vsvio.model.checkpoint.load_checkpoint`.
        ExportError: a damaged export folder.
    """
    path = resolve_source(spec, engine)
    if is_export_folder(path):
        from vsvio.export import load_export

        exported = load_export(path)
        return exported, exported.meta
    from vsvio.model.checkpoint import load_checkpoint

    model, ckpt = load_checkpoint(path, device=device)
    return model, ckpt.get("meta") or {}


def source_meta(spec: str | os.PathLike) -> dict:
    """The ``meta`` of a checkpoint or export folder, without building the model."""
    path = resolve_checkpoint(spec, exports=True)
    if is_export_folder(path):
        from vsvio.export import load_export

        return load_export(path).meta
    from vsvio.model.checkpoint import read_checkpoint

    return read_checkpoint(path).get("meta") or {}
