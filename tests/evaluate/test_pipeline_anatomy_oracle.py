"""``vsvio evaluate`` end to end with a learned method, random and the oracle: the anatomy
and the privileged label reach results.json, report.md and the console."""

from __future__ import annotations

import json

import pytest

from vsvio.cli import main
from vsvio.evaluate.anatomy import KEYS, SINCE_BINS
from vsvio.evaluate.oracle import TOLERANCE_GAPS


@pytest.fixture(scope="module")
def evaluated(sim_root, tmp_path_factory):
    """Shipped adaptive and random models, an oracle at 0.2 and one at the learned usage."""
    from contextlib import redirect_stdout
    from io import StringIO

    out = tmp_path_factory.mktemp("eval") / "out"
    argv = ["evaluate", "--data", str(sim_root), "--sequences", "00", "--seeds", "2",
            "--out", str(out), "--threads", "1", "--no-matched", "--matched-oracle",
            "--method", "adaptive=sim-tiny-adaptive",
            "--method", "rand=sim-tiny-random:random:0.2",
            "--method", "oracle=sim-tiny-random:oracle:0.2"]  # fmt: skip
    buf = StringIO()
    with redirect_stdout(buf):
        assert main(argv) == 0
    return out, buf.getvalue()


@pytest.mark.slow  # ~40 s: 4 streamed runs and two oracles of up to 12 passes
def test_anatomy_of_the_learned_method_in_results_and_report(evaluated):
    out, console = evaluated
    results = json.loads((out / "results.json").read_text())
    methods = results["methods"]
    assert "anatomy" in methods["adaptive"]
    assert all("anatomy" not in methods[n] for n in ("rand", "oracle", "adaptive@oracle"))
    anatomy = methods["adaptive"]["anatomy"]
    assert set(anatomy["mean"]) == set(anatomy["std"]) == set(KEYS)
    assert 0.0 < anatomy["mean"]["p_mean"] < 1.0 and anatomy["mean"]["p_std"] >= 0.0
    assert -1.0 <= anatomy["mean"]["spearman_speed"] <= 1.0
    assert len(anatomy["runs"]) == 2 and {r["seed"] for r in anatomy["runs"]} == {0, 1}
    drive = anatomy["sequences"]["00"]
    assert set(KEYS) <= set(drive) and drive["p_ratio"]["n"] == 2
    profile = anatomy["since_last_visual"]
    assert profile["bins"] == list(SINCE_BINS)
    # every gap but the forced first one has a p and falls in one bin, in each of 2 runs
    assert sum(profile["n"]) == 2 * 59
    report = (out / "report.md").read_text()
    assert "## Policy anatomy" in report and "| **adaptive** | all |" in report
    assert "(plots/anatomy_since_visual.png)" in report
    assert (out / "plots" / "anatomy_since_visual.png").stat().st_size > 0
    assert "policy anatomy · adaptive: p after a used gap" in console


@pytest.mark.slow  # shares the evaluation above
def test_the_oracle_is_labelled_privileged_everywhere(evaluated):
    out, console = evaluated
    results = json.loads((out / "results.json").read_text())
    methods = results["methods"]
    oracle, matched = methods["oracle"], methods["adaptive@oracle"]
    assert oracle["privileged"] is True and matched["privileged"] is True
    assert methods["rand"]["privileged"] is False and methods["adaptive"]["privileged"] is False
    assert oracle["deterministic"] and oracle["seeds"] == [0]
    fit = oracle["oracle"]["00"]
    assert abs(fit["visual_gaps"] - fit["target_gaps"]) <= TOLERANCE_GAPS
    assert fit["target_gaps"] == 12  # 20 % of 60 gaps
    # the matched oracle runs at the learned method's measured usage
    assert matched["matched_to"]["method"] == "adaptive"
    usage = methods["adaptive"]["mean"]["usage"]
    assert matched["selection"] == f"oracle:{usage / 100:.4f}"
    report = (out / "report.md").read_text()
    assert "† **Privileged** (adaptive@oracle, oracle)" in report
    assert "| oracle † | `oracle:0.2` |" in report  # Table 1
    assert "| adaptive | oracle † |" in report  # Table 3
    assert "privileged" in console
    from vsvio.report.summary import summary

    printed = summary(results)["methods"]  # what --json prints
    assert printed["oracle"]["privileged"] is True and printed["rand"]["privileged"] is False
    assert set(printed["adaptive"]["anatomy"]["mean"]) == set(KEYS)
    # where the oracle looks is drawn like the other varying selections (not the matched one)
    plots = results["plots"]
    assert set(plots["usage_heatmap"]) == set(plots["decisions"]) == {"adaptive", "rand", "oracle"}
