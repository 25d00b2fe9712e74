"""``vsvio bench --train``: training speed on the machine's own data pipeline.

The run builds exactly what ``vsvio train`` builds (:func:`~vsvio.train.data.build_loaders`
and :func:`~vsvio.train.trainer.build_context`: windows, frame cache, loader workers,
model, Adam, autocast), then times :func:`~vsvio.train.epoch.train_step` itself under the
warm-up stage's selection (``random:0.5``, policy frozen) and the joint stage's
(``learned``, policy trained, the encoder on every pair for the straight-through gradient).

Definitions, per stage (the first ``SKIPPED`` steps pay kernel set-up and are not timed):

* ``windows_per_s``: windows over the timed seconds (waiting for the batch included);
  ``windows_per_cpu_s`` over the CPU seconds this process used meanwhile (loader workers
  not included), which moves less with the machine's load than wall time (OpenMP threads
  that spin while waiting count as busy);
* ``parts``: the share of those seconds spent waiting for the loader (``data``), in the
  model's forward calls (``forward``, read by module hooks, burn-in included), in
  ``optimizer.step`` (``optimizer``, read by optimiser hooks) and the rest of the step
  (``backward``: the backward pass with the loss, ``zero_grad`` and gradient clipping,
  which are small beside it);
* ``gflops_per_window``: training FLOPs of one window, **3 × forward** (the backward pass
  computes two products per forward one), the forward counted per part by
  :mod:`vsvio.model.flops` at the visual usage the step actually drew; burn-in gaps count
  once (no gradient);
* ``gflops_per_s = gflops_per_window · windows_per_s``, against ``matmul_gflops_per_s``, a
  square matmul of the step's dtype (:func:`vsvio.speed.matmul_gflops`), the median of
  readings before, during (every :data:`MATMUL_EVERY` timed steps, outside the timing)
  and after the stage;
* ``share_of_matmul_cpu``: the same ratio in CPU seconds, ``gflops_per_cpu_s`` against
  ``matmul_gflops_per_cpu_s`` (:func:`matmul_cpu_gflops`), the figure that stays
  comparable on a busy machine.

Nothing here is a unit-tested timing: tests check the keys and the refusals.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from vsvio.errors import VSVIOError

#: Steps at the start of each stage that are run but not timed.
SKIPPED = 2
#: A matmul reading after every this many timed steps (and before and after the stage):
#: on a shared machine the rate moves with the load, and the median of readings spread
#: over the stage is the yardstick the steps saw.
MATMUL_EVERY = 10
#: The stages timed: (name, selection, policy trained).
STAGES = (("warmup", "random:0.5", False), ("joint", "learned", True))
PRESETS = ("tiny", "paper")
PARTS = ("data", "forward", "backward", "optimizer")


class TrainBenchError(VSVIOError):
    """Bad ``vsvio bench --train`` arguments."""


def check_train_args(preset: str, steps: int, batch: int | None, workers: int | None,
                     data: Path | None) -> None:  # fmt: skip
    """Raise :class:`TrainBenchError` naming the first bad argument."""
    if preset not in PRESETS:
        raise TrainBenchError(
            f"--train --preset {preset!r}: training speed is measured for a preset: "
            f"{', '.join(PRESETS)}"
        )
    if steps < 1:
        raise TrainBenchError(f"--steps {steps}: need at least 1 timed step per stage")
    if batch is not None and batch < 2:
        raise TrainBenchError(f"--batch {batch}: BatchNorm needs at least 2 windows a batch")
    if workers is not None and workers < 0:
        raise TrainBenchError(f"--workers {workers}: must be 0 (the main process) or more")
    if data is not None and not Path(data).is_dir():
        raise TrainBenchError(f"--data {data}: no such folder")


@dataclass
class _Clock:
    """Seconds spent in the hooked forward calls and optimiser steps, and the usage drawn."""

    forward: float = 0.0
    optimizer: float = 0.0
    decisions: list[torch.Tensor] = field(default_factory=list)
    gaps: list[int] = field(default_factory=list)  # gaps per forward call
    grad: list[bool] = field(default_factory=list)  # whether that call recorded a graph
    _tick: float = 0.0

    def start(self, *_: Any) -> None:
        self._tick = time.perf_counter()

    def forward_done(self, _module: Any, _args: Any, output: Any) -> None:
        self.forward += time.perf_counter() - self._tick
        self.decisions.append(output.decisions.detach().float().mean())
        self.gaps.append(int(output.decisions.shape[1]))
        self.grad.append(torch.is_grad_enabled())

    def step_done(self, *_: Any) -> None:
        self.optimizer += time.perf_counter() - self._tick


def _overrides(root: Path, work: Path, batch: int | None, workers: int | None,
               threads: int | None, amp: str, device: str) -> list[str]:  # fmt: skip
    out = [
        f"data.root={root}",
        "data.train_sequences=['00','01']",
        "data.val_sequences=[]",
        f"data.cache_dir={work / 'cache'}",
        f"train.device={device}",
    ]
    if amp != "off":  # ("off" reads as YAML's false; the presets train in fp32)
        out.append(f"train.amp={amp}")
    if batch is not None:
        out.append(f"train.batch_size={batch}")
    if workers is not None:
        out.append(f"data.workers={workers}")
    if threads is not None:
        out.append(f"train.threads={threads}")
    return out


def _simulated(root: Path, frames: int) -> Path:
    from vsvio.sim import simulate

    simulate(root, names=["00", "01"], frames=frames, seed=0)  # at the tiny preset's size
    return root


def forward_gflops(model_cfg: Any, usage: float, policy: bool) -> float:
    """GFLOPs of one gap's forward pass at visual ``usage`` (1.0 for the dense encoder)."""
    from vsvio.model.flops import flops_per_step

    parts = flops_per_step(model_cfg, used_visual=True, policy=policy)
    return (parts["total"] - (1.0 - usage) * parts["visual_encoder"]) / 1e9


