"""FlowNet-S: the VIO encoder's layers, FlowNet names, odd input sizes, full-resolution output."""

from __future__ import annotations

import pytest
import torch

from vsvio.flow.network import ENCODER_LAYERS, FLOW_STRIDES, FlowNetS
from vsvio.model import build_model, load_flownet
from vsvio.model.config import preset_config


def encoder_weights(net: FlowNetS) -> dict[str, torch.Tensor]:
    """The encoder's part of the network's weights (FlowNet names)."""
    return {k: v for k, v in net.state_dict().items() if k.split(".", 1)[0] in ENCODER_LAYERS}


def test_encoder_keys_and_shapes_are_the_vio_encoders():
    config = preset_config("tiny")
    net = FlowNetS(config, "tiny")
    vio = build_model("tiny")
    encoder = {
        k: v.shape for k, v in vio.visual_encoder.state_dict().items() if "visual_head" not in k
    }
    ours = {k: v.shape for k, v in encoder_weights(net).items()}
    assert ours == encoder
    decoder = set(net.state_dict()) - set(ours)
    assert {"deconv5.0.weight", "deconv2.0.weight", "predict_flow6.weight"} <= decoder
    assert {"predict_flow2.weight", "upsampled_flow6_to_5.weight"} <= decoder
    assert "conv6_1.0.weight" not in net.state_dict()


@pytest.mark.parametrize("size", [(64, 208), (50, 70), (33, 97)])
def test_odd_sizes_give_one_flow_per_stride(size):
    config = preset_config("tiny").replace(image_size=list(size))
    net = FlowNetS(config).eval()
    flows = net(torch.randn(2, 6, *size))
    expected = [(-(-size[0] // s), -(-size[1] // s)) for s in FLOW_STRIDES]
    assert [tuple(f.shape[-2:]) for f in flows] == expected
    assert all(f.shape[:2] == (2, 2) for f in flows)
    full = net.full_resolution(flows[0], size)
    assert full.shape == (2, 2, *size)


def test_full_resolution_scales_by_div_flow_and_keeps_a_constant_field():
    net = FlowNetS(preset_config("tiny"), div_flow=20.0)
    flow2 = torch.empty(1, 2, 16, 52)
    flow2[:, 0], flow2[:, 1] = 0.1, -0.05
    full = net.full_resolution(flow2, (64, 208))
    torch.testing.assert_close(full[:, 0], torch.full((1, 64, 208), 2.0))
    torch.testing.assert_close(full[:, 1], torch.full((1, 64, 208), -1.0))


def test_load_flownet_takes_the_encoder_and_ignores_the_decoder(tmp_path):
    net = FlowNetS(preset_config("tiny"), "tiny")
    path = tmp_path / "flownet.pt"
    torch.save({"state_dict": net.state_dict(), "div_flow": 20.0}, path)
    vio = build_model("tiny")
    report = load_flownet(path, vio)
    assert all(k.startswith(("deconv", "predict_flow", "upsampled_flow")) for k in report.ignored)
    assert set(report.missing) == {"visual_head.weight", "visual_head.bias"}
    for key, value in encoder_weights(net).items():
        torch.testing.assert_close(vio.visual_encoder.state_dict()[key], value, msg=key)
