"""RNG states and the trainer's position, as plain data a ``weights_only`` load accepts.

Every epoch starts from RNG states derived from ``(seed, epoch, rank)``, so an epoch-end
checkpoint resumes exactly on any machine without carrying states along. A checkpoint
written mid-epoch (SIGINT/SIGTERM) also carries every rank's states at that step.
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

# Large odd multipliers keep the (seed, epoch, rank) streams apart.
_EPOCH_MIX = 1_000_003
_RANK_MIX = 7_919


def epoch_seed(seed: int, epoch: int, rank: int = 0) -> int:
    """The seed of one rank's epoch (31 bits, valid for numpy, python and torch)."""
    return (seed * _EPOCH_MIX + epoch * _RANK_MIX + rank * 104_729 + 1) % (2**31 - 1)


def seed_everything(seed: int) -> None:
    """Seed python's, numpy's and torch's (CPU and CUDA) global generators."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def capture_rng() -> dict[str, Any]:
    """The global RNG states of this process as tensors, lists and ints."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    version, py_state, py_gauss = random.getstate()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "kind": str(kind),
            "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": {"version": int(version), "state": list(py_state), "gauss": py_gauss},
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng`."""
    torch.set_rng_state(state["torch"].cpu())
    np_state = state["numpy"]
    np.random.set_state(
        (
            np_state["kind"],
            np_state["keys"].numpy().astype(np.uint32),
            np_state["pos"],
            np_state["has_gauss"],
            np_state["cached"],
        )
    )
    py = state["python"]
    random.setstate((py["version"], tuple(py["state"]), py["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])


@dataclass
class TrainerState:
    """Where a run stands; stored under ``"trainer"`` in every training checkpoint.

    Attributes:
        epoch: global epoch to run next (the position inside it is ``step_in_epoch``).
        step_in_epoch: optimiser steps already taken in ``epoch`` (0 at an epoch end).
        global_step: optimiser steps taken in the whole run.
        stage: name of the stage ``epoch`` belongs to ("done" after the last epoch).
        world_size: processes that wrote this state.
        rng: every rank's RNG states at a mid-epoch stop (empty at an epoch end).
        meters: every rank's running loss sums at a mid-epoch stop, so that the resumed
            epoch's summary covers the whole epoch.
        best_metric: name of the validation metric ``best.pt`` was chosen by.
        best_value: its best (lowest) value so far, or ``None``.
        best_epoch: the epoch that reached it, or -1.
        history: one summary dict per finished epoch.
    """

    epoch: int = 0
    step_in_epoch: int = 0
    global_step: int = 0
    stage: str = ""
    world_size: int = 1
    rng: list[dict[str, Any]] = field(default_factory=list)
    meters: list[dict[str, Any]] = field(default_factory=list)
    best_metric: str = "t_rel"
    best_value: float | None = None
    best_epoch: int = -1
    history: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for the checkpoint."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainerState:
        """Inverse of :meth:`to_dict` (unknown keys from newer versions are ignored)."""
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in names})
