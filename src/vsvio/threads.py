"""How many CPU threads a streaming run should use when the user does not say.

A tiny model's operations are too small to split across cores: with two threads every
one waits for the second core, and on a machine busy with other work that core is often
taken (measured on this project's 2-core machine, the bench/kitti_sim checkpoints on three
KITTI drives: 31 ms a frame with torch's two threads, 7 ms with one). A large model's
convolutions do split, so it gets the cores that the machine's load leaves free.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

#: Below this many parameters (≈ 20 MB of fp32 weights) a model streams on one thread.
SMALL_MODEL_PARAMETERS = 5_000_000


def machine_cpus() -> int:
    """The cores this process may run on (its affinity, not the machine's total)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def auto_threads(parameters: int, cpus: int, load: float) -> tuple[int, str]:
    """The thread count for a model of ``parameters`` on ``cpus`` cores at ``load``.

    Args:
        parameters: the model's parameter count (an estimate is enough).
        cpus: cores available to the process.
        load: the machine's 1-minute load average (runnable processes).

    Returns:
        ``(threads, reason)``, the reason a short phrase for the console.
    """
    size = f"{parameters / 1e6:.1f} M parameters"
    if parameters < SMALL_MODEL_PARAMETERS:
        return 1, f"a small model ({size}): its operations do not split across cores"
    free = max(1, min(cpus, cpus - int(load)))
    return free, f"{size}, {cpus} core(s), load {load:.1f}: the cores left free"


def estimated_parameters(checkpoints: Iterable[str | os.PathLike]) -> int:
    """The largest parameter count among checkpoint files (or ONNX export folders), read
    from their size (4 bytes a fp32 weight): no file is loaded to decide."""
    largest = 0
    for item in checkpoints:
        path = Path(item)
        files = list(path.glob("*.onnx")) if path.is_dir() else [path]
        size = sum(f.stat().st_size for f in files if f.is_file())
        largest = max(largest, size // 4)
    return largest
