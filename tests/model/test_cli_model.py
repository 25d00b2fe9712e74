"""``vsvio info``: parameters and per-part FLOPs from a preset or a checkpoint."""

from __future__ import annotations

import json

import pytest

from vsvio.cli import main
from vsvio.model import save_checkpoint


def test_info_paper_prints_params_and_flops(capsys):
    assert main(["info", "--preset", "paper"]) == 0
    out = capsys.readouterr().out
    assert "48,454,376" in out  # parameters
    for part in ("visual_encoder", "inertial_encoder", "pose_lstm", "policy", "regressor"):
        assert part in out
    assert "15.5273" in out  # encoder GFLOPs per step (= 2 x 7.75 GMAC + head)
    assert "usage=0.2: 3.142" in out


def test_info_json_from_checkpoint(make_model, tmp_path, capsys):
    path = save_checkpoint(tmp_path / "m.pt", make_model(), meta={"note": "hello"})
    assert main(["info", "--checkpoint", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["preset"] == "tiny" and data["model_config"]["image_size"] == [32, 64]
    assert data["meta"]["note"] == "hello"
    parts = data["gflops_per_step"]
    assert parts["total"] == pytest.approx(sum(v for k, v in parts.items() if k != "total"))
    assert data["parameters"]["total"] == sum(
        v for k, v in data["parameters"].items() if k != "total"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["info"], "exactly one of --preset"),
        (["info", "--preset", "huge"], "unknown model preset 'huge'"),
        (["info", "--checkpoint", "nowhere.pt"], "nowhere.pt: checkpoint file not found"),
        (
            ["import-original", "nowhere.model", "--out", "x.pt"],
            "nowhere.model: checkpoint file not found",
        ),
    ],
)
def test_info_errors_are_one_line(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err
