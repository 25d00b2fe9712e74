"""The policy teacher: labels from both branches of each gap, checked against VIO.step."""

from __future__ import annotations

import pytest
import torch

from vsvio.config import load_config
from vsvio.errors import ConfigError
from vsvio.model import build_model
from vsvio.model.selection import Full, ImuOnly, Regular
from vsvio.train.policy_teacher import (
    gap_error,
    policy_loss,
    taught_forward,
    teacher_labels,
)


def test_gap_error_weights_angles_as_the_loss_does():
    pred = torch.tensor([[0.1, 0.0, 0.0, 1.0, 2.0, 3.0]])
    target = torch.tensor([[0.0, 0.0, 0.0, 1.0, 2.0, 0.0]])
    # translation: (0 + 0 + 9) / 3 = 3; angles: 0.01 / 3 · 100
    assert gap_error(pred, target, 100.0).item() == pytest.approx(3.0 + 1.0 / 3.0)


def test_teacher_labels_the_top_share_of_taught_gaps():
    gains = torch.tensor([[3.0, 1.0, 2.0], [0.0, 5.0, -1.0]])
    taught = torch.ones_like(gains, dtype=torch.bool)
    assert teacher_labels(gains, taught, 1 / 3).tolist() == [[1, 0, 0], [0, 1, 0]]
    # an untaught gap (a sequence's forced first) is never labelled, whatever its gain
    taught[1, 1] = False
    labels = teacher_labels(gains, taught, 0.25)
    assert labels[1, 1] == 0 and labels.sum() == 1 and labels[0, 0] == 1


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    cfg = load_config("tiny", ["model.image_size=[32,64]"])
    return build_model(cfg.model).eval()


def _window(model, steps: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    h, w = model.config.image_size
    images = torch.rand(2, steps + 1, 3, h, w, generator=g) - 0.5
    imu = torch.randn(2, 10 * steps + 1, 6, generator=g)
    target = 0.1 * torch.randn(2, steps, 6, generator=g)
    return images, imu, target


def test_both_branches_and_the_taken_one_match_vio_step(model):
    images, imu, target = _window(model, 5)
    _, _, _, state = model.step(images[:, 0], images[:, 1], imu[:, :11], Full())
    # the other four gaps continue that state
    images, imu, target = images[:, 1:], imu[:, 10:], target[:, 1:]
    torch.manual_seed(3)
    with torch.no_grad():
        taught = taught_forward(model, images, imu, target, state, 100.0, 0.5)
    assert taught.taught.all()  # a continued state has no forced gap
    s = state
    for t in range(4):
        args = (images[:, t], images[:, t + 1], imu[:, 10 * t : 10 * t + 11])
        with torch.no_grad():
            pose_v, *_, state_v = model.step(*args, Full(), state=s)
            pose_b, *_, state_b = model.step(*args, ImuOnly(), state=s)
        gain = gap_error(pose_b, target[:, t], 100.0) - gap_error(pose_v, target[:, t], 100.0)
        torch.testing.assert_close(taught.gains[:, t], gain, rtol=1e-4, atol=1e-7)
        # the window follows the policy's own decision of each sequence
        d = taught.out.decisions[:, t]
        torch.testing.assert_close(
            taught.out.poses[:, t], torch.where(d[:, None] > 0, pose_v, pose_b)
        )
        # and keeps the other branch's pose of the same state, for train.loss.branches=both
        torch.testing.assert_close(
            taught.untaken[:, t], torch.where(d[:, None] > 0, pose_b, pose_v)
        )
        pick = d[None, :, None] > 0
        h, c = (
            torch.where(pick, v, b) for v, b in ((state_v.h, state_b.h), (state_v.c, state_b.c))
        )
        s = type(s)(h, c, state_v.step)
    torch.testing.assert_close(taught.out.state.h, s.h)
    assert taught.out.state.step == state.step + 4


def test_a_fresh_window_forces_and_does_not_teach_its_first_gap(model):
    images, imu, target = _window(model, 3)
    with torch.no_grad():
        taught = taught_forward(model, images, imu, target, None, 100.0, 0.5)
    assert taught.out.decisions[:, 0].tolist() == [1.0, 1.0]
    assert not taught.taught[:, 0].any() and taught.taught[:, 1:].all()
    assert taught.labels[:, 0].sum() == 0


def test_the_policy_loss_moves_p_toward_the_labels(model):
    images, imu, target = _window(model, 4)
    model.train()
    try:
        taught = taught_forward(model, images, imu, target, None, 100.0, 0.5)
        loss = policy_loss(taught)
        grads = torch.autograd.grad(loss, [p for p in model.policy.parameters()], allow_unused=True)
    finally:
        model.eval()
    assert loss.item() > 0 and any(g is not None and g.abs().sum() > 0 for g in grads)
    # nothing of the pose network learns from the policy's loss
    assert all(
        g is None
        for g in torch.autograd.grad(
            policy_loss(taught_forward(model, images, imu, target, None, 100.0, 0.5)),
            list(model.pose_net.parameters()), allow_unused=True,
        )
    )  # fmt: skip


def test_a_fixed_schedule_decides_both_branch_windows(model):
    images, imu, target = _window(model, 7)
    with torch.no_grad():
        taught = taught_forward(model, images, imu, target, None, 100.0, 0.5,
                                schedule=Regular(3))  # fmt: skip
        plain = model(images, imu, selection="regular:3")
    assert taught.out.decisions[0].tolist() == [1, 0, 0, 1, 0, 0, 1]
    # the taken branch is the ordinary forward of that schedule
    torch.testing.assert_close(taught.out.poses, plain.poses, rtol=1e-4, atol=1e-6)


def test_both_branches_in_a_learned_stage_need_the_teacher():
    with pytest.raises(ConfigError, match="branches"):
        load_config("tiny", ["train.loss.branches=both"])
    load_config("tiny", ["train.loss.branches=both", "train.selection_override=regular:5"])
    load_config("tiny", ["train.loss.branches=both", "train.loss.policy_target=gain"])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.loss.policy_target=oracle", "policy_target"),
        ("train.loss.target_usage=1.0", "target_usage"),
        ("train.loss.policy_weight=-1", "policy_weight"),
        ("train.loss.branches=all", "branches"),
    ],
)
def test_config_refuses_a_bad_teacher(override, message):
    sets = ["train.loss.policy_target=gain", override]
    with pytest.raises(ConfigError, match=message):
        load_config("tiny", sets)


def test_a_longer_horizon_adds_the_blind_gaps_after_each_branch(model):
    images, imu, target = _window(model, 4)
    _, _, _, state = model.step(images[:, 0], images[:, 1], imu[:, :11], Full())
    images, imu, target = images[:, 1:], imu[:, 10:], target[:, 1:]
    with torch.no_grad():
        taught = taught_forward(model, images, imu, target, state, 100.0, 0.5, horizon=2)

    def gap(t, sel, s):
        args = (images[:, t], images[:, t + 1], imu[:, 10 * t : 10 * t + 11])
        pose, *_, after = model.step(*args, sel, state=s)
        return gap_error(pose, target[:, t], 100.0), after

    with torch.no_grad():
        # gap 0: its own gain and the next gap's, both continued without vision
        e_v, s_v = gap(0, Full(), state)
        e_b, s_b = gap(0, ImuOnly(), state)
        e_v1, _ = gap(1, ImuOnly(), s_v)
        e_b1, _ = gap(1, ImuOnly(), s_b)
    torch.testing.assert_close(taught.gains[:, 0], ((e_b - e_v) + (e_b1 - e_v1)) / 2,
                               rtol=1e-4, atol=1e-7)  # fmt: skip
