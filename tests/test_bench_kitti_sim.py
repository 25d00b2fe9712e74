"""The KITTI-motion benchmark's committed checkpoints (bench/kitti_sim/checkpoints/).

The manifest must name exactly the models the issue allows, each file must load as a VIO
model at the benchmark's resolution, and its selection must be one ``vsvio evaluate``
accepts. Skips cleanly before the recipe has committed anything.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CHECKPOINTS = REPO / "bench" / "kitti_sim" / "checkpoints"
MAX_BYTES = 30 * 2**20  # the limit for all checkpoints together


@pytest.fixture(scope="module")
def manifest() -> dict:
    path = CHECKPOINTS / "manifest.json"
    if not path.is_file():
        pytest.skip("bench/kitti_sim has no committed checkpoints yet")
    return json.loads(path.read_text())["models"]


def test_manifest_names_the_allowed_models_with_their_selection(manifest):
    from vsvio.model.selection import parse_selection

    assert {"full", "random", "regular"} <= set(manifest)
    adaptive = [n for n in manifest if n.startswith("adaptive-")]
    assert set(manifest) == {"full", "random", "regular", *adaptive}
    taught = [n for n in adaptive if n.startswith("adaptive-u")]
    if taught:  # the taught policy: one run at its target usage, no λ
        assert adaptive == taught == ["adaptive-u0.2"]
        assert manifest["adaptive-u0.2"]["lambda"] is None
        assert manifest["adaptive-u0.2"]["selection"] == "learned:fire"
    else:
        assert len(adaptive) >= 3, "a λ sweep has three or more λ"
    for name, entry in manifest.items():
        assert {"file", "selection", "lambda"} <= set(entry), name
        parse_selection(entry["selection"])  # raises on a selection evaluate would refuse
        if name.startswith("adaptive-"):
            assert parse_selection(entry["selection"]).uses_policy, name
        if name.startswith("adaptive-") and not taught:
            assert entry["lambda"] == pytest.approx(float(name.removeprefix("adaptive-")))
    assert manifest["full"]["selection"] == "full"
    assert re.fullmatch(r"random:0?\.\d+", manifest["random"]["selection"])
    assert re.fullmatch(r"regular:\d+", manifest["regular"]["selection"])


def test_every_checkpoint_loads_as_a_tiny_model_without_optimiser(manifest):
    import torch

    from vsvio.model import load_checkpoint

    total = 0
    for name, entry in manifest.items():
        path = CHECKPOINTS / entry["file"]
        total += path.stat().st_size
        model, ckpt = load_checkpoint(path)
        assert ckpt["preset"] == "tiny", name
        assert tuple(model.config.image_size) == (64, 208), name
        assert "optimizer" not in ckpt, name
        raw = torch.load(path, map_location="cpu", weights_only=True)
        assert raw["meta"].get("usage_weight") == entry["lambda"], name
    assert total <= MAX_BYTES


@pytest.fixture(scope="module")
def training_seeds():
    """bench/kitti_sim/training_seeds.py as a module (it imports the recipe beside it)."""
    import sys

    if not (REPO / "bench" / "kitti_sim" / "results" / "results.json").is_file():
        pytest.skip("bench/kitti_sim has no committed results yet")
    sys.path.insert(0, str(REPO / "bench" / "kitti_sim"))
    try:
        import training_seeds
    finally:
        sys.path.remove(str(REPO / "bench" / "kitti_sim"))
    return training_seeds


def _scaled(results: dict, method: str, factor: float) -> dict:
    """``results`` with ``method``'s mean t_rel multiplied by ``factor``."""
    import copy

    out = copy.deepcopy(results)
    out["methods"][method]["mean"]["t_rel"] *= factor
    return out


def test_training_seed_summary_reads_the_kept_run_and_its_ratios(training_seeds):
    results = json.loads((REPO / "bench" / "kitti_sim" / "results" / "results.json").read_text())
    kept = results["methods"]["random"]["matched_to"]["method"]
    t = {name: m["mean"]["t_rel"] for name, m in results["methods"].items()}
    row = training_seeds.summary(results)
    assert row["methods"]["adaptive"]["t_rel"] == t[kept]
    assert row["adaptive_over_full"] == pytest.approx(t[kept] / t["full"])
    assert row["gain_over_random"] == pytest.approx(1 - t[kept] / t["random"])
    assert row["gain_over_regular"] == pytest.approx(1 - t[kept] / t["regular"])


