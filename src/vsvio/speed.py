"""``vsvio bench``: the streaming step's speed, and how much of the FLOPs saving reaches fps.

One run streams synthetic frames through :class:`~vsvio.inference.StreamingVIO` under three
fixed decision patterns, vision on every frame (``full``), on an evenly spread share
``usage`` of frames (``adaptive``) and on none (``imu-only``), and in the same rounds times
the visual encoder alone and a square matmul of the run's dtype (the machine's rate).

Definitions (``enc`` and ``rest`` are both measured, neither is derived):

* ``*_ms``: ms per frame of a pattern, the median over rounds of each round's mean (a round
  is ``ROUND`` consecutive frames; patterns alternate round by round so that they share the
  machine's load); ``*_median_ms`` / ``*_p90_ms``: the per-frame latency.
* ``encoder_ms``: the median of timed encoder calls on the engine's own pair buffer,
  including the normalisation into it (work a skipped frame does not do).
* ``rest_ms``: the median per-frame time of ``imu-only`` frames: everything but the encoder.
* ``speedup = full_ms / adaptive_ms``; ``bound = (enc + rest) / (u·enc + rest)``, the
  speed-up if skipping saved exactly the encoder; ``efficiency = speedup / bound``.
* ``encoder_gflops_per_s``: the encoder's counted FLOPs (:mod:`vsvio.model.flops`) per
  second; ``matmul_gflops_per_s``: a square torch matmul (:mod:`vsvio.yardstick`) of the
  run's float dtype (fp32 for an int8 run); ``int8_matmul_gops_per_s`` (onnx engine
  only): onnxruntime's ``MatMulInteger``, the uint8 × int8 kernel under its quantised
  convolutions.

Frames are pushed at the model's size through :meth:`StreamingVIO.push` (an HxWx3 → 3xHxW
copy, no resampling); a camera-sized image adds its resize on top.
"""

from __future__ import annotations

import logging
import os
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from vsvio.conventions import IMU_WINDOW
from vsvio.errors import VSVIOError
from vsvio.model.selection import Selection
from vsvio.yardstick import int8_matmul_gops, matmul_gflops

logger = logging.getLogger(__name__)

#: Timed frames per round of one pattern.
ROUND = 50
DEVICES = ("cpu", "cuda")


class BenchError(VSVIOError):
    """Bad ``vsvio bench`` arguments."""


@dataclass(frozen=True)
class Pattern(Selection):
    """A fixed, repeating decision pattern (bench only): ``pattern[step % len]``.

    It counts as a policy strategy, so the engine runs the policy on every frame and then
    ignores its answer: the timed step costs what a deployed ``learned`` step costs.
    """

    pattern: tuple[int, ...]
    uses_policy: ClassVar[bool] = True

    @property
    def spec(self) -> str:
        return "pattern:" + "".join(str(d) for d in self.pattern)

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        value = float(self.pattern[step % len(self.pattern)])
        full = torch.full((batch,), value, device=device)
        return full, full.clone()


