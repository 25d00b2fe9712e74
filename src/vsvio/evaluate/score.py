"""The report's numbers for one streaming run.

Per run: t_rel (%), r_rel (deg/100m), t_rmse (m), r_rmse (deg), ATE (m, SE(3)-aligned),
scale (the Sim(3) alignment's; above 1 the estimate is short), path ratio (estimated over
true path length), usage (% of frame gaps whose visual encoder ran), GFLOPs per frame
(counted from the decisions with the model's own accounting, :mod:`vsvio.model.flops`)
and ms per frame (timed around each ``push``).
"""

from __future__ import annotations

from vsvio.evaluate.stream import SequenceRun
from vsvio.metrics import json_ready


def run_gflops(run: SequenceRun, model) -> float:
    """Counted GFLOPs per frame gap of a run: the encoder's cost times the run's usage, plus
    the rest; the policy counts only for strategies that run it (``learned``)."""
    from vsvio.model.flops import gflops_per_frame
    from vsvio.model.selection import parse_selection

    policy = parse_selection(run.selection).uses_policy
    return gflops_per_frame(model.config, run.usage / 100.0, policy=policy)


def run_row(run: SequenceRun, model) -> dict:
    """The report's numbers for one run (``None`` where there is no GT or no segment)."""
    m = run.metrics or {}
    return json_ready(
        {
            "sequence": run.sequence,
            "seed": run.seed,
            "t_rel": m.get("t_rel"),
            "r_rel": m.get("r_rel"),
            "t_rmse": m.get("t_rmse"),
            "r_rmse": m.get("r_rmse"),
            "ate": m.get("ate_rmse"),
            "scale": m.get("scale"),
            "path_ratio": m.get("path_ratio"),
            "usage": run.usage,
            "gflops": run_gflops(run, model),
            "ms_per_frame": run.ms_per_frame,
        }
    )
