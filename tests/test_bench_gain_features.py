"""bench/sim_models/experiments/policy_when/gain_features.py: both branches, checked
against the streaming pipeline's own runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from helpers.scripts import load_script


def _script():
    return load_script("bench/sim_models/experiments/policy_when/gain_features.py")


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    from vsvio.data.kitti import load_kitti_sequence
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("sim")
    simulate(root, names=["00"], frames=30, resolution=(64, 208), seed=0)
    return load_kitti_sequence(root, "00", require_poses=True)


@pytest.fixture(scope="module")
def model():
    from vsvio.model import build_model

    torch.manual_seed(0)
    return build_model("tiny").eval()


def test_each_gain_is_the_blind_step_against_the_visual_one_from_the_same_state(drive, model):
    from vsvio.data.preprocess import normalize, resize_uint8
    from vsvio.evaluate.oracle import gap_error
    from vsvio.geometry import relative_poses
    from vsvio.model.selection import parse_selection

    with torch.no_grad():
        table = _script().drive_table(model, drive, "full", seed=0)
        # the same gains from the model's own step, branch by branch (state of the full run)
        size = tuple(model.config.image_size)
        frames = [normalize(torch.as_tensor(resize_uint8(f.image, size)))[None]
                  for f in drive.frames()]  # fmt: skip
        full, blind = parse_selection("full"), parse_selection("regular:100000")
        gt, state, expected = relative_poses(drive.poses), None, []
        for k in range(len(drive) - 1):
            imu = torch.as_tensor(drive.imu_window(k), dtype=torch.float32)[None]
            seen, _, _, after = model.step(frames[k], frames[k + 1], imu, full, state)
            if k > 0:
                unseen = model.step(frames[k], frames[k + 1], imu, blind, state)[0]
                expected.append(gap_error(unseen[0].double().numpy(), gt[k])
                                - gap_error(seen[0].double().numpy(), gt[k]))  # fmt: skip
            state = after
    assert table["used"].all() and len(table["gain"]) == len(drive) - 2  # gap 0 left out
    np.testing.assert_allclose(table["gain"], expected, rtol=1e-4, atol=1e-9)


def test_the_regular_rule_looks_every_fifth_gap(drive, model):
    script = _script()
    with torch.no_grad():
        poses, used = script.stream(model, drive, script.RuleFire(model, "regular", charge=0.0))
    # gap 0 is forced; the charge then reaches 1 every fifth gap
    assert np.flatnonzero(used).tolist() == list(range(0, len(drive) - 1, 5))
    assert poses.shape == (len(drive), 4, 4)


def test_auc_of_a_perfect_and_a_reversed_score():
    script = _script()
    positive = np.array([False, False, True, True])
    assert script.auc(np.array([0.0, 1.0, 2.0, 3.0]), positive) == 1.0
    assert script.auc(np.array([3.0, 2.0, 1.0, 0.0]), positive) == 0.0
