"""Which selections the evaluation treats as the policy's (anatomy, matched baselines)."""

from __future__ import annotations

import pytest

from vsvio.evaluate.methods import is_adaptive


@pytest.mark.parametrize(
    ("spec", "adaptive"),
    [("learned", True), ("learned:0.3", True), ("learned:fire", True), ("learned:fire:1.2", True),
     ("full", False),
     ("random:0.2", False), ("regular:5", False), ("oracle:0.2", False)],
)  # fmt: skip
def test_every_selection_that_runs_the_policy_is_adaptive(spec, adaptive):
    assert is_adaptive(spec) is adaptive
