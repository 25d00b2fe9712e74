"""The run config: presets, --set overrides, validation, YAML round trip, `vsvio config show`."""

from __future__ import annotations

import math

import pytest
import yaml

from vsvio.cli import main
from vsvio.config import (
    apply_overrides,
    load_config,
    load_run_config,
    model_config,
    preset_names,
    to_dict,
    to_yaml,
)
from vsvio.errors import ConfigError
from vsvio.model import ModelConfig, preset_config


def test_paper_preset_is_the_papers_recipe():
    cfg = load_config("paper")
    stages = [(s.name, s.epochs, s.lr, s.selection, s.policy_trainable) for s in cfg.train.stages]
    assert stages == [
        ("warmup", 40, 5e-4, "random:0.5", False),
        ("joint", 40, 5e-5, "learned", True),
        ("finetune", 20, 1e-6, "learned", True),
    ]
    assert tuple(cfg.train.optimizer.betas) == (0.9, 0.999)
    assert cfg.train.optimizer.policy_lr_scale == 1.0
    assert cfg.train.batch_size == 16
    assert cfg.data.window == 11
    assert cfg.train.loss.usage_weight == 3e-5
    assert cfg.train.loss.angle_weight == 100.0
    assert (cfg.train.temperature.initial, cfg.train.temperature.decay) == (5.0, 0.05)
    assert model_config(cfg) == preset_config("paper")


def test_tiny_preset_has_the_same_structure_at_small_size():
    paper, tiny = load_config("paper"), load_config("tiny")
    shape = [(s.name, s.selection, s.policy_trainable) for s in paper.train.stages]
    assert [(s.name, s.selection, s.policy_trainable) for s in tiny.train.stages] == shape
    assert sum(s.epochs for s in tiny.train.stages) <= 10
    assert isinstance(model_config(tiny), ModelConfig)
    assert model_config(tiny) == preset_config("tiny")
    assert set(preset_names()) >= {"paper", "tiny"}


def test_overrides_by_index_name_and_section():
    cfg = load_config(
        "tiny",
        [
            "train.stages.0.epochs=2",
            "train.stages.joint.lr=0.01",
            "model.v_dim=48",
            "data.train_sequences=[03, '04']",
            "data.val_sequences=05",
            "train.selection_override=regular:3",
        ],
    )
    assert cfg.train.stages[0].epochs == 2
    assert cfg.train.stages[1].lr == 0.01
    assert model_config(cfg).v_dim == 48
    assert list(cfg.data.train_sequences) == ["03", "04"]
    assert list(cfg.data.val_sequences) == ["05"]
    assert cfg.train.selection_override == "regular:3"
    assert load_config("tiny", ["data.imu_frame=vehicle"]).data.imu_frame == "vehicle"
    assert cfg.data.imu_frame == "imu"  # the IMU as stored, by default


