"""Selection strategies: parsing, schedules, forced first step, reproducible sampling."""

from __future__ import annotations

import pytest
import torch

from vsvio.errors import ModelError
from vsvio.model import parse_selection
from vsvio.model.policy import VISION, gumbel_softmax_st
from vsvio.model.selection import Learned, LearnedFire, Random, Regular, fire


@pytest.mark.parametrize(
    "spec",
    ["learned", "learned:0.3", "learned:fire", "learned:fire:1.5", "full", "imu-only",
     "random:0.2", "regular:5", "regular:5:2", "regular:5:any"],
)  # fmt: skip
def test_parse_round_trip(spec):
    assert parse_selection(spec).spec == spec
    assert parse_selection(parse_selection(spec)) == parse_selection(spec)


@pytest.mark.parametrize(
    "spec",
    ["", "vision", "regular", "regular:0", "regular:x", "regular:5:5", "regular:5:-1",
     "regular:5:x", "regular:5:all", "regular:0:any", "random:1.5", "full:2", "learned:2"],
)  # fmt: skip
def test_bad_strings_list_the_choices_or_the_problem(spec):
    with pytest.raises(ModelError) as info:
        parse_selection(spec)
    assert repr(spec) in str(info.value)


def test_unknown_name_lists_all_choices():
    choices = r"learned:THRESH, full, imu-only, random:P, regular:N\[:K\|:any\]"
    with pytest.raises(ModelError, match=choices):
        parse_selection("sometimes")


def test_schedules_and_first_step():
    def sched(spec, start=0, steps=7):
        return parse_selection(spec).schedule(start, steps, 2)[0][0].tolist()

    assert sched("full") == [1.0] * 7
    assert sched("imu-only") == [1, 0, 0, 0, 0, 0, 0]
    assert sched("regular:3") == [1, 0, 0, 1, 0, 0, 1]
    # a carried state continues the count: steps 5..11 of regular:3
    assert sched("regular:3", start=5) == [0, 1, 0, 0, 1, 0, 0]
    # another phase: the first gap still looks, then K, K+N, …; phase 0 is regular:N itself
    assert sched("regular:3:2") == [1, 0, 1, 0, 0, 1, 0]
    assert sched("regular:3:1", start=5) == [0, 0, 1, 0, 0, 1, 0]
    assert parse_selection("regular:3:0") == parse_selection("regular:3")
    assert sched("imu-only", start=4) == [0] * 7
    assert sched("random:0.0") == [1, 0, 0, 0, 0, 0, 0]
    assert sched("random:1.0", start=3) == [1.0] * 7


def sched_regular(spec, steps):
    return parse_selection(spec).schedule(0, steps, 1)[0][0]


def test_regular_at_any_phase_is_one_regular_phase_per_sequence_drawn_from_the_seed():
    def sched(seed, start=0, steps=23, batch=400):
        generator = torch.Generator().manual_seed(seed)
        return parse_selection("regular:4:any").schedule(start, steps, batch, generator)[0]

    decisions = sched(0)
    assert decisions[:, 0].eq(1).all()  # the first gap looks, as every strategy's
    phases = []
    for row in decisions:
        used = torch.nonzero(row[1:]).flatten() + 1
        assert set(torch.diff(used).tolist()) == {4}  # regular spacing
        phase = int(used[0]) % 4
        assert torch.equal(row, sched_regular(f"regular:4:{phase}", 23))  # one fixed phase
        phases.append(phase)
    counts = torch.bincount(torch.tensor(phases), minlength=4)
    assert counts.min() > 70  # every phase, about a quarter each (400 sequences)
    assert torch.equal(sched(0), decisions) and not torch.equal(sched(1), decisions)
    # a carried state continues the count; a fresh sequence draws again
    sel = parse_selection("regular:4:any")
    g = torch.Generator().manual_seed(5)
    first = sel.schedule(0, 9, 8, g)[0]
    more = sel.schedule(9, 9, 8, g)[0]
    assert torch.equal(torch.cat([first, more], 1), sched(5, steps=18, batch=8))
    assert parse_selection("regular:4:any") == sel != parse_selection("regular:5:any")
    assert not sel.deterministic and parse_selection("regular:1:any").schedule(0, 5, 3)[0].all()
    assert parse_selection("regular:1:any") == parse_selection("regular:1")  # one phase only


