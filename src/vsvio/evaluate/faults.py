"""Robustness: every method of an evaluation streamed again under each sensor fault.

After the clean runs, each fault of ``--degrade`` (one condition each) replays every method
(matched baselines included, with the selection they were resolved to) over the same
sequences and seeds, through :class:`vsvio.evaluate.degrade.DegradedSequence`. The degraded data
depend on the seed and the fault only, so all methods meet the same faulty frames and IMU.
Runs are written under ``faults/FAULT/METHOD/seedK/``; the aggregates become
``results["robustness"]`` (see :mod:`vsvio.report.robustness`).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Sequence
from pathlib import Path

from vsvio.evaluate.degrade import DegradedSequence, Fault
from vsvio.evaluate.methods import method_slug
from vsvio.evaluate.oracle import run_selection
from vsvio.evaluate.run_files import write_run_files
from vsvio.evaluate.score import run_row

logger = logging.getLogger(__name__)

#: The name of the clean condition in ``results["robustness"]`` (the runs of Tables 1–3).
CLEAN = "none"


def check_faults(faults: Sequence[Fault], dataset, names: list[str]) -> None:
    """Refuse, before anything runs, a fault whose frames lie beyond a sequence."""
    for fault in faults:
        for name in names:
            fault.check_length(len(dataset.sequences[name]), name)


def fault_slug(fault: Fault) -> str:
    """A folder name for a fault: ``blur:9@200-260`` → ``blur_9_200-260``."""
    return re.sub(r"[^A-Za-z0-9.-]+", "_", fault.spec).strip("_")


def evaluate_faults(
    faults: Sequence[Fault],
    results: dict,
    dataset,
    names: list[str],
    model_for: Callable[[Path], object],
    device: str,
    out_dir: Path,
    on_frame: Callable[[], None] | None = None,
    engine=None,
) -> dict:
    """Stream every method of ``results["methods"]`` under each fault; return the robustness
    part of the results (``{"faults": [...], "methods": {NAME: {...}}}``); ``engine`` as in
    :func:`vsvio.evaluate.oracle.run_selection`."""
    from vsvio.report.summary import aggregate_runs

    robustness: dict = {"faults": [CLEAN] + [f.spec for f in faults], "methods": {}}
    for name, entry in results["methods"].items():
        robustness["methods"][name] = {
            "selection": entry["selection"],
            "faults": {CLEAN: {k: entry[k] for k in ("mean", "std", "sequences")}},
        }
    for fault in faults:
        for name, entry in results["methods"].items():
            model = model_for(Path(entry["checkpoint"]))
            rows = []
            for seq in names:
                for seed in entry["seeds"]:
                    degraded = DegradedSequence(dataset.sequences[seq], [fault], seed)
                    run = run_selection(
                        model, degraded, entry["selection"], seed, device, on_frame=on_frame,
                        engine=engine,
                    )  # fmt: skip
                    folder = out_dir / "faults" / fault_slug(fault) / method_slug(name)
                    write_run_files(run, folder / f"seed{seed}")
                    rows.append(run_row(run, model))
                    logger.info("%s %s %s seed %d: usage %.1f %%", fault.spec, name, seq, seed,
                                run.usage)  # fmt: skip
            robustness["methods"][name]["faults"][fault.spec] = {
                "runs": rows,
                **aggregate_runs(rows, names),
            }
    return robustness
