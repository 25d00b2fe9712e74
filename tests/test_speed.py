"""``vsvio bench``: the decision patterns, the reported quantities' definitions, the JSON keys
and the refusals. No timing is asserted (speed goes in the bench itself)."""

from __future__ import annotations

import json

import pytest
import torch

from vsvio.cli import main
from vsvio.model.config import preset_config
from vsvio.model.flops import part_flops
from vsvio.model.selection import Selection
from vsvio.speed import BenchError, Pattern, run_bench, spread_pattern

JSON_KEYS = {
    "preset", "device", "dtype", "engine", "threads", "frames", "usage", "full_ms",
    "adaptive_ms", "imu_only_ms", "encoder_ms", "rest_ms", "speedup", "bound", "efficiency",
    "encoder_gflops_per_s", "matmul_gflops_per_s",
}  # fmt: skip


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)  # run_bench sets the thread count


@pytest.mark.parametrize("usage, length", [(0.2, 50), (0.5, 10), (0.0, 7), (1.0, 4), (0.3, 10)])
def test_spread_pattern_has_the_share_of_ones_evenly_spaced(usage, length):
    pattern = spread_pattern(usage, length)
    assert len(pattern) == length and set(pattern) <= {0, 1}
    assert sum(pattern) == round(usage * length)
    ones = [k for k, d in enumerate(pattern) if d]
    gaps = {b - a for a, b in zip(ones, ones[1:], strict=False)}
    assert len(gaps) <= 2 and (not gaps or max(gaps) - min(gaps) <= 1)


def test_pattern_selection_repeats_and_keeps_vision_at_step_zero():
    pattern = Pattern((0, 1, 0))
    assert isinstance(pattern, Selection) and pattern.uses_policy  # the policy runs, unheeded
    logits = torch.tensor([[5.0, -5.0]])  # the policy would say "vision"
    decisions = [float(pattern.decide(s, 1, logits=logits)[0][0]) for s in range(7)]
    assert decisions == [1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]


def test_run_bench_reports_every_quantity_consistently():
    r = run_bench(preset="tiny", frames=10, usage=0.2, threads=1, dtype="fp32")
    assert JSON_KEYS <= set(r)
    assert r["preset"] == "tiny" and r["dtype"] == "fp32" and r["engine"] == "fast"
    assert r["frames"] == 10 and r["usage"] == pytest.approx(0.2)  # 2 of each 10 frames
    enc, rest, u = r["encoder_ms"], r["rest_ms"], r["usage"]
    assert enc > 0 and rest > 0
    assert r["bound"] == pytest.approx((enc + rest) / (u * enc + rest))
    assert r["speedup"] == pytest.approx(r["full_ms"] / r["adaptive_ms"])
    assert r["efficiency"] == pytest.approx(r["speedup"] / r["bound"])
    flops = part_flops(preset_config("tiny"))
    assert r["encoder_gflops_per_s"] == pytest.approx(flops["visual_encoder"] / enc / 1e6)
    assert r["full_fps"] == pytest.approx(1e3 / r["full_ms"])
    assert r["full_p90_ms"] >= r["full_median_ms"] > 0


def test_cli_bench_json_prints_every_key(capsys):
    argv = ["bench", "--preset", "tiny", "--frames", "5", "--usage", "0.4", "--threads", "1",
            "--json", "--engine", "reference"]  # fmt: skip
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert JSON_KEYS <= set(result) and result["engine"] == "reference"
    assert result["usage"] == pytest.approx(0.4)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--usage", "1.5"], "--usage 1.5"),
        (["--usage", "-0.1"], "[0, 1]"),
        (["--frames", "0"], "--frames 0"),
        (["--threads", "0"], "--threads 0"),
        (["--dtype", "fp16"], "--dtype"),
        (["--engine", "tvm"], "--engine"),
        (["--device", "tpu"], "--device"),
        (["--preset", "/no/such.pt"], "neither a preset"),
        (["--engine", "reference", "--dtype", "bf16"], "the reference engine runs fp32"),
        (["--engine", "fast", "--dtype", "int8"], "int8 needs --engine onnx"),
    ],
)
def test_cli_bench_refuses_bad_values_in_one_line(args, message, capsys):
    assert main(["bench", "--preset", "tiny", "--frames", "3", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_a_gpu_is_refused():
    with pytest.raises(BenchError, match="no CUDA"):
        run_bench(preset="tiny", frames=2, device="cuda")
