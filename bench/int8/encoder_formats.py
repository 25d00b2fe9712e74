"""The encoder alone, four ways, interleaved in one process: the fast engine in fp32, the
fp32 ONNX graph, and the int8 graph in onnxruntime's two formats (QOperator: QLinearConv
nodes; QDQ: Quantize/Dequantize pairs around fp32 nodes, fused by the session).

Calls alternate round by round, so that a shared machine's load hits all four alike and
the ratios hold even where the absolute times do not.

    python bench/int8/encoder_formats.py --preset paper \
        --calibration sim_models_work/train_data:00 --out bench/int8/encoder_paper.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--calibration", required=True)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--calls", type=int, default=5, help="Calls per engine per round.")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()

    import numpy as np
    import onnxruntime as ort
    import torch

    from vsvio.engine import build_engine
    from vsvio.export import cached_graphs
    from vsvio.export_int8 import calibration_pairs, int8_encoder, quantise_encoder
    from vsvio.speed import _loadavg, _machine, load_model

    threads = args.threads or torch.get_num_threads()
    torch.set_num_threads(threads)
    model = load_model(args.preset, "cpu")
    size = tuple(model.config.image_size)
    pairs, _ = calibration_pairs(args.calibration, size)
    qoperator, record = int8_encoder(model, args.calibration)  # the shipped format (cached)
    qdq, _ = quantise_encoder(cached_graphs(model)["encoder"], pairs, quant_format="QDQ")
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    graphs = {"onnx fp32": cached_graphs(model)["encoder"], "onnx int8 QOperator": qoperator,
              "onnx int8 QDQ": qdq}  # fmt: skip
    sessions = {k: ort.InferenceSession(g, options, providers=["CPUExecutionProvider"])
                for k, g in graphs.items()}  # fmt: skip
    previous, current = pairs[len(pairs) // 2]
    feeds = {"previous": previous, "current": current}
    fast = build_engine(model, "fast", "fp32")
    fast.push_frame(torch.from_numpy(previous[0]))
    fast.push_frame(torch.from_numpy(current[0]))
    calls = {"fast fp32": fast.encoder_only}
    calls.update({k: (lambda s=s: s.run(None, feeds)) for k, s in sessions.items()})
    times: dict[str, list[float]] = {k: [] for k in calls}
    load_before = _loadavg()
    with torch.inference_mode():
        for call in calls.values():  # warm-up
            call()
            call()
        for r in range(args.rounds):
            order = list(calls)[r % len(calls) :] + list(calls)[: r % len(calls)]
            for name in order:
                for _ in range(args.calls):
                    tick = time.perf_counter()
                    calls[name]()
                    times[name].append(time.perf_counter() - tick)
    ms = {k: 1e3 * statistics.median(v) for k, v in times.items()}
    int8_out = sessions["onnx int8 QOperator"].run(None, feeds)[0]
    fp32_out = sessions["onnx fp32"].run(None, feeds)[0]
    result = {
        "preset": args.preset,
        "image_size": list(size),
        "threads": threads,
        "encoder_ms": ms,
        "speedup_vs_fast_fp32": {k: ms["fast fp32"] / v for k, v in ms.items()},
        "feature_rel_error_int8": float(
            np.abs(int8_out - fp32_out).max() / np.abs(fp32_out).max()
        ),  # fmt: skip
        "quantised_ops": record["quantised_ops"],
        "fp32_ops": record["fp32_ops"],
        "calibration": {k: v for k, v in record["calibration"].items() if k != "gaps"},
        "machine": _machine("cpu"),
        "loadavg": [load_before, _loadavg()],
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("encoder_ms", "speedup_vs_fast_fp32")}, indent=1))


if __name__ == "__main__":
    main()
