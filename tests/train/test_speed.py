"""``vsvio bench --train``: the reported quantities against the FLOP count worked by hand
from the parts, the JSON keys and the refusals. No timing is asserted."""

from __future__ import annotations

import json

import pytest

from vsvio.cli import main
from vsvio.model.config import preset_config
from vsvio.model.flops import part_flops
from vsvio.train.speed import PARTS, TrainBenchError, check_train_args, run_train_bench

STAGE_KEYS = {
    "selection", "steps", "windows", "seconds", "windows_per_s", "cpu_seconds",
    "windows_per_cpu_s", "parts", "visual_usage",
    "gflops_per_window", "gflops_per_s", "matmul_gflops_per_s", "share_of_matmul",
}  # fmt: skip


@pytest.fixture(scope="module")
def result(sim_root):
    return run_train_bench("tiny", steps=2, data=sim_root, batch=4, threads=1)


def test_every_stage_reports_each_key_and_parts_that_add_up(result):
    assert set(result["stages"]) == {"warmup", "joint"}
    assert result["batch_size"] == 4 and result["threads"] == 1 and result["dtype"] == "fp32"
    for stage in result["stages"].values():
        assert STAGE_KEYS <= set(stage)
        assert stage["windows"] == 2 * 4  # timed steps × batch
        assert stage["windows_per_s"] == pytest.approx(stage["windows"] / stage["seconds"])
        assert set(stage["parts"]) == set(PARTS)
        assert all(share >= 0 for share in stage["parts"].values())
        assert sum(stage["parts"].values()) == pytest.approx(1.0)
        assert stage["gflops_per_s"] == pytest.approx(
            stage["gflops_per_window"] * stage["windows_per_s"]
        )
        rate = stage["matmul_gflops_per_s"]
        assert stage["share_of_matmul"] == pytest.approx(stage["gflops_per_s"] / rate)
        per_cpu = stage["gflops_per_window"] * stage["windows_per_cpu_s"]
        assert stage["gflops_per_cpu_s"] == pytest.approx(per_cpu)
        cpu_rate = stage["matmul_gflops_per_cpu_s"]
        assert stage["share_of_matmul_cpu"] == pytest.approx(per_cpu / cpu_rate)


def test_flops_are_three_forwards_of_ten_gaps_at_the_drawn_usage(result):
    # tiny: 11-frame windows (10 gaps), no burn-in; backward = 2 forwards
    parts = part_flops(preset_config("tiny"))
    every = sum(parts.values())
    joint = result["stages"]["joint"]  # learned: the encoder runs on every pair, policy too
    assert joint["gflops_per_window"] == pytest.approx(3 * 10 * every / 1e9)
    warm = result["stages"]["warmup"]  # random:0.5: no policy, the encoder on drawn pairs
    u = warm["visual_usage"]
    assert 0.0 < u < 1.0
    gap = every - parts["policy"] - (1 - u) * parts["visual_encoder"]
    assert warm["gflops_per_window"] == pytest.approx(3 * 10 * gap / 1e9)


def test_cli_bench_train_json(sim_root, capsys):
    argv = ["bench", "--train", "--preset", "tiny", "--steps", "1", "--batch", "4",
            "--threads", "1", "--data", str(sim_root), "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["preset"] == "tiny" and STAGE_KEYS <= set(out["stages"]["joint"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--preset", "sim-tiny-full"], "for a preset"),
        (["--steps", "0"], "--steps 0"),
        (["--batch", "1"], "--batch 1"),
        (["--workers", "-1"], "--workers -1"),
        (["--data", "/no/such/root"], "no such folder"),
        (["--engine", "onnx"], "torch model only"),
        (["--engine", "reference"], "torch model only"),
        (["--dtype", "int8"], "int8"),
        (["--dtype", "fp16"], "--dtype"),
        (["--threads", "0"], "--threads 0"),
    ],
)
def test_cli_bench_train_refuses_bad_values_in_one_line(args, message, capsys):
    assert main(["bench", "--train", "--preset", "tiny", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_check_train_args_accepts_the_defaults():
    check_train_args("paper", 1, None, None, None)
    with pytest.raises(TrainBenchError, match="--steps"):
        check_train_args("tiny", -3, None, None, None)
