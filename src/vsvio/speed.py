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
  second; ``matmul_gflops_per_s``: a ``MATMUL_N``² matmul of the run's dtype.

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

logger = logging.getLogger(__name__)

#: Timed frames per round of one pattern.
ROUND = 50
#: Side of the square matmul that measures the machine's rate.
MATMUL_N = 2048
BACKENDS = ("torch", "onnx")
DEVICES = ("cpu", "cuda")
DTYPES = ("auto", "fp32", "bf16")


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


def check_args(frames: int, usage: float, threads: int, device: str, dtype: str,
               backend: str) -> None:  # fmt: skip
    """Raise :class:`BenchError` naming the first bad argument."""
    if frames < 1:
        raise BenchError(f"--frames {frames}: need at least 1 frame to time")
    if not 0.0 <= usage <= 1.0:
        raise BenchError(f"--usage {usage}: the share of frames using vision must be in [0, 1]")
    if threads < 1:
        raise BenchError(f"--threads {threads}: need at least 1 thread")
    if device not in DEVICES:
        raise BenchError(f"--device {device!r}: choose one of {', '.join(DEVICES)}")
    if dtype not in DTYPES:
        raise BenchError(f"--dtype {dtype!r}: choose one of {', '.join(DTYPES)}")
    if backend not in BACKENDS:
        raise BenchError(f"--backend {backend!r}: choose one of {', '.join(BACKENDS)}")
    if device == "cuda" and not torch.cuda.is_available():
        raise BenchError("--device cuda: this torch build sees no CUDA device")


def bf16_supported(device: str) -> bool:
    """Whether bf16 runs natively here (:func:`vsvio.engine.cpu.native_bf16`)."""
    from vsvio.engine.cpu import native_bf16

    return native_bf16(device)[0]


def resolve_dtype(dtype: str, device: str, backend: str, reference: bool) -> tuple[str, str]:
    """``(dtype, why)``: ``auto`` made concrete, and a phrase for the console.

    Raises:
        BenchError: ``bf16`` asked for where it would be emulated (slower than fp32, and a
            bf16 yardstick would take minutes).
    """
    from vsvio.engine.cpu import native_bf16

    native, reason = native_bf16(device)
    if dtype == "auto":
        if backend != "torch" or reference:
            return "fp32", f"auto: the {'reference' if reference else backend} step is fp32"
        return ("bf16" if native else "fp32"), f"auto: {reason}"
    if dtype == "bf16" and not native and backend == "torch" and not reference:
        raise BenchError(
            f"--dtype bf16: {reason}; it would be slower than fp32 here: use --dtype fp32 or auto"
        )
    return dtype, "as asked"


def load_model(source: str, device: str):
    """A preset name (``paper``, ``tiny``: seeded random weights), a checkpoint path or a
    shipped model's name (``vsvio models``)."""
    from vsvio.errors import CheckpointError
    from vsvio.model import MODEL_PRESETS, build_model, load_checkpoint
    from vsvio.model.zoo import resolve_checkpoint

    if source in MODEL_PRESETS:
        torch.manual_seed(0)
        return build_model(source, device=device).eval()
    try:
        path = resolve_checkpoint(source)
    except CheckpointError as exc:
        raise BenchError(f"--preset {source!r}: neither a preset ({', '.join(MODEL_PRESETS)}) "
                         f"nor a checkpoint: {exc}") from None  # fmt: skip
    model, _ = load_checkpoint(path, device=device)
    return model.eval()


def matmul_gflops(
    dtype: torch.dtype, device: str, repeats: int = 3, budget_s: float = 0.5
) -> float:
    """Median GFLOP/s of ``repeats`` square matmuls (one warm-up call first).

    The side starts at 256 and doubles up to :data:`MATMUL_N` while a call stays well
    within ``budget_s``, so that the yardstick never takes more than about a second, even
    where a dtype is emulated (a 2048² bf16 matmul took 63 s on an AVX2-only CPU).
    """
    gen = torch.Generator(device).manual_seed(0)

    def timed(n: int, count: int) -> float:
        a = torch.randn(n, n, generator=gen, device=device).to(dtype)
        b = torch.randn(n, n, generator=gen, device=device).to(dtype)
        times = []
        for _ in range(count):
            _sync(device)
            tick = time.perf_counter()
            torch.mm(a, b)
            _sync(device)
            times.append(time.perf_counter() - tick)
        return statistics.median(times)

    n = 256
    seconds = timed(n, 2)
    while n < MATMUL_N and seconds * 8 * (repeats + 1) < budget_s:  # 8: twice the side
        n *= 2
        seconds = timed(n, 1)
    seconds = timed(n, repeats)
    return 2.0 * n**3 / seconds / 1e9


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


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
    backend: str = "torch",
    threads: int | None = None,
    reference: bool = False,
    seed: int = 0,
) -> dict:
    """Measure one configuration; the keys of ``vsvio bench --json``.

    Args:
        preset: ``paper``, ``tiny`` or a checkpoint path.
        frames: timed frames per pattern (rounds of :data:`ROUND`).
        usage: share of frames with vision in the adaptive pattern, in [0, 1].
        device: ``cpu`` or ``cuda``.
        dtype: ``fp32``, ``bf16`` or ``auto`` (bf16 where native, else fp32).
        backend: ``torch`` (the fast engine) or ``onnx`` (onnxruntime, fp32).
        threads: torch / onnxruntime intra-op threads (``None``: as set).
        reference: time the reference engine (``VIO.step``) instead of the fast one.
        seed: seed of the synthetic frames.

    Raises:
        BenchError: a bad argument.
    """
    from vsvio.engine import build_engine
    from vsvio.inference import StreamingVIO
    from vsvio.model.flops import part_flops

    threads = torch.get_num_threads() if threads is None else threads
    check_args(frames, usage, threads, device, dtype, backend)
    dtype, _ = resolve_dtype(dtype, device, backend, reference)  # the CLI says why
    if reference and (backend != "torch" or dtype != "fp32"):
        raise BenchError("--reference times VIO.step itself: torch backend, fp32 only")
    torch.set_num_threads(threads)
    load_before = _loadavg()
    model = load_model(preset, device)
    engine_name = "reference" if reference else ("fast" if backend == "torch" else "onnx")
    engine = build_engine(model, engine_name, dtype=dtype, device=device, threads=threads)
    vio = StreamingVIO(model, selection="full", device=device, engine=engine)
    per_round = min(ROUND, frames)
    patterns = {
        "full": Pattern((1,)),
        "adaptive": Pattern(spread_pattern(usage, per_round)),  # one period a round
        "imu_only": Pattern((0,)),
    }
    t = _Timings(vio, engine, patterns, tuple(model.config.image_size), seed)
    mm_dtype = torch.bfloat16 if dtype == "bf16" else torch.float32
    matmul = []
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
        "backend": backend,
        "engine": engine_name,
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
