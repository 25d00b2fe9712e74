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
    from vsvio.model.selection import Learned, parse_selection

    assert {"full", "random", "regular"} <= set(manifest)
    lambdas = [n for n in manifest if n.startswith("adaptive-")]
    assert len(lambdas) >= 3, "the issue asks for three or more λ"
    assert set(manifest) == {"full", "random", "regular", *lambdas}
    for name, entry in manifest.items():
        assert {"file", "selection", "lambda"} <= set(entry), name
        parse_selection(entry["selection"])  # raises on a selection evaluate would refuse
        if name.startswith("adaptive-"):
            assert isinstance(parse_selection(entry["selection"]), Learned), name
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
