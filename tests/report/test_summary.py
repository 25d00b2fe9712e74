"""Tests for vsvio.report.summary: aggregation over seeds and the Markdown / CSV / JSON tables."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from vsvio.report.summary import (
    METRICS,
    aggregate_runs,
    fmt,
    markdown_report,
    results_csv,
    runs_csv,
    summary,
    write_report,
)


def _row(seq: str, seed: int, base: float, **over) -> dict:
    row = {"sequence": seq, "seed": seed}
    row.update({m: base + i for i, m in enumerate(METRICS)})
    row.update(over)
    return row


def _method(selection: str, rows: list[dict], deterministic: bool, **extra) -> dict:
    seeds = sorted({r["seed"] for r in rows})
    return {
        "checkpoint": "ckpt.pt",
        "selection": selection,
        "deterministic": deterministic,
        "seeds": seeds,
        "matched_to": None,
        "runs": rows,
        **aggregate_runs(rows, ["05", "07"]),
        **extra,
    }


@pytest.fixture
def results() -> dict:
    learned = [_row(s, k, 10.0 * k + (1 if s == "07" else 0)) for s in ("05", "07") for k in (0, 1)]
    full = [_row(s, 0, 3.0, usage=100.0) for s in ("05", "07")]
    matched = {"method": "learned", "usage": 30.0}
    randoms = [_row(s, k, 20.0 + k) for s in ("05", "07") for k in (0, 1)]
    return {
        "dataset": "kitti",
        "data_root": "/data",
        "sequences": ["05", "07"],
        "seeds": [0, 1],
        "device": "cpu",
        "methods": {
            "learned": _method("learned", learned, False),
            "full": _method("full", full, True),
            "learned@random": _method("random:0.3", randoms, False, matched_to=matched),
        },
        "plots": {"trajectory": {"05": "plots/trajectory_05.png"}, "usage_by_motion": "p.png"},
    }


def test_aggregate_mean_std_over_seeds_per_sequence_and_on_average():
    rows = [_row("05", 0, 1.0), _row("05", 1, 3.0), _row("07", 0, 5.0), _row("07", 1, 11.0)]
    agg = aggregate_runs(rows)
    t_rel = agg["sequences"]["05"]["t_rel"]
    assert t_rel["mean"] == pytest.approx(2.0) and t_rel["std"] == pytest.approx(1.0)
    assert t_rel["n"] == 2
    # Average per seed first: seed 0 → (1+5)/2 = 3, seed 1 → (3+11)/2 = 7 → 5 ± 2.
    assert agg["mean"]["t_rel"] == pytest.approx(5.0)
    assert agg["std"]["t_rel"] == pytest.approx(2.0)
    assert agg["mean"]["usage"] == pytest.approx(5.0 + METRICS.index("usage"))


def test_aggregate_single_run_has_zero_std_and_skips_missing_values():
    rows = [_row("05", 0, 2.0, t_rel=None), _row("07", 0, 4.0)]
    agg = aggregate_runs(rows)
    assert agg["std"]["r_rel"] == 0.0
    assert agg["sequences"]["05"]["t_rel"] == {"mean": None, "std": None, "n": 0}
    assert agg["mean"]["t_rel"] == pytest.approx(4.0)  # the sequence with a value
    none = aggregate_runs([_row("05", 0, 1.0, t_rel=None)])
    assert none["mean"]["t_rel"] is None
    json.dumps(agg, allow_nan=False)  # JSON-ready, no NaN


def test_fmt_digits_and_missing():
    assert fmt(12.3456, 0.5, "t_rel") == "12.35 ± 0.50"
    assert fmt(None, None, "t_rel") == "n/a"
    assert fmt(float("nan")) == "n/a"
    assert fmt(1.0, None, "usage") == "1.0"


def test_markdown_has_the_three_tables_notes_and_plots(results):
    text = markdown_report(results)
    assert "## Table 1" in text and "## Table 2" in text and "## Table 3" in text
    assert "run once; their std is 0" in text and "full = `full`" in text
    # Table 2 has a column triple per sequence and the average.
    header = next(line for line in text.splitlines() if line.startswith("| Method | 05"))
    assert "07 t_rel (%)" in header and "Avg usage (%)" in header
    learned = results["methods"]["learned"]
    cell = fmt(learned["mean"]["t_rmse"], learned["std"]["t_rmse"], "t_rmse")
    assert cell in text
    # the scale section: a scale and a path ratio per sequence, from the runs' own values
    scale = text.split("## Scale per sequence")[1].split("## Table 3")[0]
    assert "| 07 scale | 07 path ratio |" in scale and "Avg path ratio" in scale
    stats = learned["sequences"]["05"]["scale"]
    assert fmt(stats["mean"], stats["std"], "scale") in scale
    table3 = text.split("## Table 3")[1].split("## Plots")[0]
    assert "| learned | adaptive |" in table3 and "| learned | random | `random:0.3` |" in table3
    assert "![trajectory 05](plots/trajectory_05.png)" in text
    assert "(p.png)" in text


def test_markdown_without_adaptive_method_says_so(results):
    del results["methods"]["learned@random"]
    assert "No adaptive" in markdown_report(results)


def test_csv_tables_round_trip(results):
    rows = list(csv.DictReader(io.StringIO(results_csv(results))))
    assert len(rows) == 3 * 3  # two sequences + "all" per method
    full_all = next(r for r in rows if r["method"] == "full" and r["sequence"] == "all")
    assert float(full_all["usage_mean"]) == 100.0 and float(full_all["usage_std"]) == 0.0
    raw = list(csv.DictReader(io.StringIO(runs_csv(results))))
    assert len(raw) == 4 + 2 + 4
    first = raw[0]
    assert first["method"] == "learned" and float(first["t_rel"]) == pytest.approx(0.0)


def test_summary_has_the_json_shape(results):
    out = summary(results)
    method = out["methods"]["learned"]
    assert set(method["mean"]) == set(METRICS) and set(method["std"]) == set(METRICS)
    assert set(method["sequences"]["05"]["usage"]) >= {"mean", "std"}
    assert "runs" not in method
    json.dumps(out, allow_nan=False)


def test_write_report_writes_every_file(results, tmp_path):
    paths = write_report(results, tmp_path / "out")
    for path in paths.values():
        assert path.stat().st_size > 0
    loaded = json.loads(paths["json"].read_text())
    assert loaded["methods"]["full"]["mean"]["usage"] == 100.0
    assert np.isclose(loaded["methods"]["learned"]["std"]["usage"], 5.0)
    assert not list((tmp_path / "out").glob(".*tmp"))  # atomic writers left nothing behind


def test_robustness_table_and_csv_by_hand():
    from vsvio.report.robustness import robustness_csv, robustness_markdown

    def entry(t_rel, usage):
        return {"mean": {"t_rel": t_rel, "r_rel": 1.0, "usage": usage},
                "std": {"t_rel": 0.1, "r_rel": 0.0, "usage": 2.0}}  # fmt: skip

    rob = {
        "faults": ["none", "blur:9"],
        "methods": {
            "adaptive": {"selection": "learned",
                         "faults": {"none": entry(2.0, 40.0), "blur:9": entry(3.5, 55.0)}},
            "imu": {"selection": "imu-only", "faults": {"none": entry(9.0, 0.0),
                                                          "blur:9": entry(None, 0.0)}},
        },
    }  # fmt: skip
    lines = robustness_markdown(rob).splitlines()
    assert (
        lines[0]
        == "| fault | method | t_rel (%) | r_rel (deg/100m) | usage (%) | Δ t_rel | Δ usage |"
    )
    assert lines[2] == "| none (clean) | adaptive | 2.00 ± 0.10 | 1.00 ± 0.00 | 40.0 ± 2.0 |  |  |"
    assert (
        lines[4]
        == "| `blur:9` | adaptive | 3.50 ± 0.10 | 1.00 ± 0.00 | 55.0 ± 2.0 | +1.50 | +15.0 |"
    )
    assert lines[5].endswith("| n/a | +0.0 |")  # no t_rel under the fault: no change to show
    rows = robustness_csv(rob).splitlines()
    assert (
        rows[0]
        == "fault,method,selection,t_rel_mean,t_rel_std,r_rel_mean,r_rel_std,usage_mean,usage_std"
    )
    assert rows[3] == "blur:9,adaptive,learned,3.5,0.1,1,0,55,2" and len(rows) == 5
