"""Stages as data: the plan's epoch lookup, the Gumbel temperature, baselines, history checks."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsvio.config import load_config
from vsvio.errors import TrainingError
from vsvio.train.stages import Stage, StagePlan, gumbel_temperature


def paper_plan(override: str | None = None) -> StagePlan:
    cfg = load_config("paper", [] if override is None else [f"train.selection_override={override}"])
    return StagePlan.from_config(cfg.train)


def test_paper_plan_epochs_and_stages():
    plan = paper_plan()
    assert plan.total_epochs == 100 and plan.warmup_epochs == 40
    assert (plan.at(0).stage.name, plan.at(39).stage.name) == ("warmup", "warmup")
    assert plan.at(39).last_of_stage and not plan.at(38).last_of_stage
    assert (plan.at(40).stage.name, plan.at(40).epoch_in_stage, plan.at(40).stage.lr) == (
        "joint", 0, 5e-5,
    )  # fmt: skip
    assert plan.at(99).stage.name == "finetune" and plan.at(99).stage.lr == 1e-6
    assert not plan.at(0).stage.policy_trainable and plan.at(0).stage.selection == "random:0.5"
    with pytest.raises(TrainingError):
        plan.at(100)


def test_paper_temperature_schedule():
    plan = paper_plan()
    assert plan.at(0).temperature == 5.0 and plan.at(39).temperature == 5.0
    assert plan.at(40).temperature == 5.0
    assert math.isclose(plan.at(41).temperature, 5 * math.exp(-0.05))
    assert math.isclose(plan.at(99).temperature, 5 * math.exp(-0.05 * 59))


# a pure function: on a machine busy with trainings, generating its inputs is what is slow
@settings(suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(
    st.integers(0, 500), st.integers(0, 100), st.floats(0.1, 10), st.floats(0, 1),
)  # fmt: skip
def test_temperature_is_monotone_and_starts_at_initial(epoch, warmup, initial, decay):
    t = gumbel_temperature(epoch, warmup, initial, decay)
    assert 0 < t <= initial
    assert gumbel_temperature(epoch + 1, warmup, initial, decay) <= t
    assert gumbel_temperature(min(epoch, warmup), warmup, initial, decay) == initial


def test_baseline_override_keeps_schedule_and_freezes_policy():
    base, full = paper_plan(), paper_plan("full")
    for epoch in (0, 40, 99):
        a, b = base.at(epoch), full.at(epoch)
        assert (a.stage.name, a.stage.epochs, a.stage.lr) == (
            b.stage.name,
            b.stage.epochs,
            b.stage.lr,
        )
        assert b.stage.selection == "full" and not b.stage.policy_trainable
    assert full.warmup_epochs == 100  # no learned stage: the temperature never decays


def test_same_history_accepts_a_shared_warmup_and_names_a_difference():
    adaptive, random_half, full = paper_plan(), paper_plan("random:0.5"), paper_plan("full")
    assert random_half.same_history(adaptive, 40) is None  # the warm-up is identical
    assert "epoch 40" in random_half.same_history(adaptive, 41)
    assert "epoch 0" in full.same_history(adaptive, 1)


def test_empty_plan_is_refused():
    with pytest.raises(TrainingError):
        StagePlan([])
    plan = StagePlan([Stage("a", 0, 1e-3, "full", False), Stage("b", 2, 1e-3, "learned", True)])
    assert plan.at(0).stage.name == "b" and plan.warmup_epochs == 0


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ([], "learned"),
        (["train.loss.policy_target=gain"], "learned"),  # the teacher, Bernoulli decisions
        (["train.loss.policy_target=gain", "train.loss.teacher_decisions=fire"], "learned:fire"),
        (["train.selection_override=full"], "full"),
        (["train.stages.joint.selection=regular:5", "train.stages.finetune.selection=regular:5",
          "train.stages.joint.policy_trainable=false",
          "train.stages.finetune.policy_trainable=false"], "regular:5"),
        # a warm-up alone (later stages of 0 epochs) decides as its warm-up did
        (["train.stages.joint.epochs=0", "train.stages.finetune.epochs=0"], "random:0.5"),
    ],
)  # fmt: skip
def test_inference_selection_is_the_last_trained_stages_rule(overrides, expected):
    from vsvio.config import load_config
    from vsvio.train.stages import inference_selection

    assert inference_selection(load_config("tiny", overrides).train) == expected
