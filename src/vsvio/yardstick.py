"""The machine's rate in the run's dtype: what ``vsvio bench`` compares the encoder with.

A square matmul, timed in the same rounds as the stream so that both see the same load:
torch's for fp32 and bf16, and onnxruntime's ``MatMulInteger`` (uint8 × int8 → int32, the
MLAS kernel under its quantised convolutions) for the int8 encoder.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch

#: Largest side of the square matmuls.
MATMUL_N = 2048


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
            sync(device)
            tick = time.perf_counter()
            torch.mm(a, b)
            sync(device)
            times.append(time.perf_counter() - tick)
        return statistics.median(times)

    return _sized_rate(timed, repeats, budget_s)


def sync(device: str) -> None:
    """Wait for the GPU (timing); nothing on the CPU."""
    if device == "cuda":
        torch.cuda.synchronize()


def int8_matmul_gops(threads: int, repeats: int = 3, budget_s: float = 0.5) -> float:
    """Median GOP/s (2 ops a multiply-add) of onnxruntime's uint8 × int8 ``MatMulInteger``,
    sized as :func:`matmul_gflops` sizes its matmul, on ``threads`` threads."""
    import onnx
    import onnxruntime as ort
    from onnx import TensorProto, helper

    rng = np.random.default_rng(0)
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")

    def timed(n: int, count: int) -> float:
        weights = rng.integers(-127, 128, (n, n), dtype=np.int8)
        graph = helper.make_graph(
            [helper.make_node("MatMulInteger", ["a", "b"], ["y"])], "int8_matmul",
            [helper.make_tensor_value_info("a", TensorProto.UINT8, [n, n])],
            [helper.make_tensor_value_info("y", TensorProto.INT32, [n, n])],
            [onnx.numpy_helper.from_array(weights, "b")],
        )  # fmt: skip
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
        session = ort.InferenceSession(model.SerializeToString(), options,
                                       providers=["CPUExecutionProvider"])  # fmt: skip
        feed = {"a": rng.integers(0, 256, (n, n), dtype=np.uint8)}
        session.run(None, feed)  # warm-up: packs the weights
        times = []
        for _ in range(count):
            tick = time.perf_counter()
            session.run(None, feed)
            times.append(time.perf_counter() - tick)
        return statistics.median(times)

    return _sized_rate(timed, repeats, budget_s)


def _sized_rate(timed, repeats: int, budget_s: float) -> float:
    """``2n³ / t`` in G/s, for the side ``n`` that :func:`matmul_gflops` describes;
    ``timed(n, count)`` is the median seconds of ``count`` calls."""
    n = 256
    seconds = timed(n, 2)
    while n < MATMUL_N and seconds * 8 * (repeats + 1) < budget_s:  # 8: twice the side
        n *= 2
        seconds = timed(n, 1)
    seconds = timed(n, repeats)
    return 2.0 * n**3 / seconds / 1e9