@pytest.mark.parametrize(
    ("item", "needle"),
    [
        ("model.nope=1", "unknown key 'nope' in model ("),
        ("train.nope=1", "unknown key 'nope' in train ("),
        # what the user typed, and the near key
        (
            "train.stages.warmup.epoch=3",
            "'epoch' in train.stages.warmup; did you mean 'train.stages.warmup.epochs'?",
        ),
        ("train.batchsize=4", "did you mean 'train.batch_size'?"),
        ("trian.seed=1", "unknown key 'trian' in the config; did you mean 'train'?"),
        ("train.stages.warmup.epochs=-1", "train.stages.warmup: epochs must be ≥ 0"),
        ("train.batch_size=abc", "Integer"),
        ("train.stages.missing.epochs=1", "no stage named 'missing'"),
        ("train.stages.0.lr=-1", "lr must be > 0"),
        ("model.fusion=avg", "expected one of"),
        ("train.selection_override=sometimes", "unknown selection"),
        ("train.selection_override=learned", "fixed strategy"),
        ("train.selection_override=oracle:0.2", "needs the ground truth and is evaluation-only"),
        ("train.stages.warmup.selection=oracle:0.2", "evaluation-only"),
        ("train.amp=fp8", "amp"),
        ("data.dataset=nuscenes", "unknown dataset"),
        ("data.imu_frame=sideways", "expected imu or vehicle"),
        ("train.burn_in=10", "train.burn_in: must be in [0, data.window - 2] = [0, 9]"),
        ("train.burn_in=-1", "train.burn_in"),
        ("train.ema_decay=1.0", "train.ema_decay: must be in (0, 1) or null"),
        ("train.ema_start=-1", "train.ema_start: must be ≥ 0"),
        ("train.batch_size", "expected KEY=VALUE"),
    ],
)
def test_bad_overrides_raise_config_error(item, needle):
    with pytest.raises(ConfigError, match=None) as info:
        load_config("tiny", [item])
    assert needle in str(info.value)


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("train.batch_size", "0", "must be ≥ 1, got 0"),
        ("train.val_every", "0", "must be ≥ 1, got 0"),
        ("train.log_every", "0", "must be ≥ 1, got 0"),
        ("train.max_steps_per_epoch", "0", "must be ≥ 1 or null, got 0"),
        ("train.threads", "0", "must be ≥ 1 or null, got 0"),
        ("train.grad_clip", "0", "must be > 0 or null, got 0.0"),
        ("train.device", "tpu", "expected cpu, cuda or cuda:N, got 'tpu'"),
        ("data.stride", "0", "must be ≥ 1, got 0"),
        ("data.workers", "-1", "must be ≥ 0, got -1"),
        ("betas", "[0.9, 1.0]", "must lie in [0, 1), got [0.9, 1.0]"),
    ],
)
def test_train_and_pretrain_flow_share_the_training_rules(key, value, problem):
    from vsvio.flow.config import load_flow_config

    for load, betas in ((load_config, "train.optimizer.betas"), (load_flow_config, "train.betas")):
        name = betas if key == "betas" else key
        with pytest.raises(ConfigError) as info:
            load("tiny", [f"{name}={value}"])
        assert str(info.value).endswith(f"with --set: {name}: {problem}"), str(info.value)


def test_unknown_preset_lists_choices():
    with pytest.raises(ConfigError, match="paper"):
        load_config("huge")


def test_yaml_file_preset_and_run_config_round_trip(tmp_path):
    cfg = load_config("tiny", ["train.seed=7", "data.root=/data/kitti"])
    path = tmp_path / "config.yaml"
    path.write_text(to_yaml(cfg))
    again = load_run_config(path)
    assert to_yaml(again) == to_yaml(cfg)
    as_preset = load_config(str(path))
    assert to_dict(as_preset) == to_dict(cfg)
    plain = to_dict(cfg)
    assert plain["train"]["amp"] == "off" and isinstance(plain["model"]["image_size"], list)


def test_bad_yaml_preset_names_the_file(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("train:\n  batch_size: [1, 2\n")
    with pytest.raises(ConfigError, match="mine.yaml"):
        load_config(str(path))
    path.write_text("train:\n  stages: 3\n")
    with pytest.raises(ConfigError, match="mine.yaml"):
        load_config(str(path))


def test_apply_overrides_in_place():
    cfg = load_config("tiny")
    apply_overrides(cfg, ["train.temperature.decay=0.1"])
    assert math.isclose(cfg.train.temperature.decay, 0.1)


def test_cli_config_show_prints_resolved_yaml(capsys):
    assert main(["config", "show", "paper", "--set", "train.batch_size=8"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    assert shown["train"]["batch_size"] == 8
    assert shown["train"]["stages"][1]["name"] == "joint"
    assert shown["model"]["image_size"] == [256, 512]


def test_cli_config_errors_are_one_line_exit_2(capsys):
    assert main(["config", "show", "tiny", "--set", "model.nope=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "model.nope" in err and "\n" not in err
    assert main(["config", "show", "tiny", "--set", "train.batch_size=abc"]) == 2


def test_named_schedules_chain_their_base_and_apply_as_overrides():
    from vsvio.recipes.schedules import schedule_overrides

    base, kitti = schedule_overrides("sim-models"), schedule_overrides("kitti-sim")
    assert kitti[: len(base)] == base  # the base schedule's overrides come first
    cfg = load_config("tiny", list(kitti))
    epochs = {s.name: s.epochs for s in cfg.train.stages}
    assert epochs == {"warmup": 4, "joint": 3, "finetune": 1}  # the later overrides win
    assert cfg.data.stride == 10 and cfg.train.threads == 1  # from the base
    with pytest.raises(ConfigError, match="unknown preset 'nope'"):
        schedule_overrides("nope")
