"""Shipped models: a name works wherever a checkpoint path does."""

from __future__ import annotations

import json

import pytest
import torch

from vsvio.errors import CheckpointError, EvaluationError
from vsvio.model import build_model, load_checkpoint, save_checkpoint, zoo
from vsvio.model.zoo import resolve_checkpoint, shipped_models


@pytest.fixture
def fake_zoo(tmp_path, monkeypatch):
    """A package folder with one tiny VIO model, as the recipe would write it."""
    folder = tmp_path / "pretrained"
    folder.mkdir()
    torch.manual_seed(3)
    model = build_model("tiny")
    save_checkpoint(folder / "sim-tiny-full.pt", model)
    manifest = {"models": {"sim-tiny-full": {"file": "sim-tiny-full.pt", "kind": "vio",
                                             "preset": "tiny", "selection": "full"}}}  # fmt: skip
    (folder / "manifest.json").write_text(json.dumps(manifest))
    monkeypatch.setattr(zoo, "_folder", lambda: folder)
    return folder, model


def test_name_resolves_and_loads_the_same_weights(fake_zoo, tmp_path, monkeypatch):
    folder, model = fake_zoo
    monkeypatch.chdir(tmp_path)  # no file called sim-tiny-full here
    assert resolve_checkpoint("sim-tiny-full") == folder / "sim-tiny-full.pt"
    loaded, _ = load_checkpoint("sim-tiny-full")
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value)
    from vsvio.inference import StreamingVIO

    assert StreamingVIO.from_checkpoint("sim-tiny-full", selection="full").model is not None
    assert shipped_models()["sim-tiny-full"].info["selection"] == "full"


def test_method_strings_accept_a_name(fake_zoo, tmp_path, monkeypatch):
    from vsvio.evaluate import normalize_methods

    monkeypatch.chdir(tmp_path)
    out = normalize_methods(["full=sim-tiny-full:full", "skip=sim-tiny-full:regular:4"])
    assert out["skip"][0] == fake_zoo[0] / "sim-tiny-full.pt"
    assert out["skip"][1] == "regular:4"
    with pytest.raises(EvaluationError, match="shipped models: sim-tiny-full"):
        normalize_methods(["x=sim-tiny-fll:full"])


def test_a_users_file_wins_over_a_shipped_name(fake_zoo, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sim-tiny-full").write_bytes(b"mine")
    assert resolve_checkpoint("sim-tiny-full").resolve() == tmp_path / "sim-tiny-full"


def test_folder_and_unknown_name_say_what_is_wrong(fake_zoo, tmp_path):
    with pytest.raises(CheckpointError, match="is a folder"):
        resolve_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="not found .shipped models: sim-tiny-full"):
        resolve_checkpoint(tmp_path / "nope.pt")


def test_every_installed_model_loads():
    """The models this install really ships (none before the recipe has run)."""
    from vsvio.model import load_flownet

    models = shipped_models()
    if not models:
        pytest.skip("this install ships no pretrained models")
    for name, shipped in models.items():
        if shipped.kind == "flownet":
            preset = shipped.info.get("preset", "tiny")
            report = load_flownet(name, build_model(preset))
            assert report.matched, name
        else:
            model, ckpt = load_checkpoint(name)
            assert list(model.config.image_size) == list(shipped.info["image_size"]), name


def test_models_table_shows_every_name_and_selection_whole(capsys):
    """`vsvio models` on an 80-column terminal: the names and selections a user copies into
    `NAME=CKPT:SELECTION` are printed whole, never cut with an ellipsis."""
    from vsvio.cli import main

    models = shipped_models()
    if not models:
        pytest.skip("this install ships no pretrained models")
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "…" not in out
    for name, shipped in models.items():
        assert name in out
        assert str(shipped.info.get("selection") or "") in out
