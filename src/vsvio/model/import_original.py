"""Pretrained weights from elsewhere: the paper's checkpoints and FlowNet-S.

**Original Visual-Selective-VIO checkpoints** (``vf_512_if_256_*.model``, a plain
``torch.save(state_dict)``; layout in ``../shared/data/layouts/``) map by prefix only,
because vsvio names its modules like the original:

==================================  =====================
original prefix                     vsvio prefix
==================================  =====================
``Feature_net.inertial_encoder.``   ``inertial_encoder.``
``Feature_net.`` (conv*, head)      ``visual_encoder.``
``Pose_net.`` (``rnn``, regressor)  ``pose_net.``
``Policy_net.``                     ``policy.``
==================================  =====================

Two things a converter could get wrong are the same on both sides, on purpose: the LSTM is
one ``nn.LSTM`` (``rnn.weight_ih_l0`` …), not per-layer cells, and the policy keeps the
original's logit order (index 0 = use vision, :data:`vsvio.model.policy.VISION`), so no
rows are swapped. Decisions are still exposed as 1 = vision used.

**FlowNet-S (BN)** (``flownets_bn_EPE2.459.pth.tar``: ``{'epoch', 'arch', 'state_dict',
'best_EPE', 'div_flow'}``): only ``conv1`` … ``conv6`` (not ``conv6_1``, the decoder or the
flow heads) map onto :class:`~vsvio.model.visual.VisualEncoder`. Note that FlowNet-S was
trained on ``x/255 - mean(≈0.4)`` while vsvio feeds ``x/255 - 0.5``, as the paper did.

**vsvio pretrain-flow** writes ``RUN/flownet.pt`` in the same layout (plus ``preset`` and
``model_config``), at the width of its preset, so :func:`load_flownet` loads it the same way;
a width that does not fit the target encoder is refused in one line that names both.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from vsvio.errors import CheckpointError
from vsvio.model.checkpoint import safe_torch_load, save_checkpoint
from vsvio.model.visual import FLOWNET_LAYERS, VisualEncoder
from vsvio.model.zoo import resolve_checkpoint

logger = logging.getLogger(__name__)

#: Original key prefix → vsvio key prefix, most specific first.
ORIGINAL_PREFIXES: tuple[tuple[str, str], ...] = (
    ("Feature_net.inertial_encoder.", "inertial_encoder."),
    ("Feature_net.", "visual_encoder."),
    ("Pose_net.", "pose_net."),
    ("Policy_net.", "policy."),
)

_FLOWNET_ENCODER = tuple(name for name, *_ in FLOWNET_LAYERS)


def _rename(key: str) -> str | None:
    for old, new in ORIGINAL_PREFIXES:
        if key.startswith(old):
            return new + key[len(old) :]
    return None


def _shape_problems(
    source: dict[str, torch.Tensor], target: dict[str, torch.Tensor], names: dict[str, str]
) -> list[str]:
    return [
        f"{names[k]}: {list(v.shape)} in the file, the model needs {list(target[k].shape)}"
        for k, v in source.items()
        if k in target and tuple(v.shape) != tuple(target[k].shape)
    ]


def _as_state_dict(obj: Any, source: Path) -> dict[str, torch.Tensor]:
    if isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        obj = obj["state_dict"]
    if (
        not isinstance(obj, dict)
        or not obj
        or not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in obj.items())
    ):
        raise CheckpointError(f"{source}: expected a state_dict (str → tensor), got "
                              f"{type(obj).__name__}")  # fmt: skip
    # DataParallel checkpoints prefix every key with "module."
    return {k.removeprefix("module."): v for k, v in obj.items()}


def _load_foreign(path: str | os.PathLike) -> tuple[Path, dict[str, torch.Tensor]]:
    source, obj = _read_foreign(path)
    return source, _as_state_dict(obj, source)


def _read_foreign(path: str | os.PathLike) -> tuple[Path, Any]:
    source = resolve_checkpoint(path)
    try:
        obj = safe_torch_load(source)
    except CheckpointError as exc:
        raise CheckpointError(
            f"{exc}. vsvio only reads weights with torch.load(weights_only=True); if you trust "
            "this file, re-save its tensors once with torch.save(torch.load(PATH, "
            "weights_only=False)['state_dict'], 'weights.pt') and import that"
        ) from None
    return source, obj


def convert_original(
    state_dict: dict[str, torch.Tensor], model: Any, source: str = "<state_dict>"
) -> dict[str, torch.Tensor]:
    """Rename an original state_dict to vsvio keys and check it against ``model``.

    Args:
        state_dict: the original ``DeepVIO`` state_dict.
        model: the :class:`~vsvio.model.vio.VIO` that will receive it (paper preset).
        source: name used in error messages.

    Returns:
        The state_dict with vsvio keys, ready for ``model.load_state_dict(strict=True)``.

    Raises:
        CheckpointError: unknown, missing or mis-shaped keys (all listed).
    """
    renamed: dict[str, torch.Tensor] = {}
    names: dict[str, str] = {}
    unknown = []
    for key, value in state_dict.items():
        new = _rename(key)
        if new is None:
            unknown.append(key)
            continue
        renamed[new] = value
        names[new] = key
    target = model.state_dict()
    unknown += [names[k] for k in renamed if k not in target]
    missing = sorted(k for k in target if k not in renamed)
    problems = _shape_problems(renamed, target, names)
    if unknown or missing or problems:
        parts = []
        if problems:
            parts.append("shape mismatch: " + "; ".join(problems))
        if unknown:
            parts.append(f"unexpected keys: {', '.join(sorted(unknown)[:8])}")
        if missing:
            parts.append(f"missing keys (vsvio names): {', '.join(missing[:8])}")
        raise CheckpointError(
            f"{source}: not the published Visual-Selective-VIO layout (512x256, v 512, i 256, "
            f"fuse cat, LSTM 2x1024): " + " | ".join(parts)
        )
    return {k: renamed[k].clone() for k in target}


def import_original(
    path: str | os.PathLike, out: str | os.PathLike, device: torch.device | str = "cpu"
) -> tuple[Any, Path]:
    """Convert a published ``.model`` file into a vsvio checkpoint (paper preset).

    Returns:
        ``(model, out_path)``: the loaded model (eval mode) and the written checkpoint.
    """
    from vsvio.model.vio import build_model

    source, state = _load_foreign(path)
    model = build_model("paper")
    model.load_state_dict(convert_original(state, model, str(source)), strict=True)
    target = save_checkpoint(
        out, model, meta={"source": str(source), "imported_from": "Visual-Selective-VIO"}
    )
    logger.info("converted %s (%d tensors) into %s", source, len(state), target)
    return model.to(device).eval(), target


@dataclass
class FlowNetImport:
    """What :func:`load_flownet` found.

    Attributes:
        state_dict: encoder weights with :class:`VisualEncoder` keys (``conv1.0.weight`` …).
        matched: encoder keys taken from the file.
        missing: encoder keys the file does not have (BN ``num_batches_tracked``, the head).
        ignored: file keys that are not part of the encoder (decoder, flow heads, conv6_1).
    """

    state_dict: dict[str, torch.Tensor] = field(repr=False)
    matched: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        return (f"{len(self.matched)} keys matched, {len(self.missing)} missing "
                f"({', '.join(self.missing)}), {len(self.ignored)} ignored")  # fmt: skip


def load_flownet(path: str | os.PathLike, target: Any | None = None) -> FlowNetImport:
    """Read FlowNet-S (BN) encoder weights; load them into ``target`` if given.

    Args:
        path: ``flownets_bn_EPE2.459.pth.tar``, a ``vsvio pretrain-flow`` ``flownet.pt``, or
            a bare state_dict of the same keys.
        target: a :class:`~vsvio.model.vio.VIO` or :class:`VisualEncoder`; ``None`` checks
            the shapes against a width-1 encoder and loads nothing.

    Returns:
        :class:`FlowNetImport` with the matched, missing and ignored keys.

    Raises:
        CheckpointError: unreadable file, no encoder key at all, or a shape mismatch (for
            example a ``visual_width`` other than 1).
    """
    source, obj = _read_foreign(path)
    state = _as_state_dict(obj, source)
    encoder = getattr(target, "visual_encoder", target)
    if encoder is None:
        with torch.device("meta"):
            encoder = VisualEncoder((256, 512))
    if not isinstance(encoder, VisualEncoder):
        raise CheckpointError(f"load_flownet: cannot load into {type(target).__name__}")
    wanted = encoder.state_dict()
    taken = {k: v for k, v in state.items() if k.split(".", 1)[0] in _FLOWNET_ENCODER}
    ignored = sorted(k for k in state if k not in taken)
    if not taken:
        raise CheckpointError(f"{source}: no FlowNet-S encoder keys (conv1 … conv6) found")
    unexpected = sorted(k for k in taken if k not in wanted)
    problems = _shape_problems(taken, wanted, {k: k for k in taken})
    if unexpected or problems:
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            detail = problems[0] + more
        else:
            detail = f"unexpected keys {', '.join(unexpected[:4])}"
        raise CheckpointError(
            f"{source}: {_describe_file(obj, taken)} does not fit this model's visual encoder "
            f"(visual_width {_width(encoder.conv1[0].weight.shape[0]):g}): {detail}; "
            + _fix_hint(obj)
        )
    result = FlowNetImport(
        state_dict=taken,
        matched=sorted(taken),
        missing=sorted(k for k in wanted if k not in taken),
        ignored=ignored,
    )
    if target is not None:
        encoder.load_state_dict(taken, strict=False)
    logger.info("FlowNet-S %s: %d matched, %d missing, %d ignored keys", source,
                len(result.matched), len(result.missing), len(result.ignored))  # fmt: skip
    return result


def _width(conv1_channels: int) -> float:
    """The ``visual_width`` whose encoder has ``conv1_channels`` (64 at width 1)."""
    return conv1_channels / FLOWNET_LAYERS[0][1]


def _describe_file(obj: Any, encoder_state: dict[str, torch.Tensor]) -> str:
    conv1 = encoder_state.get("conv1.0.weight")
    width = f"visual_width {_width(conv1.shape[0]):g}" if conv1 is not None else "no conv1"
    if isinstance(obj, dict) and isinstance(obj.get("model_config"), dict):
        return f"its encoder (vsvio pretrain-flow, preset {obj.get('preset', '?')}, {width})"
    return f"its FlowNet-S encoder ({width})"


def _fix_hint(obj: Any) -> str:
    if isinstance(obj, dict) and isinstance(obj.get("model_config"), dict):
        return "train the model preset it was pretrained for, or pretrain-flow with this one"
    return "the published FlowNet-S fits visual_width 1 (the paper preset) only"
