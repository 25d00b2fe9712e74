"""Converters against the published layouts (synthetic weights, each tensor its own constant)."""

from __future__ import annotations

import pytest
import torch

from helpers.layouts import read_layout, synthetic
from vsvio.cli import main
from vsvio.errors import CheckpointError
from vsvio.model import build_model, convert_original, load_checkpoint, load_flownet
from vsvio.model.import_original import ORIGINAL_PREFIXES
from vsvio.model.visual import VisualEncoder


def vsvio_key(key: str) -> str:
    for old, new in ORIGINAL_PREFIXES:
        if key.startswith(old):
            return new + key[len(old) :]
    raise AssertionError(key)


@pytest.fixture(scope="module")
def original_layout(shared_data):
    return read_layout(shared_data / "layouts" / "visual_selective_vio_checkpoint.txt")


@pytest.fixture(scope="module")
def paper_model():
    return build_model("paper")


def test_layout_is_complete(original_layout, paper_model):
    assert len(original_layout) == len(paper_model.state_dict())


def test_original_checkpoint_round_trip(original_layout, paper_model, tmp_path, capsys):
    state = synthetic(original_layout)
    source = tmp_path / "vf_512_if_256_3e-05.model"
    torch.save(state, source)
    out = tmp_path / "paper.pt"
    assert main(["import-original", str(source), "--out", str(out)]) == 0
    assert "paper preset" in capsys.readouterr().out
    del state
    model, ckpt = load_checkpoint(out)
    assert ckpt["preset"] == "paper" and ckpt["meta"]["source"] == str(source)
    loaded = model.state_dict()
    for i, key in enumerate(original_layout):
        value = loaded[vsvio_key(key)]
        assert torch.all(value == i + 1), key
    # spot checks in the destination modules (LSTM naming, policy order, heads)
    keys = list(original_layout)
    index = {k: keys.index(k) + 1 for k in keys}
    assert torch.all(model.pose_net.rnn.weight_hh_l1 == index["Pose_net.rnn.weight_hh_l1"])
    assert torch.all(model.pose_net.regressor[2].bias == index["Pose_net.regressor.2.bias"])
    assert torch.all(model.policy.net[6].weight == index["Policy_net.net.6.weight"])
    assert torch.all(model.policy.net[2].running_var == index["Policy_net.net.2.running_var"])
    assert torch.all(
        model.inertial_encoder.encoder_conv[8].weight
        == index["Feature_net.inertial_encoder.encoder_conv.8.weight"]
    )
    assert torch.all(model.visual_encoder.conv3_1[1].bias == index["Feature_net.conv3_1.1.bias"])
    assert torch.all(
        model.visual_encoder.visual_head.weight == index["Feature_net.visual_head.weight"]
    )


def test_original_policy_order_is_kept(original_layout, paper_model):
    """Index 0 of the original's logits means "use vision"; vsvio keeps it, so no row swap."""
    state = {k: torch.zeros(s, dtype=d) for k, (s, d) in original_layout.items()}
    state["Policy_net.net.6.bias"] = torch.tensor([3.0, -3.0])
    converted = convert_original(state, paper_model)
    assert converted["policy.net.6.bias"].tolist() == [3.0, -3.0]


def test_original_mismatches_are_refused(original_layout, paper_model):
    state = {k: torch.zeros(s, dtype=d) for k, (s, d) in original_layout.items()}
    bad = dict(state)
    bad["Pose_net.rnn.weight_ih_l0"] = torch.zeros(4096, 700)
    with pytest.raises(CheckpointError, match=r"Pose_net\.rnn\.weight_ih_l0: \[4096, 700\] in the "
                       r"file, the model needs \[4096, 768\]"):  # fmt: skip
        convert_original(bad, paper_model, "x.model")
    extra = dict(state)
    extra["Pose_net.fuse.net.weight"] = torch.zeros(3)
    with pytest.raises(CheckpointError, match="unexpected keys: Pose_net.fuse.net.weight"):
        convert_original(extra, paper_model)
    missing = dict(state)
    del missing["Policy_net.net.0.weight"]
    with pytest.raises(CheckpointError, match=r"missing keys \(vsvio names\): policy\.net\.0"):
        convert_original(missing, paper_model)


@pytest.fixture(scope="module")
def flownet_layout(shared_data):
    return read_layout(shared_data / "layouts" / "flownets_bn_checkpoint.txt")


@pytest.mark.parametrize("with_counters", [False, True])
def test_flownet_import(flownet_layout, tmp_path, with_counters):
    layout = {k: v for k, v in flownet_layout.items()
              if with_counters or not k.endswith("num_batches_tracked")}  # fmt: skip
    state = synthetic(layout)
    path = tmp_path / "flownets_bn_EPE2.459.pth.tar"
    torch.save({"epoch": 300, "arch": "flownets_bn", "state_dict": state, "best_EPE": 2.459,
                "div_flow": 20}, path)  # fmt: skip
    encoder = VisualEncoder((64, 128), width=1.0, v_dim=32)
    report = load_flownet(path, encoder)
    encoder_prefixes = ("conv1.", "conv2.", "conv3.", "conv3_1.", "conv4.", "conv4_1.", "conv5.",
                        "conv5_1.", "conv6.")  # fmt: skip
    expected = sorted(k for k in layout if k.startswith(encoder_prefixes))
    assert report.matched == expected
    assert str(report).startswith(f"{len(expected)} keys matched") and "tensor" not in repr(report)
    assert "conv6_1.0.weight" in report.ignored and "deconv5.0.weight" in report.ignored
    assert "visual_head.weight" in report.missing
    assert ("conv1.1.num_batches_tracked" in report.missing) != with_counters
    loaded = encoder.state_dict()
    keys = list(layout)
    for key in expected:
        assert torch.all(loaded[key] == keys.index(key) + 1), key
    assert torch.all(encoder.conv6[0].weight == keys.index("conv6.0.weight") + 1)


def test_flownet_width_mismatch_and_unsafe_file(flownet_layout, tmp_path, capsys):
    state = synthetic({k: v for k, v in flownet_layout.items() if k.startswith("conv1.")})
    path = tmp_path / "flownet.pth.tar"
    torch.save({"state_dict": state}, path)
    narrow = build_model("tiny", image_size=(32, 64))
    with pytest.raises(CheckpointError, match=r"conv1\.0\.weight: \[64, 6, 7, 7\] in the file"):
        load_flownet(path, narrow)
    argv = ["import-flownet", str(path), "--out", str(tmp_path / "t.pt"), "--preset", "tiny"]
    assert main(argv) == 2
    assert "visual_width 1" in capsys.readouterr().err

    class Custom:
        def __reduce__(self):  # what a malicious pickle does: call a function at load time
            return (print, ("code ran",))

    unsafe = tmp_path / "pickled.pth.tar"
    torch.save({"state_dict": state, "arch": Custom()}, unsafe)
    with pytest.raises(CheckpointError, match=r"pickled\.pth\.tar: refused .* re-save its tensors"):
        load_flownet(unsafe)
    none = tmp_path / "other.pth.tar"
    torch.save({"state_dict": {"decoder.weight": torch.zeros(2)}}, none)
    with pytest.raises(CheckpointError, match="no FlowNet-S encoder keys"):
        load_flownet(none)
