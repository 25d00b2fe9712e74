"""The fast engine: each part against an independent computation, the stream against the
reference engine (fp32 tightly, bf16 within stated tolerances)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from vsvio.engine import build_engine
from vsvio.engine.fast import FastEngine
from vsvio.engine.fast_parts import FastEncoder, FastLSTM, fold_batchnorm
from vsvio.errors import ModelError
from vsvio.inference import StreamingVIO

#: bf16 tolerances, for the tiny preset with a visual feature strong enough to move the
#: poses by 5-25 % (bf16 keeps an 8-bit mantissa: about 0.4 % per rounding, over 9 conv
#: layers, the head and the LSTM; measured here: features 0.3-0.5 %, poses 0.1-0.2 %,
#: probabilities 1e-4). Poses: max error over a 30-frame stream <= POSE_RTOL x the largest
#: fp32 pose component; policy probabilities <= PROB_ATOL absolute; thresholded decisions
#: equal wherever the fp32 probability is further than PROB_ATOL from the threshold.
FEATURE_RTOL = 0.02
POSE_RTOL = 0.01
PROB_ATOL = 0.002


def test_fold_batchnorm_equals_conv_then_bn():
    torch.manual_seed(0)
    conv = torch.nn.Conv2d(4, 8, 3, padding=1, bias=True)
    bn = torch.nn.BatchNorm2d(8).eval()
    with torch.no_grad():
        bn.running_mean.uniform_(-1, 1)
        bn.running_var.uniform_(0.2, 2)
        bn.weight.uniform_(-2, 2)
        bn.bias.uniform_(-1, 1)
    x = torch.randn(2, 4, 9, 7)
    weight, bias = fold_batchnorm(conv, bn)
    with torch.no_grad():
        expected = bn(conv(x))
    assert torch.allclose(F.conv2d(x, weight, bias, padding=1), expected, atol=1e-5)


@pytest.mark.parametrize("pack", [False, None])
def test_fp32_encoder_equals_the_module(model, pack):
    h, w = model.config.image_size
    pairs = torch.rand(1, 6, h, w) - 0.5
    fast = FastEncoder(model.visual_encoder, torch.float32, torch.device("cpu"), pack=pack)
    with torch.no_grad():
        expected = model.visual_encoder(pairs)
        got = fast(pairs.contiguous(memory_format=torch.channels_last))
    scale = expected.abs().max()
    assert scale > 0 and torch.allclose(got, expected, atol=1e-5 * scale, rtol=1e-4)


def test_bf16_encoder_features_within_tolerance(model):
    h, w = model.config.image_size
    pairs = torch.rand(1, 6, h, w) - 0.5
    fast = FastEncoder(model.visual_encoder, torch.bfloat16, torch.device("cpu"))
    with torch.no_grad():
        expected = model.visual_encoder(pairs)
        got = fast(pairs.to(torch.bfloat16).contiguous(memory_format=torch.channels_last))
    assert got.dtype == torch.bfloat16
    error = (got.float() - expected).abs().max() / expected.abs().max()
    assert error <= FEATURE_RTOL


@pytest.mark.parametrize("visual_dim", [0, 5])
def test_lstm_step_equals_nn_lstm(visual_dim):
    torch.manual_seed(1)
    rnn = torch.nn.LSTM(12, 16, num_layers=2, batch_first=True).eval()
    x = torch.randn(1, 12)
    h, c = torch.randn(2, 1, 16), torch.randn(2, 1, 16)
    with torch.no_grad():
        out, (h_ref, c_ref) = rnn(x[:, None], (h, c))
    fast = FastLSTM(rnn, visual_dim, torch.float32, torch.device("cpu"))
    h2, c2 = h.clone(), c.clone()
    visual = x[:, :visual_dim] if visual_dim else None
    top = fast.step(x[:, visual_dim:], h2, c2, visual=visual)
    assert torch.allclose(top, out[:, 0], atol=1e-6)
    assert torch.allclose(h2, h_ref, atol=1e-6) and torch.allclose(c2, c_ref, atol=1e-6)


def test_lstm_skipped_visual_columns_equal_a_zero_feature():
    torch.manual_seed(2)
    rnn = torch.nn.LSTM(12, 16, num_layers=1, batch_first=True).eval()
    x = torch.randn(1, 12)
    x[:, :5] = 0.0
    h, c = torch.randn(1, 1, 16), torch.randn(1, 1, 16)
    with torch.no_grad():
        _, (h_ref, _) = rnn(x[:, None], (h, c))
    fast = FastLSTM(rnn, 5, torch.float32, torch.device("cpu"))
    fast.step(x[:, 5:], h, c, visual=None)
    assert torch.allclose(h, h_ref, atol=1e-6)


@pytest.mark.parametrize("fusion", ["cat", "soft"])
@pytest.mark.parametrize("selection", ["full", "regular:3", "learned"])
def test_fp32_fast_stream_matches_the_reference(make_model, make_stream, fusion, selection):
    model = make_model(fusion=fusion)
    frames, imu = make_stream(model, 14)
    ref = StreamingVIO(model, selection, seed=4).run(frames, imu)
    fast = StreamingVIO(model, selection, seed=4, engine="fast", dtype="fp32").run(frames, imu)
    assert np.array_equal(fast["decisions"], ref["decisions"])
    if selection == "learned":
        assert 0 < ref["decisions"][1:].mean() < 1  # a real mix of used and skipped frames
        assert np.allclose(fast["probs"], ref["probs"], atol=1e-5, equal_nan=True)
    scale = np.abs(ref["rel_poses"]).max()
    assert np.abs(fast["rel_poses"] - ref["rel_poses"]).max() <= 1e-5 * scale


@pytest.mark.parametrize("fusion", ["cat", "soft"])
def test_fp32_fast_stream_matches_the_reference_without_inertial_on_seen_gaps(
    make_model, make_stream, fusion
):
    model = make_model(fusion=fusion, inertial_with_vision=False)
    frames, imu = make_stream(model, 14)
    ref = StreamingVIO(model, "regular:3").run(frames, imu)
    fast = StreamingVIO(model, "regular:3", engine="fast", dtype="fp32").run(frames, imu)
    paper = StreamingVIO(make_model(fusion=fusion), "regular:3").run(frames, imu)
    scale = np.abs(ref["rel_poses"]).max()
    assert np.abs(paper["rel_poses"] - ref["rel_poses"]).max() > 1e-3 * scale
    assert np.abs(fast["rel_poses"] - ref["rel_poses"]).max() <= 1e-5 * scale


@pytest.mark.parametrize("selection", ["full", "regular:4", "learned:median"])
def test_bf16_poses_and_decisions_within_tolerance(make_model, make_stream, selection):
    model = make_model(seed=1)  # its policy's probabilities spread over ~0.02
    with torch.no_grad():  # make vision matter, so that a wrong bf16 encoder shows
        model.visual_encoder.visual_head.weight.mul_(20.0)
    frames, imu = make_stream(model, 30, seed=5)
    if selection == "learned:median":  # a threshold that splits the stream's frames
        probs = StreamingVIO(model, "learned").run(frames, imu)["probs"]
        selection = f"learned:{np.nanmedian(probs):.6f}"
    ref = StreamingVIO(model, selection).run(frames, imu)
    bf16 = StreamingVIO(model, selection, engine="fast", dtype="bf16").run(frames, imu)
    blind = StreamingVIO(model, "imu-only").run(frames, imu)
    scale = np.abs(ref["rel_poses"]).max()
    assert np.abs(blind["rel_poses"] - ref["rel_poses"]).max() > 0.05 * scale
    assert np.abs(bf16["rel_poses"] - ref["rel_poses"]).max() <= POSE_RTOL * scale
    if selection.startswith("learned"):
        threshold = float(selection.split(":")[1])
        assert np.nanmax(np.abs(bf16["probs"] - ref["probs"])) <= PROB_ATOL
        clear = ~(np.abs(ref["probs"] - threshold) <= PROB_ATOL)  # NaN (first gap): clear
        assert np.array_equal(bf16["decisions"][clear], ref["decisions"][clear])
        assert 0.2 < ref["decisions"][1:].mean() < 0.8
    else:
        assert np.array_equal(bf16["decisions"], ref["decisions"])


def test_the_engine_is_a_snapshot_and_leaves_the_model_alone(model):
    before = {k: v.clone() for k, v in model.state_dict().items()}
    engine = build_engine(model, "fast", dtype="bf16")
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
    assert all(
        v.dtype == torch.float32 for k, v in model.state_dict().items() if v.is_floating_point()
    )
    assert isinstance(engine, FastEngine)


def test_bad_engine_choices_are_refused(model):
    with pytest.raises(ModelError, match="the reference engine runs fp32"):
        build_engine(model, "reference", dtype="bf16")
    with pytest.raises(ModelError, match="--engine 'turbo': choose one of"):
        build_engine(model, "turbo")
    with pytest.raises(ModelError, match="--dtype 'fp8': choose one of"):
        build_engine(model, "fast", dtype="fp8")
    if not torch.cuda.is_available():
        with pytest.raises(ModelError, match="no CUDA"):
            build_engine(model, "fast", device="cuda")


def test_fp32_fast_stream_scales_the_rotation_correction_as_the_reference(make_model, make_stream):
    model = make_model(rotation_residual_scale=0.05)
    frames, imu = make_stream(model, 14)
    ref = StreamingVIO(model, "full").run(frames, imu)
    fast = StreamingVIO(model, "full", engine="fast", dtype="fp32").run(frames, imu)
    unscaled = StreamingVIO(make_model(), "full").run(frames, imu)  # the same weights at 1
    assert np.abs(unscaled["rel_poses"][:, :3] - ref["rel_poses"][:, :3]).max() > 1e-3
    scale = np.abs(ref["rel_poses"]).max()
    assert np.abs(fast["rel_poses"] - ref["rel_poses"]).max() <= 1e-5 * scale


def test_fp32_fast_stream_matches_the_reference_with_a_standardized_policy(make_model, make_stream):
    model = make_model(policy_standardize=True)
    with torch.no_grad():  # statistics far from the identity, so a folding slip shows
        norm = model.policy.input_norm
        norm.running_mean.uniform_(-1, 1)
        norm.running_var.uniform_(0.01, 4)
    frames, imu = make_stream(model, 14)
    ref = StreamingVIO(model, "learned", seed=4).run(frames, imu)
    fast = StreamingVIO(model, "learned", seed=4, engine="fast", dtype="fp32").run(frames, imu)
    assert np.array_equal(fast["decisions"], ref["decisions"])
    assert np.allclose(fast["probs"], ref["probs"], atol=1e-5, equal_nan=True)