def test_training_seed_table_gives_each_seed_and_the_sample_spread(training_seeds):
    results = json.loads((REPO / "bench" / "kitti_sim" / "results" / "results.json").read_text())
    full = results["methods"]["full"]["mean"]["t_rel"]
    # three "seeds" whose full t_rel is x, 1.1x and 1.2x: mean 1.1x, sample std 0.1x
    per_seed = {s: training_seeds.summary(_scaled(results, "full", 1 + 0.1 * s)) for s in range(3)}
    table = training_seeds.spread_markdown(per_seed)
    row = next(line for line in table.splitlines() if line.startswith("| t_rel `full`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:4] == [f"{full * f:.2f}" for f in (1.0, 1.1, 1.2)]
    assert cells[4] == f"**{1.1 * full:.2f} ± {0.1 * full:.2f}**"


def test_committed_training_seeds_give_the_committed_spread_table(training_seeds):
    """--tabulate rebuilds results/training_seeds.md from results/seed<N>/ alone."""
    results_dir = REPO / "bench" / "kitti_sim" / "results"
    seeds = sorted(int(p.name[4:]) for p in results_dir.glob("seed*") if p.name[4:].isdigit())
    if not seeds:
        pytest.skip("no training seed besides the recipe's is committed")
    per_seed = {s: training_seeds.summary(training_seeds.committed_results(s)) for s in (0, *seeds)}
    assert (
        training_seeds.spread_markdown(per_seed) == (results_dir / "training_seeds.md").read_text()
    )


def test_the_paper_fusion_seeds_give_their_committed_table(training_seeds):
    """The recipe before its switch (2026-12-18 to 12-25, E29), kept in
    results/paper_fusion/: its table is its seeds' files."""
    out = REPO / "bench" / "kitti_sim" / "results" / "paper_fusion"
    per_seed = {
        s: training_seeds.summary(json.loads((out / f"seed{s}" / "results.json").read_text()))
        for s in (0, 1, 2)
    }
    assert training_seeds.spread_markdown(per_seed) == (out / "training_seeds.md").read_text()


def test_an_untrained_seed_is_a_clear_error(training_seeds):
    import typer

    with pytest.raises(typer.BadParameter, match="seed99/results.json: no committed results"):
        training_seeds.committed_results(99)


def test_the_switched_variants_table_is_the_committed_seeds(training_seeds):
    """bench/kitti_sim/experiments/switched.py --tabulate: the table from its seeds' files."""
    out = REPO / "bench" / "kitti_sim" / "results" / "switched"
    seeds = sorted(int(p.name[4:]) for p in out.glob("seed*") if p.name[4:].isdigit())
    if len(seeds) < 2:
        pytest.skip("fewer than two switched training seeds are committed")
    results = {s: json.loads((out / f"seed{s}" / "results.json").read_text()) for s in seeds}
    per_seed = {s: training_seeds.summary(r) for s, r in results.items()}
    assert training_seeds.spread_markdown(per_seed) == (out / "training_seeds.md").read_text()
    for s in seeds:  # every run of a seed was trained with the switch
        for config in (out / f"seed{s}" / "runs").glob("*/config.yaml"):
            assert "inertial_with_vision: false" in config.read_text(), config


@pytest.mark.parametrize("where", ["", "new_world"])
def test_the_matched_table_is_the_committed_seeds(where):
    """experiments/matched.py (E44; E45 on new worlds): each results/matched README.md is its
    seeds' files, and each seed's gains come from its own figures, regular's being the mean
    of its five phases."""
    import statistics
    import sys

    out = REPO / "bench" / "kitti_sim" / "results" / "matched" / where
    files = sorted(out.glob("seed*.json"))
    if not files:
        pytest.skip("no matched-usage seed is committed")
    experiments = str(REPO / "bench" / "kitti_sim" / "experiments")
    sys.path.insert(0, experiments)
    try:
        import matched
    finally:
        sys.path.remove(experiments)
    rows = [json.loads(f.read_text()) for f in files]
    assert matched.table(rows) in (out / "README.md").read_text()
    for r in rows:
        assert len(r["regular_phases"]) == matched.PHASES
        assert r["regular"]["t_rel"] == pytest.approx(statistics.mean(r["regular_phases"]))
        adaptive = r["adaptive_matched"]["t_rel"]
        assert r["gain_over_regular"] == pytest.approx(1 - adaptive / r["regular"]["t_rel"])
        assert r["gain_over_random"] == pytest.approx(1 - adaptive / r["random"]["t_rel"])
        assert r["adaptive_matched"]["usage"] == pytest.approx(matched.TARGET_USAGE, abs=0.5)
        assert r["adaptive_matched"]["selection"].startswith("learned:fire:")
