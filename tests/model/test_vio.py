"""VIO forward: shapes, real skipping (call counts), skipped == masked, state, gradients."""

from __future__ import annotations

import pytest
import torch

from vsvio.errors import ModelError
from vsvio.model import MODEL_PRESETS, ModelConfig, build_model, parse_selection
from vsvio.model.gyro_prior import gyro_euler
from vsvio.model.policy import VISION


def masked_reference(model, images, imu, decisions):
    """The original code's computation: encoder on every pair, then zeroed where skipped
    (and, under ``inertial_with_vision=false``, the inertial feature zeroed where not)."""
    b, t = decisions.shape
    pairs = torch.cat([images[:, :-1], images[:, 1:]], dim=2).flatten(0, 1)
    fv = model.visual_encoder(pairs).view(b, t, -1) * decisions[..., None]
    fi = model.inertial_encoder(model.imu_windows(imu))
    if not model.config.inertial_with_vision:
        fi = fi * (1 - decisions[..., None])
    out, _ = model.pose_net.run(model.fusion(fv, fi), None)
    poses = model.pose_net.regress(out)
    if model.config.rotation_prior == "gyro":  # tested on its own in test_gyro_prior.py
        scale = model.config.rotation_residual_scale
        poses[..., :3] = poses[..., :3] * scale + gyro_euler(model.imu_windows(imu))
    return poses


def test_output_shapes_and_ranges(model, make_window):
    images, imu = make_window(3, 6)
    with torch.no_grad():
        out = model(images, imu, "random:0.5", generator=torch.Generator().manual_seed(0))
    assert out.poses.shape == (3, 6, 6)
    assert out.decisions.shape == out.probs.shape == (3, 6)
    assert torch.all(out.decisions[:, 0] == 1)
    assert set(out.decisions.flatten().tolist()) <= {0.0, 1.0}
    assert out.state.h.shape == (2, 3, 96) and out.state.step == 6


@pytest.mark.parametrize(
    ("spec", "fusion"),
    [("regular:3", "cat"), ("regular:3", "soft"), ("regular:3", "hard"), ("imu-only", "cat"),
     ("random:0.4", "cat"), ("learned", "cat"), ("learned", "soft")],
)  # fmt: skip
def test_skipped_equals_masked(make_model, make_window, spec, fusion):
    model = make_model(fusion=fusion)
    images, imu = make_window(2, 7, seed=1)
    with torch.no_grad():
        out = model(images, imu, spec, generator=torch.Generator().manual_seed(2))
        ref = masked_reference(model, images, imu, out.decisions)
    assert 0 < out.decisions.sum() < out.decisions.numel() or spec == "imu-only"
    torch.testing.assert_close(out.poses, ref, atol=1e-6, rtol=0)


@pytest.mark.parametrize(
    ("spec", "fusion"), [("regular:3", "cat"), ("regular:3", "soft"), ("learned", "cat")]
)
def test_without_inertial_on_seen_gaps_equals_the_masked_computation(
    make_model, make_window, spec, fusion
):
    model = make_model(fusion=fusion, inertial_with_vision=False)
    images, imu = make_window(2, 7, seed=1)
    with torch.no_grad():
        out = model(images, imu, spec, generator=torch.Generator().manual_seed(2))
        ref = masked_reference(model, images, imu, out.decisions)
        # the same weights with the inertial feature on every gap
        paper = make_model(fusion=fusion)(
            images, imu, spec, generator=torch.Generator().manual_seed(2)
        )
    assert 0 < out.decisions.sum() < out.decisions.numel()
    torch.testing.assert_close(out.poses, ref, atol=1e-6, rtol=0)
    assert (out.poses - paper.poses).abs().max() > 1e-4  # the switch changes the poses


