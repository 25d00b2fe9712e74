"""Whether this machine runs bf16 natively, and why (for ``--dtype auto`` and its warning).

A CPU computes bf16 matmuls natively with AMX (``amx_bf16``) or AVX512-BF16
(``avx512_bf16``). Without either, oneDNN emulates bf16 through fp32 and it is slower than
fp32 itself (measured on an AVX2-only AMD EPYC: a 2048² bf16 matmul 63 s against 0.25 s in
fp32; ``vsvio run --dtype bf16`` 4.23 against 2.48 ms a frame).
"""

from __future__ import annotations

from pathlib import Path

import torch

NATIVE_FLAGS = {"amx_bf16": "AMX-BF16", "avx512_bf16": "AVX512-BF16"}


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> set[str] | None:
    """The ``flags`` of the first processor in ``/proc/cpuinfo``; ``None`` where unreadable."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return None


def native_bf16(device: str = "cpu", flags: set[str] | None = None) -> tuple[bool, str]:
    """``(native, reason)``: whether bf16 runs natively on ``device``, in a short phrase.

    Args:
        flags: CPU flags to judge (default: :func:`cpu_flags`; torch's CPU probes where
            ``/proc/cpuinfo`` cannot be read).
    """
    if device.startswith("cuda"):
        ok = torch.cuda.is_available() and torch.cuda.is_bf16_supported()
        return ok, "the GPU has bf16" if ok else "the GPU has no bf16"
    flags = cpu_flags() if flags is None else flags
    if flags is None:  # not Linux: torch's private probes, absent meaning "no"
        probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
        found = [n for n in probes if bool(getattr(torch.cpu, n, lambda: False)())]
        if found:
            return True, f"torch reports {found[0][4:-10]}"
        return False, f"torch reports {torch.backends.cpu.get_cpu_capability()} only"
    have = [name for flag, name in NATIVE_FLAGS.items() if flag in flags]
    if have:
        return True, f"this CPU has {' and '.join(have)}"
    return False, "this CPU has neither AMX-BF16 nor AVX512-BF16 (bf16 would be emulated)"
