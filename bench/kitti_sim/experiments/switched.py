"""KITTI-sim's compared variants trained with ``model.inertial_with_vision=false`` (E33).

``training_seeds.py``'s protocol (a warm-up, the taught adaptive run at 20 % usage, full,
and random and regular trained alike; 06 and 09 scored with 10 evaluation seeds) with the
inertial feature fed to the LSTM on blind gaps only, in every run. Each training seed's
results, report, configs and logs are committed to ``results/switched/seed<N>/`` and the
table beside the recipe's to ``results/switched/training_seeds.md``.

Run from the repository root after the recipe, in its working folder (renders, frame
cache)::

    python bench/kitti_sim/experiments/switched.py --work kitti_sim_work --seeds 0,1,2

(about 25 minutes a seed on one core; two seeds may run at once as two processes, then
``--tabulate`` writes the table from the committed files.)
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import typer

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the recipe's modules
from make_kitti_sim import KITTI, render_stage  # noqa: E402
from training_seeds import (  # noqa: E402
    parse_seeds,
    seed_scale,
    summary,
    train_and_score,
    write_report,
)

SWITCH = "model.inertial_with_vision=false"
OUT = Path(__file__).resolve().parents[1] / "results" / "switched"


def main(
    work: Path = typer.Option(Path("kitti_sim_work"), "--work", help="The recipe's folder."),
    kitti: Path = typer.Option(KITTI, "--kitti", help="KITTI poses/ and imus/ folder."),
    seeds: str = typer.Option("0,1,2", "--seeds", help="Training seeds."),
    tabulate: bool = typer.Option(
        False, "--tabulate", help="Train nothing: tabulate the committed seeds."
    ),
) -> None:
    """Train and score the variants with the switch, one training seed after another."""
    chosen = parse_seeds(seeds, "0,1,2")
    from vsvio.logs import setup_logging

    setup_logging()
    if not tabulate:
        import torch

        torch.set_num_threads(1)  # as the recipe
        render_stage(work, kitti, "train")
        render_stage(work, kitti, "test")
        for seed in chosen:
            # None: the taught run, as the recipe; every run switched, none after training
            scale = replace(seed_scale(seed, None, (SWITCH,)), full_overrides=(),
                            reconfigure_reduced=())  # fmt: skip
            title = f"KITTI motion, rendered camera: 06 and 09, training seed {seed}, {SWITCH}"
            train_and_score(work, seed, scale, work / "switched" / f"seed{seed}", title, OUT)
    done = [s for s in chosen if (OUT / f"seed{s}" / "results.json").is_file()]
    if len(done) >= 2:
        per_seed = {s: summary(json.loads((OUT / f"seed{s}" / "results.json").read_text()))
                    for s in done}  # fmt: skip
        write_report(per_seed, OUT)


if __name__ == "__main__":
    typer.run(main)
