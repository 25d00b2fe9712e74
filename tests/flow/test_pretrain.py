"""`vsvio pretrain-flow` end to end at toy scale: learning, files, loading into VIO, resume."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from vsvio.cli import main
from vsvio.errors import CheckpointError
from vsvio.flow import load_flow_config, pretrain_flow
from vsvio.flow.network import ENCODER_LAYERS
from vsvio.flow.trainer import lr_at
from vsvio.model import build_model, load_checkpoint, load_flownet
from vsvio.train.runtime import StopFlag

from .conftest import write_flow_root


def sets(*items: str) -> list[str]:
    return [x for item in items for x in ("--set", item)]


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def history(run: Path) -> list[dict]:
    return torch.load(run / "last.pt", weights_only=True)["trainer"]["history"]


@pytest.fixture(scope="module")
def toy_run(flow_root, flow_val_root, tmp_path_factory) -> Path:
    """`vsvio pretrain-flow` on two toy worlds, scored on a third (4 epochs of 9 steps).

    No flip: the toy's motion has a non-zero mean that 36 steps can learn (see conftest);
    flips would make the mean zero and leave only the harder part, which takes hundreds.
    """
    run = tmp_path_factory.mktemp("flowrun") / "run"
    args = ["pretrain-flow", "--data", str(flow_root), "--val-data", str(flow_val_root)]
    items = sets("train.epochs=4", "data.augment.flip_prob=0")
    code = main([*args, "--out", str(run), "--no-progress", *items])
    assert code == 0
    return run


@pytest.mark.slow
def test_toy_run_learns_flow_and_reports_it(toy_run):
    assert {"config.yaml", "last.pt", "flownet.pt", "metrics.json", "train.log",
            "tensorboard"} <= {p.name for p in toy_run.iterdir()}  # fmt: skip
    epochs = history(toy_run)
    assert len(epochs) == 4
    assert epochs[-1]["loss"] < 0.6 * epochs[0]["loss"], [e["loss"] for e in epochs]
    last = epochs[-1]
    assert last["train_epe"] < 0.8 * last["train_zero_epe"]  # training pairs
    assert last["val_epe"] < 0.8 * last["val_zero_epe"]  # a world it never saw
    assert last["val_pairs"] == 39
    metrics = json.loads((toy_run / "metrics.json").read_text())
    assert metrics["val_pairs"] == 39 and metrics["train_pairs"] == 78
    assert [e["val_epe"] for e in metrics["epochs"]] == [e["val_epe"] for e in epochs]
    assert metrics["best_val_epe"] == min(e["val_epe"] for e in epochs)
    assert 0 <= last["val_outliers"] <= 1 and 0 <= last["val_zero_outliers"] <= 1
    saved = yaml.safe_load((toy_run / "config.yaml").read_text())
    assert saved["train"]["epochs"] == 4 and saved["model"]["visual_width"] == 0.125
    log = (toy_run / "train.log").read_text()
    assert log.count("vsvio.flow.trainer: epoch ") == 4 and "val EPE" in log

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(toy_run / "tensorboard"))
    events.Reload()
    assert {"train/loss", "train/train_epe", "val/epe", "val/zero_epe"} <= set(
        events.Tags()["scalars"]
    )


@pytest.fixture(scope="module")
def short_run(flow_root, tmp_path_factory) -> Path:
    """One step of pretraining: a flownet.pt to load, quickly."""
    run = tmp_path_factory.mktemp("short") / "run"
    items = ("train.epochs=1", "train.max_steps_per_epoch=1", "data.val_sequences=[01]",
             "data.val_stride=8")  # fmt: skip
    assert main(["pretrain-flow", "--data", str(flow_root), "--out", str(run),
                 "--no-progress", *sets(*items)]) == 0  # fmt: skip
    return run


def test_vsvio_train_starts_from_the_pretrained_encoder(short_run, flow_root, tmp_path):
    pretrained = weights(short_run / "flownet.pt")
    run = tmp_path / "vio"
    items = (
        f"train.flownet={short_run / 'flownet.pt'}",
        "train.stages.warmup.epochs=1",
        "train.stages.joint.epochs=0",
        "train.stages.finetune.epochs=0",
        "train.stages.warmup.lr=1e-30",  # one step that moves no weight
        "train.max_steps_per_epoch=1",
        "data.val_sequences=[]",
        "data.stride=20",
        "train.batch_size=2",
    )
    args = ["train", "--data", str(flow_root), "--train-seqs", "00", "--out", str(run)]
    assert main([*args, "--no-progress", *sets(*items)]) == 0
    model, _ = load_checkpoint(run / "last.pt")
    encoder = model.visual_encoder.state_dict()
    learned = [
        k
        for k in pretrained
        if k.split(".")[0] in ENCODER_LAYERS and k.endswith(("0.weight", "1.weight", "1.bias"))
    ]
    assert any(k.startswith("conv6") for k in learned) and len(learned) == 27
    for key in learned:  # conv and BN affine weights (BN running statistics moved one step)
        torch.testing.assert_close(encoder[key], pretrained[key], rtol=0, atol=1e-20, msg=key)
    assert "initialised from" in (run / "train.log").read_text()


def test_the_pretrained_encoder_fits_only_its_own_width(short_run, tmp_path):
    report = load_flownet(short_run / "flownet.pt", build_model("tiny"))
    assert len(report.matched) == 54 and all("deconv" not in k for k in report.matched)
    with pytest.raises(CheckpointError) as info:
        load_flownet(short_run / "flownet.pt", build_model("paper"))
    message = str(info.value)
    assert "\n" not in message and "preset tiny, visual_width 0.125" in message
    assert "visual_width 1)" in message
    with pytest.raises(CheckpointError, match="not a VIO model.*train.flownet="):
        load_checkpoint(short_run / "last.pt")


class StopAfter(StopFlag):
    """Raised on the ``n+1``-th poll: the loop polls once per step and once per epoch end."""

    def __init__(self, polls: int) -> None:
        super().__init__()
        self.left = polls

    def __bool__(self) -> bool:
        self.left -= 1
        return self.left < 0


RESUME = ["train.epochs=3", "train.max_steps_per_epoch=4", "train.batch_size=4",
          "data.val_sequences=[01]", "data.val_stride=8"]  # fmt: skip


@pytest.fixture(scope="module")
def reference_run(flow_root, tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("ref") / "run"
    pretrain_flow(load_flow_config("tiny", [f"data.root={flow_root}", *RESUME]), run)
    return run


@pytest.mark.slow
@pytest.mark.parametrize("polls", [6, 4], ids=["mid-epoch", "epoch-end"])
def test_resume_after_an_interruption_equals_an_uninterrupted_run(
    polls, reference_run, flow_root, tmp_path
):
    run = tmp_path / "run"
    cfg = load_flow_config("tiny", [f"data.root={flow_root}", *RESUME])
    stopped = pretrain_flow(cfg, run, stop=StopAfter(polls))
    assert stopped.interrupted
    state = torch.load(run / "last.pt", weights_only=True)["trainer"]
    assert (state["epoch"], state["step_in_epoch"]) == ((1, 2) if polls == 6 else (1, 0))
    assert main(["pretrain-flow", "--resume", str(run), "--no-progress"]) == 0
    for name in ("flownet.pt", "last.pt"):
        ours, theirs = weights(run / name), weights(reference_run / name)
        assert ours.keys() == theirs.keys()
        for key in ours:
            assert torch.equal(ours[key], theirs[key]), (name, key)
    for a, b in zip(history(run), history(reference_run), strict=True):
        assert {k: v for k, v in a.items() if "second" not in k and "per_s" not in k} == {
            k: v for k, v in b.items() if "second" not in k and "per_s" not in k
        }


def test_bad_input_is_one_line_and_exit_2(flow_root, tmp_path, capsys):
    noflow = write_flow_root(tmp_path / "noflow", ["00"], frames=5, flow=False)
    cases = [
        (["--data", str(noflow), "--out", str(tmp_path / "a")], "flow_2: no optical flow"),
        (["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "b")], "does not exist"),
        (["--data", str(flow_root), "--out", str(tmp_path / "c"), "--preset", "huge"],
         "unknown preset 'huge'"),
        (["--data", str(flow_root)], "give --out"),
        (["--resume", str(tmp_path)], "nothing to resume"),
        (["--data", str(flow_root), "--out", str(tmp_path / "d"), "--val-data", str(flow_root)],
         "unseen worlds"),
        (["--data", str(flow_root), "--out", str(tmp_path / "e"), *sets("train.batch_size=999")],
         "fewer than one batch"),
    ]  # fmt: skip
    for args, expected in cases:
        assert main(["pretrain-flow", *args, "--no-progress"]) == 2, args
        errors = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
        assert len(errors) == 1 and expected in errors[0], (args, errors)
    # nothing half-written: a run that cannot start leaves no folder
    assert not any((tmp_path / name).exists() for name in "abcde")


def test_resume_refuses_new_settings(short_run, capsys):
    assert main(["pretrain-flow", "--resume", str(short_run), *sets("train.epochs=9")]) == 2
    assert "continues the run as saved" in capsys.readouterr().err


def test_step_schedule():
    assert [lr_at(e, 1.0, [3, 5], 0.5) for e in range(6)] == [1, 1, 0.5, 0.5, 0.25, 0.25]