def test_a_seen_gaps_imu_moves_only_its_gyro_rotation_without_inertial_on_seen_gaps(
    make_model, make_window
):
    """Under ``inertial_with_vision=false`` a seen gap's LSTM input is ``[fv, 0]``: the IMU
    samples inside that gap reach nothing but its gyro prior."""
    model = make_model(inertial_with_vision=False)
    images, imu = make_window(1, 7, seed=4)
    decisions = "regular:3"  # gaps 0, 3 and 6 seen
    moved = imu.clone()
    moved[:, 31:40] += torch.randn(1, 9, 6)  # inside gap 3 (samples 30..40), a seen one
    with torch.no_grad():
        before = model(images, imu, decisions).poses
        after = model(images, moved, decisions).poses
        paper = make_model()  # the same weights, the inertial feature on every gap
        paper_change = paper(images, moved, decisions).poses - paper(images, imu, decisions).poses
    assert model(images, imu, decisions).decisions[0].tolist() == [1, 0, 0, 1, 0, 0, 1]
    change = (after - before).abs()[0]
    assert change[:, 3:].max() == 0  # no translation moves
    assert change[[0, 1, 2, 4, 5, 6], :3].max() == 0 and change[3, :3].max() > 0
    assert paper_change[0, 3:, 3:].abs().max() > 1e-5  # with it, the state carries the IMU


@pytest.mark.parametrize("spec", ["learned", "random:0.2", "regular:5", "imu-only", "full"])
def test_encoder_runs_only_on_chosen_pairs(model, make_window, counter, spec):
    images, imu = make_window(4, 12, seed=3)
    hook = counter(model)
    with torch.no_grad():
        out = model(images, imu, spec, generator=torch.Generator().manual_seed(4))
    used = int(out.decisions.sum())
    assert hook.pairs == used
    if not parse_selection(spec).uses_policy:
        assert hook.calls == 1  # one gathered batch for the whole window
    assert used < out.decisions.numel() or spec == "full"


def test_learned_under_training_runs_encoder_on_every_pair(model, make_window, counter):
    images, imu = make_window(4, 5)
    model.train()
    hook = counter(model)
    out = model(images, imu, "learned", temperature=1.0)
    assert hook.pairs == 20 and hook.calls == 1
    assert out.decisions.requires_grad
    assert 0 < out.decisions.sum() < 20  # Gumbel samples, not all ones


def test_state_carries_lstm_and_step_count(model, make_window):
    images, imu = make_window(2, 8, seed=5)
    with torch.no_grad():
        whole = model(images, imu, "regular:3")
        first = model(images[:, :5], imu[:, :41], "regular:3")
        second = model(images[:, 4:], imu[:, 40:], "regular:3", state=first.state)
    torch.testing.assert_close(torch.cat([first.poses, second.poses], 1), whole.poses,
                               atol=1e-5, rtol=0)  # fmt: skip
    assert torch.equal(torch.cat([first.decisions, second.decisions], 1), whole.decisions)
    assert second.state.step == 8


def test_policy_index_convention(model, make_window):
    images, imu = make_window(2, 6)
    last = model.policy.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([4.0, -4.0]) if VISION == 0 else torch.tensor([-4.0, 4.0]))
        use = model(images, imu, "learned:0.5")
        last.bias.neg_()
        skip = model(images, imu, "learned:0.5")
    assert torch.all(use.decisions == 1)
    assert skip.decisions[:, 1:].sum() == 0 and torch.all(skip.decisions[:, 0] == 1)
    assert torch.all(use.probs[:, 1:] > 0.99) and torch.all(skip.probs[:, 1:] < 0.01)


def test_straight_through_gradient_reaches_policy(model, make_window):
    images, imu = make_window(4, 5)
    model.train()
    out = model(images, imu, "learned", temperature=1.0, generator=torch.Generator().manual_seed(0))
    (out.poses.pow(2).mean() + out.decisions[:, 1:].mean()).backward()
    for name, param in model.policy.named_parameters():
        assert param.grad is not None and torch.isfinite(param.grad).all(), name
    assert model.policy.net[0].weight.grad.abs().sum() > 0
    assert model.visual_encoder.conv1[0].weight.grad.abs().sum() > 0


