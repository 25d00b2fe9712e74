"""Process-level pieces of a run: mixed precision, signals, the optimiser and its groups."""

from __future__ import annotations

import contextlib
import logging
import signal
from collections.abc import Iterator
from typing import Any

import torch
from omegaconf import DictConfig

from vsvio.errors import TrainingError

logger = logging.getLogger(__name__)


def amp_dtype(mode: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of ``train.amp`` on ``device`` (``None``: full precision).

    ``auto`` is bf16 on a CUDA device that supports it (fp16 otherwise) and bf16 on a CPU
    with native bf16 instructions (AVX512-BF16 or AMX), full precision on other CPUs where
    emulated bf16 would be slower than float32.
    """
    mode = getattr(mode, "value", mode)
    if mode == "off":
        return None
    if mode == "bf16":
        return torch.bfloat16
    if mode == "fp16":
        if device.type != "cuda":
            raise TrainingError("train.amp=fp16 needs a CUDA device; use bf16 on CPU")
        return torch.float16
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
    # torch exposes the CPU feature probes only as private helpers; absent means "no".
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    native = any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)
    return torch.bfloat16 if native else None


class StopFlag:
    """Set by SIGINT/SIGTERM; the loop stops after the current step and checkpoints."""

    def __init__(self) -> None:
        self.raised: int | None = None

    def __bool__(self) -> bool:
        return self.raised is not None

    @contextlib.contextmanager
    def installed(self) -> Iterator[StopFlag]:
        """Catch SIGINT and SIGTERM while the block runs (main thread only)."""

        def handler(signum: int, _frame: Any) -> None:
            if self.raised is not None and signum == signal.SIGINT:
                raise KeyboardInterrupt  # a second Ctrl-C: stop now, last.pt is older
            self.raised = signum
            logger.warning("%s: stopping after this step", signal.Signals(signum).name)

        previous = {}
        try:
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread (e.g. a notebook worker): no handlers
            logger.debug("signal handlers not installed outside the main thread")
        try:
            yield self
        finally:
            for sig, old in previous.items():
                signal.signal(sig, old)


def set_policy_trainable(model: Any, trainable: bool) -> None:
    """Freeze or unfreeze the policy's parameters (frozen ones get no Adam update)."""
    for param in model.policy.parameters():
        param.requires_grad_(trainable)


def build_optimizer(model: Any, cfg: DictConfig) -> torch.optim.Adam:
    """Adam with two parameter groups: the policy (lr × ``policy_lr_scale``) and the rest."""
    oc = cfg.train.optimizer
    policy = list(model.policy.parameters())
    policy_ids = {id(p) for p in policy}
    rest = [p for p in model.parameters() if id(p) not in policy_ids]
    lr = float(cfg.train.stages[0].lr)
    groups = [
        {"params": rest, "lr_scale": 1.0},
        {"params": policy, "lr_scale": float(oc.policy_lr_scale)},
    ]
    return torch.optim.Adam(
        groups,
        lr=lr,
        betas=tuple(float(b) for b in oc.betas),
        eps=float(oc.eps),
        weight_decay=float(oc.weight_decay),
    )


def set_lr(optimizer: torch.optim.Optimizer, lr: float) -> None:
    """The stage's constant learning rate on every parameter group (times its scale)."""
    for group in optimizer.param_groups:
        group["lr"] = lr * float(group.get("lr_scale", 1.0))
