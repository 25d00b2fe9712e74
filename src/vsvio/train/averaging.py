"""An exponential moving average of the weights (opt-in: ``train.ema_decay``).

Why: a model trained at a constant learning rate moves from one epoch to the next by more
than the epochs improve it. On the simulator's 40-world curve the unseen drives' t_rel
jumped between 4.9 and 26 % from epoch to epoch; the plain mean of the checkpoints of
epochs 9, 12 and 15 scored 5.38 % against their own 8.51 / 10.05 / 10.35 %
(docs/generalization.md, E22). The average is what validation scores and what every
checkpoint publishes as its ``state_dict``; the raw weights, which the optimiser's moments
belong to, travel beside it (``training_state_dict``) so that ``--resume`` continues the
same trajectory.

The average is :class:`torch.optim.swa_utils.AveragedModel` over parameters and buffers
(BatchNorm's running statistics are averaged too, so the averaged model needs no extra pass
over the data). Its decay after ``n`` updates is ``min(decay, n / (n + 1))``: the plain mean
of every step so far until there are ``1 / (1 - decay)`` of them, an EMA over about that
many from then on. The starting weights thus weigh ``1 / n``, instead of dominating the
average for ``1 / (1 - decay)`` steps as a bare EMA's would. Before epoch
``train.ema_start`` the average is a copy of the weights: a mean over the first epochs'
large moves scored worse than either end (E22: the 160-world curve's average at epochs 1–2,
and the mean of E18's checkpoints 3–15).
"""

from __future__ import annotations

from typing import Any

import torch
from torch.optim.swa_utils import AveragedModel

from vsvio.errors import TrainingError


def warmed_decay(decay: float, updates: int) -> float:
    """The decay of the update after ``updates`` others: the running mean's ``n / (n + 1)``
    until that reaches ``decay``."""
    return min(decay, updates / (updates + 1.0))


def _ema_step(decay: float):
    """The ``multi_avg_fn`` of :class:`AveragedModel`: one EMA step on a tensor group."""

    @torch.no_grad()
    def step(averaged: list[torch.Tensor], current: list[torch.Tensor], updates: Any) -> None:
        weight = 1.0 - warmed_decay(decay, int(updates))
        if averaged[0].is_floating_point():
            torch._foreach_lerp_(averaged, current, weight)
        else:  # integer buffers (BatchNorm's num_batches_tracked) follow the model
            for a, c in zip(averaged, current, strict=True):
                a.copy_(c)

    return step


class WeightAverage:
    """The averaged copy of a model, updated after every optimiser step.

    Args:
        model: the model being trained (unwrapped); copied once here.
        decay: the EMA decay per optimiser step, in (0, 1); about ``1 / (1 - decay)``
            recent steps carry the average.
    """

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        if not 0.0 < decay < 1.0:
            raise TrainingError(f"train.ema_decay must be in (0, 1), got {decay}")
        self.decay = float(decay)
        self._averaged = AveragedModel(model, multi_avg_fn=_ema_step(self.decay), use_buffers=True)
        self.module.eval()  # never trained; validation and checkpoints read it

    @property
    def module(self) -> Any:
        """The averaged model (a copy of the trained model's class)."""
        return self._averaged.module

    @property
    def updates(self) -> int:
        """Optimiser steps averaged so far."""
        return int(self._averaged.n_averaged)

    def update(self, model: torch.nn.Module, restart: bool = False) -> None:
        """Fold ``model``'s current weights and buffers into the average, or, with
        ``restart``, make the average a copy of them (the next update averages from there)."""
        if restart:
            self._averaged.n_averaged.zero_()
        self._averaged.update_parameters(model)

    def load(self, state_dict: dict[str, torch.Tensor], updates: int) -> None:
        """Restore an average saved by a checkpoint (its weights and its update count)."""
        self.module.load_state_dict(state_dict)
        self._averaged.n_averaged.fill_(int(updates))