def test_larger_penalty_lowers_usage(make_model, make_window):
    def train(lam: float) -> float:
        model = make_model(seed=0).train()
        policy = list(model.policy.parameters())
        rest = [p for n, p in model.named_parameters() if not n.startswith("policy.")]
        opt = torch.optim.Adam([{"params": rest}, {"params": policy, "lr": 2e-2}], lr=3e-3)
        gen = torch.Generator().manual_seed(0)
        usage = []
        for step in range(30):
            images, imu = make_window(8, 4, seed=step)
            # a target only the images reveal (the brightness change of each pair), so that
            # vision pays off and only the penalty argues against it
            target = (images[:, 1:] - images[:, :-1]).mean(dim=(2, 3, 4))[..., None] * 50.0
            out = model(images, imu, "learned", temperature=1.0, generator=gen)
            pose_loss = (out.poses - target).pow(2).mean()
            loss = pose_loss + lam * out.decisions[:, 1:].mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            usage.append(out.probs[:, 1:].mean().item())
        # the mean over the whole run: without a penalty the straight-through estimate lets
        # usage drift (docs/policy.md P1), so where the last steps end up depends on the
        # CPU's rounding (0.005-0.66 over seeds on a Zen 5); the penalty's pull does not
        return sum(usage) / len(usage)

    low, high = train(0.0), train(2.0)
    assert high < 0.5 * low, (low, high)


def test_policy_trains_with_one_sequence(model, make_window):
    images, imu = make_window(1, 4)
    model.train()
    out = model(images, imu, "learned")  # BatchNorm1d over a single row must not fail
    assert out.poses.shape == (1, 4, 6)


def test_bad_inputs_raise_model_error(model, make_window):
    images, imu = make_window(2, 4)
    with pytest.raises(ModelError, match=r"imu must be \(B, 10T\+1, 6\)"):
        model(images, imu[:, :-1])
    with pytest.raises(ModelError, match="images must be"):
        model(images[:, :, :, :16], imu)
    with pytest.raises(ModelError, match="unknown selection"):
        model(images, imu, "sometimes")
    with pytest.raises(ModelError, match="temperature"):
        model(images, imu, "learned", temperature=0.0)
    with torch.no_grad():
        state = model(images[:1], imu[:1]).state
    with pytest.raises(ModelError, match="state is for 1 sequences, the input has 2"):
        model(images, imu, state=state)


def test_build_model_presets_and_overrides():
    assert build_model("tiny").config == MODEL_PRESETS["tiny"]
    custom = build_model("tiny", v_dim=48, fusion="soft")
    assert custom.config.v_dim == 48 and custom.preset == "tiny"
    with pytest.raises(ModelError, match="unknown model preset 'huge'; choose one of paper, tiny"):
        build_model("huge")
    with pytest.raises(ModelError, match="unknown model config key"):
        build_model("tiny", hidden=3)
    with pytest.raises(ModelError, match="fusion"):
        ModelConfig(fusion="sum")
    cfg = MODEL_PRESETS["paper"]
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg


def test_paper_preset_sizes_match_the_original():
    with torch.device("meta"):
        model = build_model("paper", device="meta")
    assert model.visual_encoder.flat_dim == 1024 * 4 * 8
    assert model.visual_encoder.visual_head.weight.shape == (512, 32768)
    assert model.pose_net.rnn.weight_ih_l0.shape == (4096, 768)
    assert model.policy.net[0].weight.shape == (256, 1280)


def test_single_step_lstm_matches_nn_lstm(model):
    net = model.pose_net
    x = torch.randn(3, 1, net.rnn.input_size)
    h0 = torch.randn(2, 3, net.rnn.hidden_size)
    c0 = torch.randn(2, 3, net.rnn.hidden_size)
    ref, (h_ref, c_ref) = net.rnn(x, (h0, c0))
    out, (h, c) = net.run(x, (h0, c0))
    for a, b in ((out, ref), (h, h_ref), (c, c_ref)):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
    grads = torch.autograd.grad(out.sum(), [net.rnn.weight_ih_l0, net.rnn.weight_hh_l1])
    grads_ref = torch.autograd.grad(ref.sum(), [net.rnn.weight_ih_l0, net.rnn.weight_hh_l1])
    for a, b in zip(grads, grads_ref, strict=True):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