def test_selections_that_carry_state_compare_by_their_string():
    assert LearnedFire(1.5) == parse_selection("learned:fire:1.5") != LearnedFire(2.0)
    assert len({LearnedFire(1.5), parse_selection("learned:fire:1.5")}) == 1


def test_random_is_reproducible_and_has_the_right_rate():
    sel = Random(0.2)
    a, p = sel.schedule(1, 2000, 4, torch.Generator().manual_seed(7))
    b, _ = sel.schedule(1, 2000, 4, torch.Generator().manual_seed(7))
    c, _ = sel.schedule(1, 2000, 4, torch.Generator().manual_seed(8))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert abs(a.mean().item() - 0.2) < 0.02
    assert torch.all(p == 0.2)


def test_learned_threshold_and_bernoulli():
    logits = torch.tensor([[2.0, 0.0], [0.0, 2.0], [0.0, 0.0]])  # index 0 = vision
    p = torch.softmax(logits, -1)[:, VISION]
    d, probs = Learned(0.5).decide(3, 3, logits=logits)
    assert d.tolist() == [1.0, 0.0, 1.0]  # p >= THRESH, ties use vision
    assert torch.allclose(probs, p)
    draws = torch.stack(
        [Learned().decide(1, 3, logits=logits, generator=torch.Generator().manual_seed(s))[0]
         for s in range(400)]
    )  # fmt: skip
    assert torch.allclose(draws.mean(0), p, atol=0.08)
    with pytest.raises(ModelError, match="logits"):
        Learned().decide(1, 3)
    assert Learned().decide(0, 3)[0].tolist() == [1.0, 1.0, 1.0]  # forced first step


def test_fire_spaces_a_steady_p_regularly_and_follows_a_rising_one():
    charge = torch.zeros(2)
    fired = []
    for t in range(12):
        d, charge = fire(charge, torch.tensor([0.25, 0.25 if t < 6 else 0.5]))
        fired.append(d.tolist())
    first, second = zip(*fired, strict=True)
    assert first == (0, 0, 0, 1) * 3  # regular:4 at a steady 0.25
    assert second == (0, 0, 0, 1, 0, 0, 1, 0, 1, 0, 1, 0)  # every other gap once p is 0.5
    assert charge.tolist() == [0.0, 0.5]


def test_learned_fire_uses_vision_at_the_mean_p_and_resets_per_sequence():
    sel = parse_selection("learned:fire")
    assert isinstance(sel, LearnedFire) and sel.spec == "learned:fire" and sel.uses_policy
    logits = torch.log(torch.tensor([[0.2, 0.8], [0.5, 0.5]]))  # p = 0.2 and 0.5
    runs = []
    for seed in (0, 0, 1):
        g = torch.Generator().manual_seed(seed)
        d = [sel.decide(t, 2, logits=logits if t else None, generator=g)[0] for t in range(201)]
        runs.append(torch.stack(d[1:]))
    # step 0 starts each sequence afresh: the same seed repeats, another shifts the phase
    assert torch.equal(runs[0], runs[1])
    assert runs[0].sum(0).tolist() == pytest.approx([40, 100], abs=1)
    gaps = torch.diff(runs[0][:, 0].nonzero()[:, 0])
    assert set(gaps.tolist()) == {5}  # regular:5 at a steady p of 0.2


