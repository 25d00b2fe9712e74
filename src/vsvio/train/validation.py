"""Validation during training through :func:`vsvio.evaluate.run_sequence`.

It is the same streaming pipeline as ``vsvio evaluate``, so a validation t_rel is the number
the evaluation would report for that checkpoint.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from vsvio.train.distributed import DistInfo
from vsvio.train.stages import EpochPlan

logger = logging.getLogger(__name__)


def _mean(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def validate_model(
    model: Any, sequences: list, cfg: DictConfig, epoch: EpochPlan, info: DistInfo
) -> dict[str, Any]:
    """Stream every validation sequence; return the means as ``val_*`` summary keys.

    Args:
        model: the unwrapped :class:`~vsvio.model.VIO`.
        sequences: validation :class:`~vsvio.data.sequence.Sequence` objects with GT.
        cfg: the run config (``train.val_selection``, ``train.val_seed``).
        epoch: the epoch's plan (its stage's selection is the default).
        info: this process (its device).

    Returns:
        ``val_t_rel`` (%), ``val_r_rel`` (deg/100m), ``val_t_rmse`` (m), ``val_usage`` (%)
        and ``val_per_sequence``; t_rel/r_rel are ``None`` when no 100 m segment fits.
    """
    from vsvio.evaluate import run_sequence

    selection = cfg.train.val_selection or epoch.stage.selection
    model.eval()  # streaming is inference; every epoch puts the model back in training mode
    per_sequence = {}
    # the stream must not consume the training RNG (it is re-seeded per epoch anyway)
    with torch.random.fork_rng(devices=[]), torch.no_grad():
        for seq in sequences:
            run = run_sequence(
                model, seq, selection, seed=int(cfg.train.val_seed), device=str(info.device)
            )
            metrics = run.metrics or {}
            per_sequence[seq.name] = {
                "t_rel": metrics.get("t_rel"),
                "r_rel": metrics.get("r_rel"),
                "t_rmse": metrics.get("t_rmse"),
                "usage": run.usage,
            }
    rows = list(per_sequence.values())
    return {
        "val_selection": selection,
        "val_t_rel": _mean([r["t_rel"] for r in rows]),
        "val_r_rel": _mean([r["r_rel"] for r in rows]),
        "val_t_rmse": _mean([r["t_rmse"] for r in rows]),
        "val_usage": _mean([r["usage"] for r in rows]),
        "val_per_sequence": per_sequence,
    }
