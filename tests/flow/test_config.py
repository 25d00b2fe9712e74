"""The flow-pretraining config: presets, overrides validated in one place, unseen worlds."""

from __future__ import annotations

import pytest
import yaml

from vsvio.config import preset_names
from vsvio.errors import ConfigError
from vsvio.flow.config import FLOW_PRESETS, load_flow_config
from vsvio.flow.sets import split_sequences

from .conftest import write_flow_root


def test_presets_build_the_vio_encoder_of_their_model_preset():
    assert set(preset_names(FLOW_PRESETS)) == {"paper", "tiny"}
    tiny, paper = load_flow_config("tiny"), load_flow_config("paper")
    assert list(tiny.model.image_size) == [64, 208] and tiny.model.visual_width == 0.125
    assert list(paper.model.image_size) == [256, 512] and paper.model.visual_width == 1.0
    assert paper.model.visual_dropout == 0.0  # FlowNet-S trained without dropout
    assert list(tiny.train.loss_weights) == [0.005, 0.01, 0.02, 0.08, 0.32]
    assert tiny.train.div_flow == 20.0
    # the run presets of `vsvio train` do not list the flow presets
    assert "flow" not in preset_names()


def test_overrides_are_typed_and_validated():
    cfg = load_flow_config("tiny", ["train.epochs=3", "data.val_sequences=[05, 07]"])
    assert cfg.train.epochs == 3 and list(cfg.data.val_sequences) == ["05", "07"]
    for item, match in [
        ("train.epochs=0", "train.epochs"),
        ("train.loss_weights=[1, 2]", "5 weights"),
        ("data.augment.flip_prob=2", "flip_prob"),
        ("train.nope=1", "unknown key .nope. in train"),
        ("train.batch_size=many", "batch_size"),
        ("preset=paper", "--preset"),
    ]:
        with pytest.raises(ConfigError, match=match):
            load_flow_config("tiny", [item])
    with pytest.raises(ConfigError, match="unknown preset 'huge'"):
        load_flow_config("huge")


def test_validation_sequences_must_not_be_training_sequences():
    with pytest.raises(ConfigError, match="also training sequences"):
        load_flow_config("tiny", ["data.train_sequences=[00, 01]", "data.val_sequences=[01]"])


def test_default_split_keeps_validation_out_of_training(tmp_path):
    root = write_flow_root(tmp_path / "r", ["00", "01", "02"], frames=3)
    cfg = load_flow_config("tiny", [f"data.root={root}", "data.val_sequences=[02]"])
    assert split_sequences(cfg) == (root, ["00", "01"], None, ["02"])


def test_a_validation_root_with_a_training_world_is_refused(tmp_path):
    root = write_flow_root(tmp_path / "train", ["00", "01"], frames=3)
    val = write_flow_root(tmp_path / "val", ["00"], frames=3, seed=1)
    for folder, seeds in ((root, {"00": 11, "01": 12}), (val, {"00": 12})):
        records = {name: {"world_seed": s} for name, s in seeds.items()}
        (folder / "sim.yaml").write_text(yaml.safe_dump({"sequences": records}))
    cfg = load_flow_config("tiny", [f"data.root={root}", f"data.val_root={val}"])
    with pytest.raises(ConfigError, match="same world .* training sequence 01"):
        split_sequences(cfg)
    (val / "sim.yaml").write_text(yaml.safe_dump({"sequences": {"00": {"world_seed": 13}}}))
    assert split_sequences(cfg) == (root, ["00", "01"], val, ["00"])
