"""The run plan of an evaluation: every method to stream, with its seeds, decided up front.

The matched baselines of the paper's Table 3 (``random:P`` and ``regular:N:any``, regular
skipping at a random phase, at an adaptive method's measured usage) are planned like the
rest. Only their selection waits for the measurement: :meth:`PlannedMethod.resolve` reads it
from the results of the method they match, which the plan puts right before them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from vsvio.errors import EvaluationError
from vsvio.evaluate.methods import MethodSpec, is_adaptive, is_deterministic, is_privileged


@dataclass(frozen=True)
class PlannedMethod:
    """One method of the plan.

    Attributes:
        name: the method's name in the report (``NAME@random`` for a matched baseline).
        checkpoint: the model file.
        selection: the selection string; ``None`` for a matched baseline until resolved.
        seeds: the seeds it runs with (only the first for a deterministic selection).
        matched_to: ``{"method": NAME, "usage": %}`` of a baseline given with a usage.
        baseline: ``"random"``, ``"regular"`` or ``"oracle"`` for a matched baseline the
            plan added.
        target: the method whose measured usage a planned baseline matches.
    """

    name: str
    checkpoint: Path
    selection: str | None
    seeds: tuple[int, ...]
    matched_to: dict | None = None
    baseline: str | None = None
    target: str | None = None

    def resolve(self, results: Mapping[str, dict]) -> tuple[str, dict | None]:
        """``(selection, matched_to)``; a planned baseline reads its target's mean usage
        (in ``results``, the method entries evaluated so far)."""
        if self.baseline is None:
            return str(self.selection), self.matched_to
        from vsvio.model.selection import matched_selections, parse_selection

        usage = results[str(self.target)]["mean"]["usage"]
        selection = matched_selections(usage)[self.baseline]
        if self.baseline == "regular":
            # One phase is one draw of where the visual gaps fall, and the phases of one
            # model differ by as much as a policy gains (docs/generalization.md E44): over
            # the seeds, a phase each, the baseline is their mean.
            selection = parse_selection(f"{selection}:any").spec
        return selection, {"method": self.target, "usage": usage}


def seed_list(seeds: int | list[int]) -> list[int]:
    """A seed count ``n`` → ``[0 … n-1]``; explicit seeds pass through as ints."""
    out = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not out:
        raise EvaluationError("seeds: need at least one seed")
    return out


def plan_methods(
    spec: MethodSpec, seeds: list[int], matched: bool, oracle: bool = False
) -> list[PlannedMethod]:
    """Every method of ``spec`` in order; with ``matched``, each adaptive method (not itself
    a baseline) is followed by ``NAME@random`` and ``NAME@regular`` (every seed), and with
    ``oracle`` by the privileged ``NAME@oracle`` (once)."""
    plan = []
    baselines = [("random", seeds), ("regular", seeds)] if matched else []
    baselines += [("oracle", seeds[:1])] if oracle else []
    for name, (checkpoint, selection, matched_to) in spec.items():
        run_seeds = tuple(seeds[:1] if is_deterministic(selection) else seeds)
        plan.append(PlannedMethod(name, checkpoint, selection, run_seeds, matched_to))
        if matched_to is None and is_adaptive(selection):
            for baseline, baseline_seeds in baselines:
                plan.append(
                    PlannedMethod(
                        f"{name}@{baseline}",
                        checkpoint,
                        None,
                        tuple(baseline_seeds),
                        baseline=baseline,
                        target=name,
                    )
                )
    return plan


def planned_frames(plan: list[PlannedMethod], frames: int) -> int:
    """Frames the plan will push when one pass over the sequences is ``frames`` frames
    (an oracle counts as its most passes)."""
    from vsvio.evaluate.oracle import MAX_PASSES

    def passes(method: PlannedMethod) -> int:
        oracle = method.baseline == "oracle" or (
            method.selection is not None and is_privileged(method.selection)
        )
        return MAX_PASSES if oracle else 1

    return sum(len(method.seeds) * passes(method) for method in plan) * frames
