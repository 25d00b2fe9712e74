"""FLOPs per part against numbers counted by hand from the layer sizes (FLOPs = 2 × MACs)."""

from __future__ import annotations

import pytest

from helpers.flops import TINY_CONV_MACS, TINY_CONVS, TINY_ENCODER_FLOPS
from vsvio.model import MODEL_PRESETS, flops_per_step, gflops_per_frame
from vsvio.model.flops import lstm_flops


def test_the_hand_count_adds_up():
    assert sum(c * i * k * k * h * w for _, c, i, k, h, w in TINY_CONVS) == TINY_CONV_MACS
    assert TINY_ENCODER_FLOPS == 38_608_896


def test_tiny_encoder_flops_match_the_hand_count():
    flops = flops_per_step(MODEL_PRESETS["tiny"], used_visual=True)
    assert flops["visual_encoder"] == TINY_ENCODER_FLOPS


def test_paper_conv_part_is_7_75_gmac():
    # conv1 … conv6 at width 1 on 256×512, by the rule above: 616 562 688 + 1 677 721 600
    # + 1 677 721 600 + 1 207 959 552 + 603 979 776 + 1 207 959 552 + 301 989 888
    # + 301 989 888 + 150 994 944 MACs; the head maps 1024 × 4 × 8 features to 512.
    conv_macs, head_macs = 7_746_879_488, 1024 * 4 * 8 * 512
    flops = flops_per_step(MODEL_PRESETS["paper"], used_visual=True)
    assert flops["visual_encoder"] == 2 * (conv_macs + head_macs)


def test_lstm_counted_by_hand():
    # 2 layers of 1024, input 768: 2 * 4H * (in + H) per layer
    expected = 2 * 4 * 1024 * (768 + 1024) + 2 * 4 * 1024 * (1024 + 1024)
    assert lstm_flops(768, 1024, 2) == expected
    assert flops_per_step(MODEL_PRESETS["paper"], True)["pose_lstm"] == expected


def test_skipping_removes_only_the_encoder():
    cfg = MODEL_PRESETS["tiny"]
    on, off = flops_per_step(cfg, True), flops_per_step(cfg, False)
    assert off["visual_encoder"] == 0
    assert on["total"] - off["total"] == TINY_ENCODER_FLOPS
    assert flops_per_step(cfg, True, policy=False)["policy"] == 0
    assert all(on[p] > 0 for p in ("inertial_encoder", "policy", "regressor"))


def test_gflops_per_frame_is_linear_in_usage():
    cfg = MODEL_PRESETS["tiny"]
    full, none, part = (gflops_per_frame(cfg, u) for u in (1.0, 0.0, 0.2))
    assert full - none == pytest.approx(TINY_ENCODER_FLOPS / 1e9, rel=1e-12)
    assert part - none == pytest.approx(0.2 * TINY_ENCODER_FLOPS / 1e9, rel=1e-12)


def test_paper_saving_at_20_percent_usage_matches_the_paper():
    # The paper gives 15.564 GFLOPs per frame for the full model, 15.527 of them visual.
    cfg = MODEL_PRESETS["paper"]
    full, part = gflops_per_frame(cfg, 1.0), gflops_per_frame(cfg, 0.2)
    assert 1 - part / full == pytest.approx(0.8 * 15.527 / 15.564, rel=1e-3)


def test_a_policy_reading_the_correction_pays_one_blind_step_per_visual_gap():
    cfg = MODEL_PRESETS["tiny"].replace(policy_correction=True)
    on, off = flops_per_step(cfg, True), flops_per_step(cfg, False)
    blind = on["fusion"] + on["pose_lstm"] + on["regressor"]
    assert on["blind_branch"] == blind > 0 and off["blind_branch"] == 0
    assert on["total"] - off["total"] == TINY_ENCODER_FLOPS + blind
    assert flops_per_step(cfg, True, policy=False)["blind_branch"] == 0  # no policy, no need
    full, none = gflops_per_frame(cfg, 1.0), gflops_per_frame(cfg, 0.0)
    assert full - none == pytest.approx((TINY_ENCODER_FLOPS + blind) / 1e9, rel=1e-12)
