"""The streaming step's parts, variant against variant, for bench/NOTES.md.

Every variant of a part is timed in the same rounds (round-robin, a few calls each), so
they share the machine's load; the table gives the median ms, the ratio to the first
variant and, for the encoder, GFLOP/s against a bf16 matmul timed in the same rounds.

* **encoder** (paper preset, 256×512): the fp32 module; channels-last; bf16 autocast (both
  layouts); weights and input converted to bf16 (both layouts); the fast engine's folded
  encoder in bf16 with plain ``F.conv2d``, and with packed oneDNN weights (bf16, fp32);
  with ``--compile``, ``torch.compile`` (inductor, freezing) of the bf16 channels-last
  module (it takes about a minute to compile on 2 cores).
* **lstm** (2×1024 LSTM step at batch 1): ``PoseLSTM._single_step`` (the reference), the
  fast step in fp32 and bf16, with a visual feature and without (skipped frame), and bf16
  with ``torch.mv`` instead of packed oneDNN weights.

Usage::

    .venv/bin/python bench/bench_step_parts.py [--part encoder|lstm|all] [--rounds 8]
        [--threads 2] [--compile] [--clock wall|cpu]
"""

from __future__ import annotations

import copy
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
import typer
from rich.console import Console
from rich.table import Table

from vsvio.engine.fast_parts import FastEncoder, FastLSTM
from vsvio.model import build_model, part_flops

CL = torch.channels_last


#: The clock of :func:`interleaved`: wall time, or (``--clock cpu``) this thread's CPU time,
#: which on a loaded machine still measures a 1-thread variant's own work.
CLOCK = time.perf_counter