def _time_stage(ctx: Any, name: str, selection: str, trained_policy: bool, steps: int,
                dtype: torch.dtype, device: str) -> dict[str, Any]:  # fmt: skip
    from vsvio.speed import matmul_gflops
    from vsvio.train.epoch import train_step
    from vsvio.train.runtime import set_lr

    stage = next(s for s in ctx.plan.stages if s.name == name)
    ctx.wrap_for_stage(trained_policy)
    set_lr(ctx.optimizer, float(stage.lr))
    ctx.model.train()
    clock = _Clock()
    hooks = [
        ctx.model.register_forward_pre_hook(clock.start),
        ctx.model.register_forward_hook(clock.forward_done),
        ctx.optimizer.register_step_pre_hook(clock.start),
        ctx.optimizer.register_step_post_hook(clock.step_done),
    ]
    matmul = [matmul_gflops(dtype, device)]
    matmul_cpu = [matmul_cpu_gflops(dtype)] if device == "cpu" else []
    seconds = cpu = data = 0.0
    windows = 0
    needed = SKIPPED + steps
    done = 0
    try:
        while done < needed:
            batches = iter(ctx.loader)
            while done < needed:
                tick, cpu_tick = time.perf_counter(), time.process_time()
                batch = next(batches, None)
                if batch is None:
                    break  # the epoch ran out: start another pass over the windows
                waited = time.perf_counter() - tick
                if done == SKIPPED:  # the timed steps start here
                    clock.forward = clock.optimizer = 0.0
                    clock.decisions.clear(), clock.gaps.clear(), clock.grad.clear()
                train_step(ctx, batch, selection, 5.0)
                _sync(device)
                if done >= SKIPPED:
                    seconds += time.perf_counter() - tick
                    cpu += time.process_time() - cpu_tick
                    data += waited
                    windows += int(batch["poses"].shape[0])
                    if (done - SKIPPED + 1) % MATMUL_EVERY == 0:  # outside the timed part
                        matmul.append(matmul_gflops(dtype, device))
                        matmul_cpu += [matmul_cpu_gflops(dtype)] if device == "cpu" else []
                done += 1
    finally:
        for hook in hooks:
            hook.remove()
    matmul.append(matmul_gflops(dtype, device))
    matmul_cpu += [matmul_cpu_gflops(dtype)] if device == "cpu" else []
    graph = clock.grad
    drawn = float(torch.stack([d for d, g in zip(clock.decisions, graph, strict=True) if g]).mean())
    trained_gaps = max(n for n, g in zip(clock.gaps, graph, strict=True) if g)
    # A learned selection with a graph runs the encoder on every pair (straight-through
    # gradient); otherwise only on the pairs drawn. Burn-in gaps run without a graph.
    dense = 1.0 if trained_policy else drawn
    cfg, burn = ctx.model.config, int(ctx.cfg.train.burn_in)
    gflops = 3.0 * trained_gaps * forward_gflops(cfg, dense, policy=trained_policy)
    gflops += burn * forward_gflops(cfg, drawn, policy=trained_policy)
    rate = windows / seconds
    backward = seconds - data - clock.forward - clock.optimizer
    matmul_rate = statistics.median(matmul)
    return {
        "selection": selection,
        "steps": steps,
        "windows": windows,
        "seconds": seconds,
        "windows_per_s": rate,
        "cpu_seconds": cpu,
        "windows_per_cpu_s": windows / cpu,
        "parts": {
            "data": data / seconds,
            "forward": clock.forward / seconds,
            "backward": backward / seconds,
            "optimizer": clock.optimizer / seconds,
        },
        "visual_usage": drawn,
        "gflops_per_window": gflops,
        "gflops_per_s": gflops * rate,
        "matmul_gflops_per_s": matmul_rate,
        "matmul_gflops_per_s_readings": matmul,
        "share_of_matmul": gflops * rate / matmul_rate,
        # the same ratio in CPU seconds (CPU only): what a busy machine leaves comparable
        "gflops_per_cpu_s": gflops * windows / cpu,
        "matmul_gflops_per_cpu_s": statistics.median(matmul_cpu) if matmul_cpu else None,
        "share_of_matmul_cpu": gflops * windows / cpu / statistics.median(matmul_cpu)
        if matmul_cpu
        else None,
    }


