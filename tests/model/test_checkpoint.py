"""Checkpoints: round trip, extra keys kept, unsafe and foreign files refused clearly."""

from __future__ import annotations

import collections

import pytest
import torch

from vsvio.errors import CheckpointError
from vsvio.model import load_checkpoint, save_checkpoint
from vsvio.model.checkpoint import FORMAT


class Payload:
    """A class that a pickle would have to import (and could run code from)."""

    def __reduce__(self):
        return (print, ("this would run at load time",))


def test_round_trip_keeps_weights_config_and_extras(make_model, make_window, tmp_path):
    model = make_model(seed=3, fusion="soft")
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    images, imu = make_window(2, 3)
    model.train()
    model(images, imu, "full").poses.sum().backward()
    opt.step()
    model.eval()
    extra = {
        "optimizer": opt.state_dict(),
        "trainer": {"stage": "joint", "epoch": 3, "step": 120, "rng": torch.get_rng_state()},
        "run_config": {"model": {"preset": "tiny"}, "train": {"lr": [1e-3, 1e-4]}},
    }
    path = save_checkpoint(tmp_path / "run" / "last.pt", model, extra=extra, meta={"note": "x"})
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temp files left

    loaded, ckpt = load_checkpoint(path)
    assert ckpt["format"] == FORMAT and ckpt["version"] == 1 and ckpt["preset"] == "tiny"
    assert ckpt["meta"]["note"] == "x" and "vsvio_version" in ckpt["meta"]
    assert ckpt["trainer"]["step"] == 120 and ckpt["run_config"] == extra["run_config"]
    assert ckpt["optimizer"]["param_groups"][0]["lr"] == 1e-3
    assert loaded.config == model.config and not loaded.training
    with torch.no_grad():
        a = model(images, imu, "regular:2").poses
        b = loaded(images, imu, "regular:2").poses
    assert torch.equal(a, b)


def test_pickled_code_is_refused(model, tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "version": 1, "payload": Payload()}, path)
    with pytest.raises(CheckpointError, match=r"evil\.pt: refused to load: the file carries"):
        load_checkpoint(path)


def test_foreign_files_are_named(model, tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("hello")
    with pytest.raises(CheckpointError, match=r"notes\.pt: not a PyTorch checkpoint"):
        load_checkpoint(text)
    plain = tmp_path / "plain.pt"
    torch.save(collections.OrderedDict(w=torch.zeros(2)), plain)
    with pytest.raises(CheckpointError, match=r"plain\.pt: not a vsvio checkpoint"):
        load_checkpoint(plain)
    original = tmp_path / "orig.model"
    torch.save({"Feature_net.conv1.0.weight": torch.zeros(1)}, original)
    with pytest.raises(CheckpointError, match="import-original"):
        load_checkpoint(original)
    with pytest.raises(CheckpointError, match=r"missing\.pt: checkpoint file not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_weights_that_do_not_fit_are_refused(model, tmp_path):
    path = save_checkpoint(tmp_path / "a.pt", model)
    ckpt = torch.load(path, weights_only=True)
    ckpt["model_config"]["v_dim"] = 80
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match=r"a\.pt: weights do not fit its model config"):
        load_checkpoint(path)
    ckpt["model_config"]["colour"] = "red"
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match="bad model_config"):
        load_checkpoint(path)


def test_extra_keys_cannot_overwrite_the_model(model, tmp_path):
    with pytest.raises(CheckpointError, match="overwrite"):
        save_checkpoint(tmp_path / "a.pt", model, extra={"state_dict": {}})