def test_learned_fire_gain_scales_usage_and_keeps_the_timing():
    logits = torch.log(torch.tensor([[0.2, 0.8], [0.1, 0.9], [0.75, 0.25]]))  # p 0.2, 0.1, 0.75
    used = {}
    for spec in ("learned:fire", "learned:fire:1.25", "learned:fire:2"):
        sel = parse_selection(spec)
        assert sel.spec == spec and sel.uses_policy
        g = torch.Generator().manual_seed(0)
        steps = [sel.decide(t, 3, logits=logits if t else None, generator=g) for t in range(401)]
        used[spec] = torch.stack([d for d, _ in steps[1:]])
        # the probabilities returned are the policy's own, whatever the gain
        assert torch.allclose(steps[1][1], torch.tensor([0.2, 0.1, 0.75]))
    assert used["learned:fire"].sum(0).tolist() == pytest.approx([80, 40, 300], abs=1)
    assert used["learned:fire:1.25"].sum(0).tolist() == pytest.approx([100, 50, 375], abs=1)
    # min(G·p, 1): a p of 0.75 at gain 2 looks at every gap, not more
    assert used["learned:fire:2"].sum(0).tolist() == pytest.approx([160, 80, 400], abs=1)
    gaps = torch.diff(used["learned:fire:2"][:, 0].nonzero()[:, 0])
    assert set(gaps.tolist()) <= {2, 3}  # regular spacing at 0.4


@pytest.mark.parametrize("spec", ["learned:fire:0", "learned:fire:-1", "learned:fire:x",
                                  "learned:fire:nan", "learned:fire:inf"])  # fmt: skip
def test_learned_fire_gain_must_be_a_positive_number(spec):
    with pytest.raises(ModelError, match="learned:fire"):
        parse_selection(spec)


def test_gumbel_straight_through_is_hard_forward_soft_backward():
    logits = torch.tensor([[0.3, -0.2], [1.0, 1.5]], requires_grad=True)
    y = gumbel_softmax_st(logits, temperature=0.5, generator=torch.Generator().manual_seed(0))
    assert set(y.detach().flatten().tolist()) <= {0.0, 1.0}
    assert torch.all(y.detach().sum(-1) == 1)
    y[:, VISION].sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_gumbel_training_decisions_follow_the_probability():
    logits = torch.tensor([[1.0, 0.0]]).expand(4000, 2)
    d, p = Learned().decide(
        2, 4000, logits=logits, training=True, generator=torch.Generator().manual_seed(1)
    )
    assert abs(d.mean().item() - p[0].item()) < 0.03


def test_regular_spec_rejects_policy_schedule():
    assert Regular(2).schedule(0, 3, 1)[0].shape == (1, 3)
    with pytest.raises(ModelError, match="LSTM state"):
        Learned().schedule(0, 3, 1)


def test_matched_selections_use_vision_as_often_as_the_usage():
    from vsvio.model.selection import matched_selections

    # 25 % usage: a random coin of 0.25, or vision every 4th frame
    assert matched_selections(25.0) == {"random": "random:0.2500", "regular": "regular:4",
                                        "oracle": "oracle:0.2500"}  # fmt: skip
    assert matched_selections(40.0)["regular"] == "regular:2"  # round(2.5) = 2
    # a floor of 1 %: a method that almost never looks still gets a finite schedule
    assert matched_selections(0.0)["regular"] == "regular:100"
    assert matched_selections(0.0)["random"] == "random:0.0100"
    assert matched_selections(130.0)["random"] == "random:1.0000"


def test_the_oracle_parses_but_no_model_step_can_run_it():
    sel = parse_selection("oracle:0.2")
    assert sel.spec == "oracle:0.2" and sel.privileged and sel.deterministic
    assert not parse_selection("random:0.2").privileged
    for bad in ("oracle", "oracle:0", "oracle:1.5", "oracle:x"):
        with pytest.raises(ModelError, match=repr(bad)):
            parse_selection(bad)
    with pytest.raises(ModelError, match="needs the ground truth and is evaluation-only"):
        sel.schedule(0, 3, 1)


def test_own_selection_reads_the_checkpoints_record_or_falls_back_to_learned():
    from vsvio.model.selection import own_selection

    assert own_selection({"selection": "learned:fire"}) == "learned:fire"
    assert own_selection({"selection": "full"}) == "full"
    assert own_selection({}) == own_selection(None) == "learned"
    assert own_selection({"selection": "lerned"}) == "learned"  # unreadable: the safe default
