"""FLOPs per part against sums written out from the layer sizes."""

from __future__ import annotations

import pytest

from vsvio.model import MODEL_PRESETS, flops_per_step, gflops_per_frame
from vsvio.model.flops import lstm_flops
from vsvio.model.visual import FLOWNET_LAYERS


def conv_macs(h: int, w: int, width: float = 1.0) -> float:
    """Multiply-accumulates of conv1..conv6, layer by layer."""
    total, c_in = 0.0, 6
    for _, c_out, k, s in FLOWNET_LAYERS:
        c_out = max(4, int(round(c_out * width)))
        p = (k - 1) // 2
        h, w = (h + 2 * p - k) // s + 1, (w + 2 * p - k) // s + 1
        total += c_out * c_in * k * k * h * w
        c_in = c_out
    return total


def test_paper_conv_part_is_7_75_gmac():
    macs = conv_macs(256, 512)
    assert macs == pytest.approx(7.747e9, rel=1e-3)
    flops = flops_per_step(MODEL_PRESETS["paper"], used_visual=True)
    head = 2 * 32768 * 512
    assert flops["visual_encoder"] == pytest.approx(2 * macs + head, rel=1e-9)


def test_lstm_counted_by_hand():
    # 2 layers of 1024, input 768: 2 * 4H * (in + H) per layer
    expected = 2 * 4 * 1024 * (768 + 1024) + 2 * 4 * 1024 * (1024 + 1024)
    assert lstm_flops(768, 1024, 2) == expected
    assert flops_per_step(MODEL_PRESETS["paper"], True)["pose_lstm"] == expected


def test_skipping_removes_only_the_encoder():
    cfg = MODEL_PRESETS["tiny"]
    on, off = flops_per_step(cfg, True), flops_per_step(cfg, False)
    assert off["visual_encoder"] == 0
    assert on["total"] - off["total"] == on["visual_encoder"]
    assert on["visual_encoder"] == pytest.approx(
        2 * conv_macs(64, 208, 0.125) + 2 * (128 * 1 * 4) * 64
    )
    assert flops_per_step(cfg, True, policy=False)["policy"] == 0
    assert all(on[p] > 0 for p in ("inertial_encoder", "policy", "regressor"))


def test_gflops_per_frame_is_linear_in_usage():
    cfg = MODEL_PRESETS["paper"]
    full, none, part = (gflops_per_frame(cfg, u) for u in (1.0, 0.0, 0.2))
    assert full == pytest.approx(flops_per_step(cfg, True)["total"] / 1e9)
    assert part == pytest.approx(none + 0.2 * (full - none))
    assert 1 - part / full == pytest.approx(0.8 * 15.527 / 15.564, rel=1e-3)
