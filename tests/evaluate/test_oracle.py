"""Tests for vsvio.evaluate.oracle: the error, the threshold search, and real runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsvio.cli import main
from vsvio.errors import EvaluationError
from vsvio.evaluate import run_sequence
from vsvio.evaluate.oracle import (
    MAX_PASSES,
    TOLERANCE_GAPS,
    OraclePass,
    fit_threshold,
    gap_error,
    run_oracle,
    target_gaps,
)
from vsvio.evaluate.stream import SequenceRun


def test_gap_error_weights_angles_as_the_training_loss():
    gt = np.zeros((2, 6))
    pred = np.array([[0.01, 0.0, 0.0, 1.0, 2.0, 0.0], [0.0, -0.02, 0.01, 0.0, 0.0, -0.5]])
    # 1² + 2² + 100·0.01², and 0.5² + 100·(0.02² + 0.01²)
    np.testing.assert_allclose(gap_error(pred, gt), [5.01, 0.3])


def test_target_gaps_keep_the_forced_gap_and_stay_in_the_drive():
    assert target_gaps(0.2, 60) == 12
    assert target_gaps(0.001, 60) == 1 and target_gaps(1.0, 60) == 60


def _fake(gains: np.ndarray, calls: list[float]):
    """A drive whose gains do not depend on the path: vision on gap 0 and where gain > th."""

    def run_pass(threshold: float) -> OraclePass:
        calls.append(threshold)
        decisions = np.concatenate([[1], (gains[1:] > threshold).astype(int)])
        n = len(gains)
        run = SequenceRun("00", "oracle", 0, np.zeros((n, 6)), np.zeros((1, 4, 4)), decisions,
                          np.full(n, np.nan), 0.0, np.zeros(1), None)  # fmt: skip
        return OraclePass(run, np.concatenate([[np.nan], gains[1:]]))

    return run_pass


@pytest.mark.parametrize("usage", [0.05, 0.2, 0.5, 0.9])
def test_fit_threshold_hits_the_usage_on_a_path_independent_drive(usage):
    # gains spread over six orders of magnitude, both signs, as pose errors are
    gains = np.random.default_rng(1).lognormal(-6, 3, 200) * np.where(np.arange(200) % 7, 1, -1)
    calls: list[float] = []
    best, threshold, passes = fit_threshold(_fake(gains, calls), 200, usage)
    assert abs(best.visual_gaps - target_gaps(usage, 200)) <= TOLERANCE_GAPS
    assert passes == len(calls) <= 3  # the first pass's own gains point at the target
    assert calls[-1] == threshold


def test_fit_threshold_keeps_the_closest_pass_when_it_cannot_hit():
    gains = np.array([np.nan, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])  # all tied
    calls: list[float] = []
    best, _, passes = fit_threshold(_fake(gains, calls), 10, 0.5, max_passes=6)
    assert passes == 6 and best.visual_gaps in (1, 10)  # nothing in between exists
    every, threshold, passes = fit_threshold(_fake(gains, []), 10, 1.0)
    assert every.visual_gaps == 10 and threshold == -math.inf and passes == 1


def test_oracle_hits_its_usage_on_a_real_drive(tiny_random, sim_drive, one_thread):
    gaps = len(sim_drive) - 1
    misses = {}
    for usage in (0.2, 0.5):
        run = run_oracle(tiny_random, sim_drive, f"oracle:{usage}")
        assert run.decisions[0] == 1 and np.all(np.isnan(run.probs))
        miss = misses[usage] = abs(run.decisions.sum() - round(usage * gaps))
        # On a real drive the count can jump past the target at one threshold: a decision
        # changes the later states, and a run of gaps flips with it (the shipped random
        # model at 50 % here: 26 visual gaps, then 32). The search then uses every pass and
        # keeps the closest; it never lands far off.
        assert miss <= TOLERANCE_GAPS or run.extra["passes"] == MAX_PASSES
        assert miss <= 0.05 * gaps
        assert run.extra["visual_gaps"] == run.decisions.sum()
        assert 1 <= run.extra["passes"] <= MAX_PASSES
        assert run.metrics is not None and run.selection == f"oracle:{usage}"
    assert misses[0.2] <= TOLERANCE_GAPS


def test_oracle_at_full_usage_is_full(tiny_random, sim_drive, one_thread):
    oracle = run_oracle(tiny_random, sim_drive, "oracle:1")
    full = run_sequence(tiny_random, sim_drive, "full")
    assert oracle.decisions.tolist() == full.decisions.tolist()
    assert np.array_equal(oracle.rel_poses, full.rel_poses)
    assert np.array_equal(oracle.poses, full.poses)
    assert oracle.extra["passes"] == 1


def test_oracle_beats_random_at_the_same_usage(tiny_random, sim_drive, one_thread):
    gt = sim_drive.relative_poses()
    oracle = run_oracle(tiny_random, sim_drive, "oracle:0.2")
    ours = gap_error(oracle.rel_poses, gt).sum()
    for seed in range(3):
        rand = run_sequence(tiny_random, sim_drive, "random:0.2", seed=seed)
        assert ours < gap_error(rand.rel_poses, gt).sum()


def test_oracle_needs_ground_truth(tiny_random, sim_drive):
    from dataclasses import replace

    with pytest.raises(EvaluationError, match="needs ground-truth poses"):
        run_oracle(tiny_random, replace(sim_drive, poses=None), "oracle:0.2")


def test_streaming_refuses_the_oracle(tiny_random):
    from vsvio.errors import ModelError
    from vsvio.inference import StreamingVIO

    with pytest.raises(ModelError, match="needs the ground truth and is evaluation-only"):
        StreamingVIO(tiny_random, selection="oracle:0.2")


def test_vsvio_run_refuses_the_oracle(sim_root, tmp_path, capsys):
    argv = ["run", "--checkpoint", "sim-tiny-random", "--data", str(sim_root), "--sequence",
            "00", "--selection", "oracle:0.2", "--out", str(tmp_path / "out")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "needs the ground truth and is evaluation-only" in err
    assert not (tmp_path / "out").exists()
