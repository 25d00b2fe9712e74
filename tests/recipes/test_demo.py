"""`vsvio demo --quick`: the main job end to end at toy scale (simulate, train four ways,
evaluate five methods, report)."""

from __future__ import annotations

import csv
import json

import pytest

from vsvio.cli import main
from vsvio.recipes.demo import MARKER, SCALES


def _leaves(tree):
    """Every string in a nested dict/list (the plot paths of results.json)."""
    if isinstance(tree, str):
        yield tree
    elif isinstance(tree, dict):
        for value in tree.values():
            yield from _leaves(value)
    elif isinstance(tree, list):
        for value in tree:
            yield from _leaves(value)


METHODS = ("full", "adaptive", "random", "regular", "imu-only")


def _table_rows(report: str, heading: str) -> list[list[str]]:
    """The body cells of the first Markdown table after ``heading``."""
    lines = report[report.index(heading) :].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    table = []
    for line in lines[start + 2 :]:  # skip the header and the alignment row
        if not line.startswith("|"):
            break
        table.append([cell.strip() for cell in line.strip("|").split("|")])
    return table


def _usage(demo, results, name: str) -> float:
    """Visual usage (%) of a method from the decision files its runs wrote."""
    used = []
    for seed in results["methods"][name]["seeds"]:
        for seq in results["sequences"]:
            path = demo / "runs" / name / f"seed{seed}" / f"{seq}_decisions.csv"
            with path.open() as handle:
                used += [int(row["used_visual"]) for row in csv.DictReader(handle)]
    return 100.0 * sum(used) / len(used)


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "demo_quick"
    assert main(["demo", "--quick", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_quick_demo_writes_the_whole_report(quick_demo):
    report = (quick_demo / "report.md").read_text()
    for heading in ("Table 1", "Table 2", "Table 3"):
        assert heading in report
    results = json.loads((quick_demo / "results.json").read_text())
    assert list(results["methods"]) == list(METHODS)
    # Table 1 has one row per method, each with the usage its decision files give
    rows = _table_rows(report, "## Table 1")
    assert [row[0] for row in rows] == list(METHODS)
    for row, name in zip(rows, METHODS, strict=True):
        assert float(row[6].split(" ± ")[0]) == pytest.approx(
            _usage(quick_demo, results, name), abs=0.051
        )
    assert results["seeds"] == list(range(SCALES["quick"].seeds))
    plots = list(_leaves(results["plots"]))
    assert plots
    for path in plots:
        assert (quick_demo / path).stat().st_size > 0
        assert path in report
    marker = json.loads((quick_demo / MARKER).read_text())
    assert marker["done"] and marker["timings"]["total"] > 0
    # the goals are judged on the same figures as the tables, and written into the report
    goals = {g["goal"]: g for g in results["goals"]}
    full, imu = (results["methods"][m]["mean"]["t_rel"] for m in ("full", "imu-only"))
    expected = None if full is None or not imu else full / imu <= 0.6  # toy drives may be <100 m
    assert goals["full ≤ 0.6× imu-only"]["met"] == expected
    assert "### The demo's goals" in report
    assert all(g["goal"] in report for g in results["goals"])


@pytest.mark.slow
def test_quick_demo_numbers_are_consistent(quick_demo):
    results = json.loads((quick_demo / "results.json").read_text())
    methods = results["methods"]
    assert methods["full"]["mean"]["usage"] == pytest.approx(100.0)
    # the baselines were trained at the adaptive run's usage and join its Table 3 group
    for name in ("random", "regular"):
        assert methods[name]["matched_to"]["method"] == "adaptive"
    # a reported usage is the mean of the decisions the runs wrote
    for name, entry in methods.items():
        assert entry["mean"]["usage"] == pytest.approx(_usage(quick_demo, results, name), abs=1e-6)
    # every frame costs the rest of the model; vision adds the encoder on the frames that use it
    gflops = {name: m["mean"]["gflops"] for name, m in methods.items()}
    # (the adaptive run also pays for its policy, so at toy scale, where it may use vision on
    # every frame, it can cost a hair more than full)
    assert gflops["full"] == max(v for k, v in gflops.items() if k != "adaptive")
    assert gflops["imu-only"] == min(gflops.values())


def test_demo_refuses_a_foreign_folder(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("keep me")
    assert main(["demo", "--quick", "--out", str(tmp_path)]) == 2
    assert main(["demo", "--quick", "--out", str(tmp_path), "--force"]) == 2
    assert (tmp_path / "mine.txt").read_text() == "keep me"
    err = capsys.readouterr().err
    assert "not empty" in err and "not a vsvio demo folder" in err


def test_the_adaptive_run_in_the_usage_band_is_kept():
    from pathlib import Path

    from vsvio.recipes.variants import Variant, pick_adaptive

    def runs(*usages):
        return {f"a{i}": Variant(Path("x"), "learned", 0.1 * i, u) for i, u in enumerate(usages)}

    assert pick_adaptive(runs(60.0, 31.0, 18.0)) == "a1"  # both inside: nearer 25 %
    assert pick_adaptive(runs(60.0, 12.0)) == "a1"  # none inside: nearest the middle
    assert pick_adaptive(runs(22.0)) == "a0"
    # a benchmark aiming at the paper's ~20 %: band 10–30 %, nearest its middle
    assert pick_adaptive(runs(50.6, 26.0, 17.0), (10.0, 30.0)) == "a2"


def test_demo_goals_are_judged_by_hand_worked_figures():
    from vsvio.recipes.demo import demo_goals, goal_lines

    def results(**t_rel):
        return {"methods": {k.replace("_", "-"): {"mean": {"t_rel": v}} for k, v in t_rel.items()}}

    # full 5 / imu 10 = 0.5 (≤ 0.6); adaptive 6 / full 5 = 1.2 (≤ 1.2, the limit itself);
    # adaptive 6 < random 7 but not < regular 6; 14 min ≤ 15
    goals = demo_goals(results(full=5.0, adaptive=6.0, random=7.0, regular=6.0, imu_only=10.0),
                       14 * 60)  # fmt: skip
    assert [g["met"] for g in goals] == [True, True, True, False, True]
    assert goals[0]["value"].startswith("0.50×")
    lines = goal_lines(goals)
    assert sum("**missed**" in line for line in lines) == 1
    assert any("docs/generalization.md" in line for line in lines)
    # a method that produced no score is "not measured", never met
    goals = demo_goals(results(full=None, adaptive=6.0, random=7.0, regular=8.0, imu_only=10.0),
                       16 * 60)  # fmt: skip
    assert [g["met"] for g in goals] == [None, None, True, True, False]


def test_method_list_with_sweep_scores_every_lambda_and_matches_the_kept_one():
    from pathlib import Path

    from vsvio.recipes.demo import method_list
    from vsvio.recipes.variants import Variant

    lam = {
        f"adaptive-{u:g}": Variant(Path(f"{u:g}.pt"), "learned", u, use)
        for u, use in ((3e-4, 50.0), (6e-4, 21.0), (1e-3, 9.0))
    }
    variants = {
        "adaptive": lam["adaptive-0.0006"],
        **lam,
        "full": Variant(Path("full.pt"), "full"),
        "random": Variant(Path("random.pt"), "random:0.21", val_usage=21.0),
        "regular": Variant(Path("regular.pt"), "regular:5", val_usage=21.0),
    }
    methods = {m[0]: m for m in method_list(variants, sweep=True)}
    assert set(methods) == {"full", *lam, "random", "regular", "imu-only"}
    assert methods["random"][3] == {"method": "adaptive-0.0006", "usage": 21.0}
    assert methods["imu-only"][1] == Path("0.0006.pt")
    plain = {m[0] for m in method_list(variants)}
    assert plain == {"full", "adaptive", "random", "regular", "imu-only"}


def test_the_demo_seed_moves_the_training_only(tmp_path):
    from vsvio.recipes.demo import demo_scale
    from vsvio.recipes.variants import run_config

    assert demo_scale("standard") == SCALES["standard"]  # seed 0: the trainer's default
    seeded = demo_scale("standard", seed=3)
    # the drives are the same worlds, so demos of different seeds are paired on their data
    for field in ("train", "val", "test", "frames", "test_frames", "train_seed", "test_seed"):
        assert getattr(seeded, field) == getattr(SCALES["standard"], field)
    assert run_config(seeded, tmp_path, tmp_path / "cache", "cpu").train.seed == 3
    assert run_config(SCALES["standard"], tmp_path, tmp_path / "cache", "cpu").train.seed == 0


def test_demo_overrides_reach_every_training_run_after_the_scales_own(tmp_path):
    from vsvio.recipes.demo import demo_scale
    from vsvio.recipes.variants import run_config

    scale = demo_scale("standard", seed=2, overrides=("model.inertial_with_vision=false",))
    cfg = run_config(scale, tmp_path, tmp_path / "cache", "cpu")
    assert cfg.model.inertial_with_vision is False and cfg.train.seed == 2
    assert run_config(demo_scale("standard"), tmp_path, tmp_path, "cpu").model.inertial_with_vision
    # last, so an override beats the scale's own setting of the same key
    unscaled = demo_scale("standard", overrides=("model.rotation_residual_scale=0.5",))
    assert run_config(unscaled, tmp_path, tmp_path, "cpu").model.rotation_residual_scale == 0.5


def test_a_bad_demo_override_is_one_error_line_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["demo", "--quick", "--out", str(out), "--set", "model.nonexistent=1"]) == 2
    err = capsys.readouterr().err
    assert "model.nonexistent=1" in err and "unknown key" in err and "Traceback" not in err
    assert not out.exists()


def test_demo_refuses_a_negative_seed(tmp_path, capsys):
    assert main(["demo", "--quick", "--out", str(tmp_path / "d"), "--seed", "-1"]) == 2
    assert "--seed" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_the_demo_trains_the_gyro_correction_unscaled_unlike_the_preset(tmp_path):
    """E26: on the demo's 16 worlds scale 1.0 beat the preset's 0.01 on every seed."""
    from vsvio.config import load_config
    from vsvio.recipes.variants import run_config

    assert load_config("tiny").model.rotation_residual_scale == 0.01
    for scale in SCALES.values():
        cfg = run_config(scale, tmp_path, tmp_path / "cache", "cpu")
        assert cfg.model.rotation_residual_scale == 1.0