def spread_pattern(usage: float, length: int = ROUND) -> tuple[int, ...]:
    """``length`` decisions with ``round(usage·length)`` ones spread evenly.

    >>> spread_pattern(0.2, 10)
    (0, 0, 0, 0, 1, 0, 0, 0, 0, 1)
    """
    ones = round(usage * length)
    return tuple(int((k + 1) * ones // length - k * ones // length) for k in range(length))


def check_args(frames: int, usage: float, threads: int, device: str) -> None:
    """Raise :class:`BenchError` naming the first bad argument (``--engine`` and ``--dtype``
    are :func:`vsvio.engine.choice.choose_engine`'s)."""
    if frames < 1:
        raise BenchError(f"--frames {frames}: need at least 1 frame to time")
    if not 0.0 <= usage <= 1.0:
        raise BenchError(f"--usage {usage}: the share of frames using vision must be in [0, 1]")
    if threads < 1:
        raise BenchError(f"--threads {threads}: need at least 1 thread")
    if device not in DEVICES:
        raise BenchError(f"--device {device!r}: choose one of {', '.join(DEVICES)}")
    if device == "cuda" and not torch.cuda.is_available():
        raise BenchError("--device cuda: this torch build sees no CUDA device")


def load_model(source: str, device: str, engine: str = "fast"):
    """A preset name (``paper``, ``tiny``: seeded random weights), a checkpoint path, a
    shipped model's name (``vsvio models``) or, for the onnx engine, an export folder."""
    from vsvio.engine.source import load_source, resolve_source
    from vsvio.errors import CheckpointError
    from vsvio.model import MODEL_PRESETS, build_model

    if source in MODEL_PRESETS:
        torch.manual_seed(0)
        return build_model(source, device=device).eval()
    try:
        path = resolve_source(source, engine)
    except CheckpointError as exc:
        raise BenchError(f"--preset {source!r}: neither a preset ({', '.join(MODEL_PRESETS)}) "
                         f"nor a checkpoint: {exc}") from None  # fmt: skip
    model, _ = load_source(path, engine, device=device)
    return model


def _loadavg() -> str | None:
    """The 1, 5 and 15 minute load averages (Linux), to judge how shared the run was."""
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return None


def _stats(times: list[float]) -> dict[str, float]:
    ms = 1e3 * np.asarray(times)
    return {"median": float(np.median(ms)), "p90": float(np.percentile(ms, 90))}


class _Timings:
    """Streams the patterns round by round through one engine and keeps every timing."""

    def __init__(self, vio, engine, patterns: dict[str, Pattern], size, seed: int) -> None:
        self.vio, self.engine, self.patterns = vio, engine, patterns
        rng = np.random.default_rng(seed)
        self.pool = rng.integers(0, 256, (16, *size, 3), dtype=np.uint8)  # fresh-looking frames
        self.imu = rng.normal(size=(16, IMU_WINDOW, 6)).astype(np.float32)
        self.imu[:, :, 2] += 9.81
        self.frame_times: dict[str, list[float]] = {name: [] for name in patterns}
        self.round_ms: dict[str, list[float]] = {name: [] for name in patterns}
        self.used = dict.fromkeys(patterns, 0)
        self.encoder_times: list[float] = []

    def stream(self, name: str, count: int, timed: bool = True) -> None:
        """``count`` timed frames of one pattern from a fresh state."""
        vio, pool, imu = self.vio, self.pool, self.imu
        vio.selection = self.patterns[name]
        vio.reset()
        vio.push(pool[0], None)
        vio.push(pool[1], imu[0])  # step 0 always uses vision: not timed
        total = 0.0
        for k in range(count):
            tick = time.perf_counter()
            result = vio.push(pool[(k + 2) % len(pool)], imu[(k + 1) % len(imu)])
            self.engine.synchronize()
            elapsed = time.perf_counter() - tick
            if timed:
                self.frame_times[name].append(elapsed)
                self.used[name] += int(result.used_visual)
                total += elapsed
        if timed:
            self.round_ms[name].append(1e3 * total / count)

    def encoder(self, count: int) -> None:
        """``count`` timed encoder calls on the last pair, as a step makes them."""
        for _ in range(count):
            tick = time.perf_counter()
            self.engine.encoder_only()
            self.engine.synchronize()
            self.encoder_times.append(time.perf_counter() - tick)


def run_bench(
    preset: str = "paper",
    frames: int = 300,
    usage: float = 0.2,
    device: str = "cpu",
    dtype: str = "auto",
    engine: str = "fast",
    threads: int | None = None,
    calibration: str | None = None,
    seed: int = 0,
) -> dict:
    """Measure one configuration; the keys of ``vsvio bench --json``.

    Args:
        preset: ``paper``, ``tiny`` or a checkpoint path.
        frames: timed frames per pattern (rounds of :data:`ROUND`).
        usage: share of frames with vision in the adaptive pattern, in [0, 1].
        device: ``cpu`` or ``cuda``.
        dtype, engine, calibration: as ``--dtype``, ``--engine`` and ``--calibration``
            (:func:`vsvio.engine.choice.choose_engine`).
        threads: torch / onnxruntime intra-op threads (``None``: as set).
        seed: seed of the synthetic frames.

    Raises:
        BenchError: a bad argument; ModelError: an engine and dtype that do not go together.
    """
    from vsvio.engine.choice import choose_engine
    from vsvio.inference import StreamingVIO
    from vsvio.model.flops import part_flops

    threads = torch.get_num_threads() if threads is None else threads
    check_args(frames, usage, threads, device)
    choice = choose_engine(engine, dtype, device, calibration)  # the CLI says why
    dtype = choice.dtype
    torch.set_num_threads(threads)
    load_before = _loadavg()
    model = load_model(preset, device, choice.engine)
    engine = choice.build(model, device=device, threads=threads)
    vio = StreamingVIO(model, selection="full", device=device, engine=engine)
    per_round = min(ROUND, frames)
    patterns = {
        "full": Pattern((1,)),
        "adaptive": Pattern(spread_pattern(usage, per_round)),  # one period a round
        "imu_only": Pattern((0,)),
    }
    t = _Timings(vio, engine, patterns, tuple(model.config.image_size), seed)
    mm_dtype = torch.bfloat16 if dtype == "bf16" else torch.float32
    matmul, int8_matmul = [], []
    with torch.inference_mode():
        for name in patterns:  # warm-up: oneDNN primitives, caches, the allocator
            t.stream(name, min(10, per_round), timed=False)
        order = list(patterns)
        for r in range(-(-frames // per_round)):
            count = min(per_round, frames - r * per_round)
            for name in order[r % 3 :] + order[: r % 3]:  # rotate who goes first
                t.stream(name, count)
            t.encoder(max(1, count // 5))
            matmul.append(matmul_gflops(mm_dtype, device, repeats=1))
            if choice.engine == "onnx":  # onnxruntime is there: its int8 rate beside
                int8_matmul.append(int8_matmul_gops(threads, repeats=1))

    ms = {name: float(np.median(values)) for name, values in t.round_ms.items()}
    enc = 1e3 * statistics.median(t.encoder_times)
    rest = _stats(t.frame_times["imu_only"])["median"]
    u = t.used["adaptive"] / len(t.frame_times["adaptive"])
    bound = (enc + rest) / (u * enc + rest)
    speedup = ms["full"] / ms["adaptive"]
    encoder_flops = part_flops(model.config)["visual_encoder"]
    result = {
        "preset": model.preset if preset in ("paper", "tiny") else str(preset),
        "device": device,
        "dtype": dtype,
        "dtype_why": choice.why,
        "engine": choice.engine,
        "threads": threads,
        "frames": frames,
        "usage": u,
        "full_ms": ms["full"],
        "adaptive_ms": ms["adaptive"],
        "imu_only_ms": ms["imu_only"],
        "encoder_ms": enc,
        "rest_ms": rest,
        "speedup": speedup,
        "bound": bound,
        "efficiency": speedup / bound,
        "encoder_gflops_per_s": encoder_flops / enc / 1e6,
        "matmul_gflops_per_s": float(np.median(matmul)),
        "int8_matmul_gops_per_s": float(np.median(int8_matmul)) if int8_matmul else None,
    }
    if engine.name == "onnx" and engine.int8 is not None:
        result["int8"] = {k: engine.int8[k] for k in ("format", "quantised_ops", "fp32_ops")}
        result["int8"]["calibration"] = {
            k: v for k, v in engine.int8["calibration"].items() if k != "gaps"
        }
    for name in patterns:
        stats = _stats(t.frame_times[name])
        result[f"{name}_fps"] = 1e3 / ms[name]
        result[f"{name}_median_ms"] = stats["median"]
        result[f"{name}_p90_ms"] = stats["p90"]
    result["image_size"] = list(model.config.image_size)
    result["machine"] = _machine(device)
    result["loadavg"] = [load_before, _loadavg()]
    return result


def _machine(device: str) -> str:
    if device == "cuda":
        return torch.cuda.get_device_name()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} CPUs)"
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()