def interleaved(variants: dict[str, Callable[[], object]], rounds: int, calls: int):
    """Median seconds per call of each variant, timed round-robin."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for fn in variants.values():  # warm-up (oneDNN primitive creation, packing caches)
        fn()
        fn()
    for _ in range(rounds):
        for name, fn in variants.items():
            for _ in range(calls):
                tick = CLOCK()
                fn()
                times[name].append(CLOCK() - tick)
    return {name: statistics.median(values) for name, values in times.items()}


def encoder_variants(model, compile_too: bool) -> dict[str, Callable[[], object]]:
    enc = model.visual_encoder
    h, w = model.config.image_size
    x = torch.rand(1, 6, h, w) - 0.5
    enc_cl = copy.deepcopy(enc).to(memory_format=CL)
    x_cl = x.contiguous(memory_format=CL)
    enc_bf = copy.deepcopy(enc).to(torch.bfloat16)
    x_bf = x.to(torch.bfloat16)
    enc_bf_cl = copy.deepcopy(enc_bf).to(memory_format=CL)
    x_bf_cl = x_bf.contiguous(memory_format=CL)
    cpu = torch.device("cpu")
    plain = FastEncoder(enc, torch.bfloat16, cpu, pack=False)  # convs and head unpacked
    packed = FastEncoder(enc, torch.bfloat16, cpu, pack=True)
    packed32 = FastEncoder(enc, torch.float32, cpu, pack=True)

    def autocast(module, inp):
        def run():
            with torch.autocast("cpu", torch.bfloat16):
                return module(inp)

        return run

    variants = {
        "fp32 module": lambda: enc(x),
        "fp32 channels-last": lambda: enc_cl(x_cl),
        "bf16 autocast": autocast(enc, x),
        "bf16 autocast, channels-last": autocast(enc_cl, x_cl),
        "bf16 converted": lambda: enc_bf(x_bf),
        "bf16 converted, channels-last": lambda: enc_bf_cl(x_bf_cl),
        "fast bf16: folded BN, F.conv2d, mv head": lambda: plain(x_bf_cl),
        "fast bf16: folded BN, packed (engine)": lambda: packed(x_bf_cl),
        "fast fp32: folded BN, packed (engine)": lambda: packed32(x_cl),
    }
    if compile_too:
        import torch._inductor.config as inductor_config

        inductor_config.freezing = True
        compiled = torch.compile(enc_bf_cl)
        tick = time.perf_counter()
        compiled(x_bf_cl)
        print(f"torch.compile took {time.perf_counter() - tick:.0f} s")
        variants["bf16 channels-last, torch.compile freezing"] = lambda: compiled(x_bf_cl)
    return variants


def lstm_variants(model) -> dict[str, Callable[[], object]]:
    net = model.pose_net
    cfg = model.config
    fused = torch.randn(1, 1, cfg.v_dim + cfg.i_dim)
    state = (torch.zeros(cfg.lstm_layers, 1, cfg.lstm_hidden),) * 2
    cpu = torch.device("cpu")
    fast32 = FastLSTM(net.rnn, cfg.v_dim, torch.float32, cpu)
    fast16 = FastLSTM(net.rnn, cfg.v_dim, torch.bfloat16, cpu)
    mv16 = FastLSTM(net.rnn, cfg.v_dim, torch.bfloat16, cpu, pack=False)
    fv, fi = fused[:, 0, : cfg.v_dim], fused[:, 0, cfg.v_dim :]
    h, c = torch.zeros_like(state[0]), torch.zeros_like(state[1])
    return {
        "reference _single_step fp32": lambda: net.run(fused, state),
        "fast fp32, visual": lambda: fast32.step(fi, h, c, visual=fv),
        "fast fp32, skipped": lambda: fast32.step(fi, h, c),
        "fast bf16, visual": lambda: fast16.step(fi, h, c, visual=fv),
        "fast bf16, skipped": lambda: fast16.step(fi, h, c),
        "fast bf16, skipped, torch.mv (not packed)": lambda: mv16.step(fi, h, c),
    }


def matmul_ms(n: int = 2048) -> Callable[[], object]:
    a = torch.randn(n, n).to(torch.bfloat16)
    b = torch.randn(n, n).to(torch.bfloat16)
    return lambda: a @ b


def main(
    part: str = typer.Option("all", help="encoder, lstm or all."),
    rounds: int = typer.Option(8, help="Interleaved rounds per variant."),
    threads: int = typer.Option(2, help="torch CPU threads."),
    compile: bool = typer.Option(False, help="Also torch.compile (slow)."),
    clock: str = typer.Option(
        "wall", help="wall, or cpu: this thread's CPU time with 1 thread (for a loaded machine)."
    ),
) -> None:
    """Per-part step timings of the fast engine's variants, interleaved."""
    if part not in ("encoder", "lstm", "all"):
        raise typer.BadParameter(f"--part {part}: choose encoder, lstm or all")
    if clock not in ("wall", "cpu"):
        raise typer.BadParameter(f"--clock {clock}: choose wall or cpu")
    if clock == "cpu":
        global CLOCK
        CLOCK = time.thread_time
        threads = 1
    torch.set_num_threads(threads)
    console = Console()
    load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    console.print(f"{threads} threads · {clock} clock · load average {load}")
    torch.manual_seed(0)
    model = build_model("paper").eval()
    flops = part_flops(model.config)["visual_encoder"]
    with torch.inference_mode():
        if part in ("encoder", "all"):
            variants = encoder_variants(model, compile)
            variants["bf16 matmul 2048²"] = matmul_ms()
            result = interleaved(variants, rounds, 3)
            mm = 2 * 2048**3 / result.pop("bf16 matmul 2048²") / 1e9
            table = Table(title=f"paper encoder, 256x512 (bf16 matmul: {mm:.0f} GFLOP/s)")
            for col in ("variant", "ms", "vs fp32", "GFLOP/s", "% of matmul"):
                table.add_column(col, justify="right")
            base = result["fp32 module"]
            for name, sec in result.items():
                rate = flops / sec / 1e9
                table.add_row(name, f"{1e3 * sec:.2f}", f"{base / sec:.2f}x", f"{rate:.0f}",
                              f"{100 * rate / mm:.0f}")  # fmt: skip
            console.print(table)
        if part in ("lstm", "all"):
            result = interleaved(lstm_variants(model), rounds, 20)
            table = Table(title="paper LSTM step (2x1024), batch 1")
            for col in ("variant", "ms", "vs reference"):
                table.add_column(col, justify="right")
            base = result["reference _single_step fp32"]
            for name, sec in result.items():
                table.add_row(name, f"{1e3 * sec:.3f}", f"{base / sec:.2f}x")
            console.print(table)
    load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    console.print(f"load average after: {load}")


if __name__ == "__main__":
    typer.run(main)
