"""bench/sim_models/experiments/policy_when/motion_timing.py: its rates, counts and fire rule
against hand-made inputs, and one end-to-end run on a tiny simulated drive."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from helpers.scripts import load_script


@pytest.fixture(scope="module")
def script():
    return load_script("bench/sim_models/experiments/policy_when/motion_timing.py")


def test_rates_keep_their_mean_and_bounds(script):
    values = np.r_[np.full(8, 1.0), 100.0, 0.0]  # one would ask for a rate far above 1
    rates = script.rates_at(values, 0.2)
    assert rates.mean() == pytest.approx(0.2) and rates.max() == 1.0 and rates.min() >= 0.0
    np.testing.assert_allclose(script.rates_at(np.ones(5), 0.3), 0.3)


def test_auc(script):
    labels = np.array([0, 0, 1, 1])
    assert script.auc(labels, np.array([0.1, 0.2, 0.3, 0.4])) == 1.0
    assert script.auc(labels, np.array([0.4, 0.3, 0.2, 0.1])) == 0.0
    assert script.auc(labels, np.ones(4)) == 0.5


def test_a_constant_rate_fires_every_fifth_gap(script):
    rule = script.RateFire("constant", np.full(21, 0.2))
    generator = torch.Generator().manual_seed(0)
    decisions = [float(rule.decide(k, 1, generator=generator)[0][0]) for k in range(21)]
    assert decisions[0] == 1.0  # the forced first gap
    gaps = np.diff(np.flatnonzero(decisions[1:]))
    assert sum(decisions[1:]) == 4 and set(gaps.tolist()) == {5}


def test_end_to_end_on_a_tiny_drive(script, tmp_path):
    from typer.testing import CliRunner

    from vsvio.model import build_model, save_checkpoint
    from vsvio.sim import simulate

    simulate(tmp_path / "data", names=["00"], frames=200, resolution=(64, 208), seed=0)
    torch.manual_seed(0)
    checkpoint = save_checkpoint(tmp_path / "m.pt", build_model("tiny").eval())
    out = tmp_path / "out.json"
    import typer

    app = typer.Typer()
    app.command()(script.main)
    result = CliRunner().invoke(app, ["--checkpoint", str(checkpoint), "--data",
                                      str(tmp_path / "data"), "--sequences", "00", "--out",
                                      str(out), "--seeds", "2"])  # fmt: skip
    assert result.exit_code == 0, result.output
    report = json.loads(out.read_text())
    drive = report["drives"]["00"]
    assert 0.1 <= drive["oracle_usage"] <= 0.3  # the oracle ran here, at usage 0.2
    assert set(report["t_rel_mean"]) == {"regular:5", "constant", "speed", "1/speed",
                                         "angular", "dspeed", "oracle-fitted motion"}  # fmt: skip
    assert all(0.1 <= u <= 0.3 for u in drive["usage"].values())
    explained = drive["auc_of_oracle_choice"]
    expected = {"speed", "since_last", "frame_difference", "image, logistic in-sample"}
    assert expected <= set(explained)
    assert all(0.0 <= a <= 1.0 for a in explained.values())
