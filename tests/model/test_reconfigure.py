"""``vsvio reconfigure``: a trained model with weightless options changed, weights kept."""

from __future__ import annotations

import pytest
import torch

from vsvio.cli import main
from vsvio.errors import CheckpointError
from vsvio.model import load_checkpoint, save_checkpoint
from vsvio.model.reconfigure import reconfigure_checkpoint

from .conftest import small_model, window


@pytest.fixture
def trained(tmp_path):
    path = tmp_path / "trained.pt"
    save_checkpoint(path, small_model(seed=3), extra={"run_config": {"train": {"seed": 3}}},
                    meta={"selection": "regular:3"})  # fmt: skip
    return path


def test_the_switched_copy_keeps_the_weights_and_computes_as_a_model_built_switched(trained):
    out = reconfigure_checkpoint(trained, trained.parent / "switched.pt",
                                 ["model.inertial_with_vision=false"])  # fmt: skip
    model, ckpt = load_checkpoint(out)
    original, before = load_checkpoint(trained)
    assert model.config.inertial_with_vision is False
    assert model.config.replace(inertial_with_vision=True) == original.config
    assert all(torch.equal(v, before["state_dict"][k]) for k, v in ckpt["state_dict"].items())
    assert ckpt["run_config"] == before["run_config"] and ckpt["meta"]["selection"] == "regular:3"
    assert ckpt["meta"]["reconfigured"]["set"] == ["model.inertial_with_vision=false"]
    built = small_model(seed=3, inertial_with_vision=False)  # the same seed: the same weights
    images, imu = window(1, 6, seed=1)
    with torch.no_grad():
        got = model(images, imu, "regular:3").poses
        torch.testing.assert_close(got, built(images, imu, "regular:3").poses)
        assert (got - original(images, imu, "regular:3").poses).abs().max() > 1e-5


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("model.v_dim=32", "changes the model's parameters"),
        ("train.seed=1", "write model.OPTION=VALUE"),
        ("model.bogus=1", "unknown key 'bogus' in model"),
        ("model.inertial_with_vision=maybe", "inertial_with_vision"),
    ],
)
def test_what_cannot_be_switched_is_refused_naming_the_file(trained, override, message):
    out = trained.parent / "out.pt"
    with pytest.raises(CheckpointError, match=message) as info:
        reconfigure_checkpoint(trained, out, [override])
    assert str(trained) in str(info.value)
    assert not out.exists()


def test_the_command_writes_the_copy_and_refuses_to_overwrite(trained, capsys):
    out = trained.parent / "switched.pt"
    argv = ["reconfigure", str(trained), "--set", "model.inertial_with_vision=false",
            "--out", str(out)]  # fmt: skip
    assert main(argv) == 0 and out.is_file()
    capsys.readouterr()  # the first run's log lines
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
