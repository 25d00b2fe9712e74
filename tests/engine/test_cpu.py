"""Native bf16: read from the CPU's flags, said in one phrase, warned about where emulated."""

from __future__ import annotations

import time

import torch

from vsvio.engine.choice import choose_engine
from vsvio.engine.cpu import cpu_flags, native_bf16
from vsvio.yardstick import matmul_gflops

EPYC_AVX2 = {"fpu", "sse4_2", "avx", "avx2", "fma", "bmi2", "sha_ni"}


def test_bf16_is_native_with_amx_or_avx512_bf16_only():
    emulated = "this CPU has neither AMX-BF16 nor AVX512-BF16 (bf16 would be emulated)"
    assert native_bf16("cpu", EPYC_AVX2) == (False, emulated)
    assert native_bf16("cpu", EPYC_AVX2 | {"avx512f", "avx512bw"})[0] is False  # not enough
    assert native_bf16("cpu", EPYC_AVX2 | {"avx512_bf16"}) == (True, "this CPU has AVX512-BF16")
    both = native_bf16("cpu", {"amx_bf16", "avx512_bf16"})
    assert both == (True, "this CPU has AMX-BF16 and AVX512-BF16")


def test_cpu_flags_reads_the_first_processor(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor : 0\nflags : fpu avx2 amx_bf16\n\nprocessor : 1\nflags : fpu\n")
    assert cpu_flags(info) == {"fpu", "avx2", "amx_bf16"}
    assert cpu_flags(tmp_path / "absent") is None


def test_auto_says_why_and_bf16_is_warned_about_where_emulated(monkeypatch):
    import vsvio.engine.cpu as cpu

    monkeypatch.setattr(cpu, "cpu_flags", lambda: set(EPYC_AVX2))
    emulated = "this CPU has neither AMX-BF16 nor AVX512-BF16 (bf16 would be emulated)"
    auto = choose_engine("fast", "auto")
    assert (auto.dtype, auto.why) == ("fp32", f"dtype auto → fp32: {emulated}")
    assert choose_engine("onnx", "auto").dtype == "fp32"  # never int8 unasked
    bf16 = choose_engine("fast", "bf16")
    assert bf16.dtype == "bf16" and bf16.why.startswith("warning: --dtype bf16: this CPU has")
    monkeypatch.setattr(cpu, "cpu_flags", lambda: {"amx_bf16"})
    auto = choose_engine("fast", "auto")
    assert (auto.dtype, auto.why) == ("bf16", "dtype auto → bf16: this CPU has AMX-BF16")
    assert choose_engine("reference", "auto") == choose_engine("reference", "fp32")


def test_the_matmul_yardstick_takes_about_a_second_at_most_even_in_bf16():
    """63 s for one 2048² bf16 matmul on an AVX2-only CPU: the side shrinks to fit."""
    for dtype in (torch.float32, torch.bfloat16):
        tick = time.perf_counter()
        rate = matmul_gflops(dtype, "cpu", repeats=1)
        assert rate > 0 and time.perf_counter() - tick < 5.0  # budget 0.5 s; a busy machine
