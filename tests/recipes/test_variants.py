"""The recipes' four variants under the taught policy: one shared warm-up run, then every
variant (full modality too) continued from it on the burn-in windows; full modality with
overrides of its own from a warm-up of its own, and the others reconfigured after training."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest
import torch
import yaml

from vsvio.errors import DemoError
from vsvio.model import load_checkpoint
from vsvio.model.selection import matched_selections
from vsvio.recipes.demo import SCALES, simulate_drives
from vsvio.recipes.schedules import schedule_overrides
from vsvio.recipes.variants import run_config, train_variants
from vsvio.train.stages import inference_selection

SWITCH = "model.inertial_with_vision=false"


def test_the_taught_schedule_decides_by_fire_and_lambda_runs_by_bernoulli(tmp_path):
    scale = SCALES["quick"]
    taught = run_config(scale, tmp_path, tmp_path, "cpu", schedule_overrides("taught-policy"))
    assert inference_selection(taught.train) == "learned:fire"
    assert taught.train.loss.policy_target == "gain"
    assert taught.model.policy_standardize and taught.model.policy_detach_inertial
    lam = replace(scale, train_overrides=schedule_overrides("demo-quick"))  # λ, no teacher
    assert inference_selection(run_config(lam, tmp_path, tmp_path, "cpu").train) == "learned"


@pytest.mark.slow
def test_taught_variants_continue_one_warmup_on_burn_in_windows(tmp_path):
    quick = SCALES["quick"]
    scale = replace(
        quick,
        train_overrides=(*quick.train_overrides, *schedule_overrides("taught-policy")),
        after_warmup=("data.window=13", "train.burn_in=4"),  # the burn-in schedule, shorter
        full_overrides=(SWITCH,),
        reconfigure_reduced=(SWITCH,),
    )
    data, runs = tmp_path / "data", tmp_path / "runs"
    simulate_drives(scale, data)
    variants = train_variants(scale, data, tmp_path / "cache", runs, flownet="sim-tiny-flownet")

    assert set(variants) == {"adaptive", "adaptive-u0.2", "full", "random", "regular"}
    assert variants["adaptive"].checkpoint == runs / "adaptive-u0.2" / "reconfigured.pt"
    assert variants["adaptive"].selection == "learned:fire"
    assert variants["adaptive"].usage_weight is None  # λ plays no part under the teacher
    warmup_run = yaml.safe_load((runs / "warmup" / "config.yaml").read_text())
    assert warmup_run["data"]["window"] == 11 and warmup_run["train"]["burn_in"] == 0
    assert [s["epochs"] for s in warmup_run["train"]["stages"][1:]] == [0, 0]
    full_warmup = yaml.safe_load((runs / "warmup-full" / "config.yaml").read_text())
    assert not full_warmup["model"]["inertial_with_vision"]
    assert warmup_run["model"]["inertial_with_vision"]  # the paper's fusion
    for name in ("adaptive-u0.2", "full", "random", "regular"):
        run = yaml.safe_load((runs / name / "config.yaml").read_text())
        assert (run["data"]["window"], run["train"]["burn_in"]) == (13, 4), name
        assert run["model"]["inertial_with_vision"] == (name != "full"), name
        warmup = runs / ("warmup-full" if name == "full" else "warmup") / "warmup.pt"
        assert f"starting from {warmup}" in (runs / name / "train.log").read_text(), name
        later = {s["name"]: s["selection"] for s in run["train"]["stages"][1:]}
        expected = {"adaptive-u0.2": "learned", "full": "full"}.get(name, variants[name].selection)
        assert set(later.values()) == {expected}, name
    # the reduced-usage variants: the trained weights, switched after training
    assert variants["full"].checkpoint == runs / "full" / "last.pt"
    for name in ("adaptive", "random", "regular"):
        switched, _ = load_checkpoint(variants[name].checkpoint)
        trained, _ = load_checkpoint(variants[name].checkpoint.with_name("last.pt"))
        assert not switched.config.inertial_with_vision and trained.config.inertial_with_vision
        for key, value in trained.state_dict().items():
            assert torch.equal(value, switched.state_dict()[key]), (name, key)
    # the baselines are trained at the teacher's target usage
    usage = 20.0
    assert variants["random"].selection == matched_selections(usage)["random"]
    assert variants["regular"].selection == matched_selections(usage)["regular"]
    # a second process's share of the runs: the complete ones are found, nothing retrained
    logs = {name: (runs / name / "train.log").read_text() for name in ("full", "regular")}
    again = train_variants(
        scale, data, tmp_path / "cache", runs, flownet="sim-tiny-flownet", only=["regular", "full"]
    )
    assert set(again) == {"full", "regular"}
    assert again["regular"] == variants["regular"] and again["full"] == variants["full"]
    for name, log in logs.items():
        assert (runs / name / "train.log").read_text().startswith(log)
        added = (runs / name / "train.log").read_text()[len(log) :]
        assert not re.search(r"epoch \d+/\d+ \[", added), name  # no epoch trained again


def test_only_refuses_an_unknown_variant_and_baselines_without_their_usage(tmp_path):
    # λ runs, no teacher: the baselines are trained at the adaptive runs' usage
    quick = replace(SCALES["quick"], train_overrides=schedule_overrides("demo-quick"))
    with pytest.raises(DemoError, match="no variant \\['fast'\\]"):
        train_variants(quick, tmp_path, tmp_path, tmp_path / "runs", only=["fast"])
    with pytest.raises(DemoError, match="need the adaptive run"):
        train_variants(quick, tmp_path, tmp_path, tmp_path / "runs", only=["random"])
    assert not (tmp_path / "runs").exists()
