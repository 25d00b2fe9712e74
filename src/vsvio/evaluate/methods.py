"""What an evaluation compares: methods (a name, a checkpoint, a selection) and their names.

A method is written ``NAME=CKPT[:SELECTION]`` on the command line (:func:`parse_method`) or
given as tuples or a mapping from Python (:func:`normalize_methods`). This module is a leaf:
the pipeline, the figures and the CLI all import it, and it imports none of them.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path

from vsvio.errors import CheckpointError, EvaluationError, ModelError
from vsvio.model.zoo import resolve_checkpoint

#: Without a selection, a method decides as its checkpoint records
#: (:func:`vsvio.model.selection.own_selection`: ``learned:fire`` for the taught policy,
#: ``full`` for a full-modality baseline), or by this for a checkpoint that records none.
DEFAULT_SELECTION = "learned"

#: ``{name: (checkpoint, selection, matched_to)}``; ``matched_to`` is ``{"method": NAME,
#: "usage": %}`` for a baseline set to another method's usage, else ``None``.
MethodSpec = dict[str, tuple[Path, str, dict | None]]


def _valid_selection(text: str) -> bool:
    from vsvio.model.selection import parse_selection

    try:
        parse_selection(text)
    except ModelError:
        return False
    return True


def is_deterministic(selection: str) -> bool:
    """Whether every seed gives the same run (``full``, ``imu-only``, ``regular:N``,
    ``learned:THRESH``); ``learned`` and ``random:P`` sample."""
    from vsvio.model.selection import parse_selection

    return parse_selection(selection).deterministic


def is_privileged(selection: str) -> bool:
    """Whether the selection reads the ground truth (``oracle:U``): evaluation only, and
    labelled so wherever it is reported."""
    from vsvio.model.selection import parse_selection

    return parse_selection(selection).privileged


def is_adaptive(selection: str) -> bool:
    """Whether the policy decides (``learned``, ``learned:THRESH``, ``learned:fire``)."""
    from vsvio.model.selection import parse_selection

    return parse_selection(selection).uses_policy


def parse_method(text: str) -> tuple[str, Path, str | None]:
    """``"NAME=CKPT[:SELECTION]"`` → ``(name, checkpoint, selection)``.

    The selection is split off at the leftmost ``:`` whose remainder parses as a selection,
    so ``a.pt:learned:0.5`` gives ``learned:0.5`` and a path that itself holds ``:`` keeps
    it. Without one it is ``None``: the checkpoint's own (:func:`normalize_methods`).

    Raises:
        EvaluationError: no ``=``, an empty name or an empty checkpoint.
    """
    name, sep, rest = text.partition("=")
    name, rest = name.strip(), rest.strip()
    if not sep or not name or not rest:
        raise EvaluationError(f"method {text!r}: write NAME=CHECKPOINT[:SELECTION]")
    for match in re.finditer(":", rest):
        candidate = rest[match.end() :]
        if candidate and _valid_selection(candidate):
            checkpoint = rest[: match.start()]
            if not checkpoint:
                raise EvaluationError(f"method {text!r}: the checkpoint path is empty")
            return name, Path(checkpoint), candidate
    if not Path(rest).exists():
        # ``a.pt:regualr:5``: when a prefix is a file or a shipped model's name, the typo
        # is in the selection
        from vsvio.model.zoo import shipped_models

        for match in re.finditer(":", rest):
            prefix = rest[: match.start()]
            if Path(prefix).is_file() or prefix in shipped_models():
                from vsvio.model.selection import parse_selection

                try:
                    parse_selection(rest[match.end() :])
                except ModelError as exc:
                    raise EvaluationError(f"method {text!r}: {exc}") from None
    return name, Path(rest), None


def normalize_methods(methods) -> MethodSpec:
    """Accept ``{name: (ckpt, selection)}``, ``{name: ckpt}``, ``["NAME=CKPT[:S]", …]`` or
    ``[(name, ckpt, selection[, matched_to]), …]``; check selections and that checkpoints
    exist.

    ``matched_to`` (``{"method": NAME, "usage": %}``) marks a baseline trained at another
    method's usage, so that it joins that method's row group in Table 3.

    Returns:
        ``{name: (checkpoint, selection, matched_to or None)}`` in the given order.

    Raises:
        EvaluationError: a malformed entry, a name given twice, an unknown selection, a
            missing checkpoint, or no methods at all.
    """
    out: MethodSpec = {}
    items: Iterable
    if isinstance(methods, Mapping):
        items = [
            (name, *(value if isinstance(value, (tuple, list)) else (value, None)))
            for name, value in methods.items()
        ]
    else:
        items = [parse_method(m) if isinstance(m, str) else tuple(m) for m in methods]
    for item in items:
        if len(item) not in (3, 4):
            raise EvaluationError(f"method {item!r}: expected (name, checkpoint, selection)")
        name, checkpoint, selection = item[:3]
        matched_to = item[3] if len(item) == 4 else None
        if name in out:
            raise EvaluationError(f"method {name!r} is given twice")
        from vsvio.model.selection import parse_selection

        try:
            checkpoint = resolve_checkpoint(checkpoint, exports=True)  # engine: checked later
            if selection is None:
                selection = checkpoint_selection(checkpoint)
            parse_selection(selection)
        except (ModelError, CheckpointError) as exc:
            raise EvaluationError(f"method {name!r}: {exc}") from None
        out[str(name)] = (checkpoint, str(selection), matched_to)
    if not out:
        raise EvaluationError("no methods to evaluate: give at least one --method")
    return out


def checkpoint_selection(checkpoint: Path) -> str:
    """The selection a checkpoint (or export folder) records, for a method given none;
    :data:`DEFAULT_SELECTION` where it cannot be read here: loading it later says why, in
    the words of the engine that would run it."""
    from vsvio.engine.source import source_meta
    from vsvio.errors import VSVIOError
    from vsvio.model.selection import own_selection

    try:
        return own_selection(source_meta(checkpoint))
    except VSVIOError:
        return DEFAULT_SELECTION


def method_label(name: str, selection: str) -> str:
    """``"fast (learned:0.5)"``, or just the name when it is the selection."""
    return name if name == selection else f"{name} ({selection})"


def method_slug(name: str) -> str:
    """A file-name-safe version of a method name."""
    return re.sub(r"[^A-Za-z0-9_.@-]+", "_", name).strip("_") or "method"