def matmul_cpu_gflops(dtype: torch.dtype, n: int = 1024, repeats: int = 5) -> float:
    """GFLOP per CPU-second of an ``n``² matmul (median of ``repeats``, one warm-up call).

    CPU time, not wall time: on a shared machine a process's CPU seconds move much less
    with the load than its wall seconds, so this and ``windows_per_cpu_s`` make a yardstick
    pair that survives a busy machine (on an idle one both pairs agree).
    """
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(n, n, generator=gen).to(dtype)
    b = torch.randn(n, n, generator=gen).to(dtype)
    torch.mm(a, b)
    times = []
    for _ in range(repeats):
        tick = time.process_time()
        torch.mm(a, b)
        times.append(time.process_time() - tick)
    return 2.0 * n**3 / max(statistics.median(times), 1e-9) / 1e9


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def run_train_bench(
    preset: str = "tiny",
    steps: int = 20,
    data: Path | None = None,
    batch: int | None = None,
    workers: int | None = None,
    threads: int | None = None,
    device: str = "cpu",
    dtype: str = "fp32",
    frames: int = 120,
    overrides: list[str] | None = None,
) -> dict[str, Any]:
    """Time ``steps`` training steps of each stage; the JSON-ready result.

    Args:
        preset: a run preset (``tiny`` or ``paper``): its model, batch size and loss.
        steps: timed steps per stage, after :data:`SKIPPED` untimed ones.
        data: a KITTI-layout root with sequences 00 and 01; simulated (``frames`` frames
            each, at the tiny preset's size) when ``None``.
        batch, workers, threads: ``train.batch_size``, ``data.workers``, ``train.threads``
            (``None``: the preset's).
        device: ``cpu`` or ``cuda``.
        dtype: ``fp32`` or ``bf16`` (autocast; ``train.amp``).
        overrides: further ``key=value`` config overrides (levers under test).

    Returns:
        ``{"preset", "batch_size", "workers", "threads", "dtype", "device", "machine",
        "loadavg", "stages": {"warmup": {...}, "joint": {...}}}``, the stage keys as in the
        module docstring.
    """
    from vsvio.config import load_config
    from vsvio.speed import _loadavg, _machine
    from vsvio.train.data import build_loaders
    from vsvio.train.loop import run_process
    from vsvio.train.trainer import build_context

    check_train_args(preset, steps, batch, workers, data)
    amp = {"fp32": "off", "bf16": "bf16"}[dtype]
    before = _loadavg()
    with tempfile.TemporaryDirectory(prefix="vsvio-train-bench-") as tmp:
        work = Path(tmp)
        root = Path(data) if data is not None else _simulated(work / "sim", frames)
        cfg = load_config(
            preset,
            _overrides(root, work, batch, workers, threads, amp, device) + list(overrides or []),
        )
        with run_process(cfg) as info:
            ctx = build_context(cfg, info, False, build_loaders(cfg, info))
            torch_dtype = torch.float32 if ctx.amp is None else ctx.amp
            stages = {
                name: _time_stage(ctx, name, selection, trained, steps, torch_dtype, device)
                for name, selection, trained in STAGES
            }
            used_threads = torch.get_num_threads()
    return {
        "preset": preset,
        "image_size": list(cfg.model.image_size),
        "batch_size": int(cfg.train.batch_size),
        "workers": int(cfg.data.workers),
        "threads": used_threads,
        "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "dtype": dtype,
        "device": device,
        "overrides": list(overrides or []),
        "machine": _machine(device),
        "loadavg": [before, _loadavg()],
        "stages": stages,
    }
