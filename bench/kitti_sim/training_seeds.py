"""The KITTI-motion benchmark's spread across *training* seeds.

The recipe (make_kitti_sim.py) trains each variant once, with ``train.seed=0``, and scores it
with 10 evaluation seeds: the ± in its tables is the spread of the policy's and the random
baseline's draws, not of training. This script retrains, with other training seeds, what the
benchmark's conclusions compare: a warm-up, the kept λ's adaptive run, full modality, and
random and regular skipping matched to that run's validation usage. Each is scored on 06
and 09 with 10 evaluation seeds as the recipe does, and the table puts every training seed
(the recipe's own committed run as seed 0) side by side with the mean and spread.

Run from the repository root after the recipe, in the same working folder (it reuses the
renders and the frame cache)::

    python bench/kitti_sim/training_seeds.py --work kitti_sim_work --seeds 1,2

Each seed's runs resume like the recipe's; two seeds may run at once as two processes
(``--seeds 1`` and ``--seeds 2``, ``--no-report``). Each scored seed is committed to
``results/seed<N>/`` (its ``results.json``, report, and every run's config and log), and
``--tabulate`` writes ``results/training_seeds.{json,md}`` from those files alone, without
the working folder::

    python bench/kitti_sim/training_seeds.py --seeds 1,2 --tabulate
"""

from __future__ import annotations

import json
import logging
import shutil
import statistics
from dataclasses import replace
from pathlib import Path

import typer
from make_kitti_sim import HERE, KITTI, SCALE, evaluate_variants, kept_method, render_stage

from vsvio.recipes.demo import PRETRAINED_ENCODER
from vsvio.recipes.variants import train_variants

logger = logging.getLogger("vsvio.speed.kitti_sim")

#: The methods compared across training seeds (``results.json`` names): the kept λ's run
#: is named ``adaptive-<λ>`` there and ``adaptive`` here.
METHODS = ("full", "adaptive", "random", "regular", "imu-only-full")


def seed_scale(seed: int, kept_lambda: float | None, overrides: tuple[str, ...] = ()):
    """The recipe's scale with training seed ``seed``, the kept λ only and ``overrides``
    (config ``a.b=c``) last."""
    return replace(
        SCALE,
        lambdas=() if kept_lambda is None else (kept_lambda,),  # None: the taught run
        train_overrides=(*SCALE.train_overrides, f"train.seed={seed}", *overrides),
    )


def parse_seeds(text: str, example: str) -> list[int]:
    """``"1,2"`` → ``[1, 2]``; anything else is a usage error naming ``example``."""
    try:
        return [int(s) for s in text.split(",")]
    except ValueError:
        raise typer.BadParameter(f"{text!r}: expected training seeds such as {example}") from None


def train_and_score(work: Path, seed: int, scale, root: Path, title: str,
                    under: Path | None = None) -> dict:  # fmt: skip
    """Train ``scale``'s variants under ``root/runs`` (resuming), score them on 06 and 09
    as the recipe does into ``root/eval``, commit them (:func:`commit_seed`); the results."""
    variants = train_variants(scale, work / "data", work / "cache", root / "runs",
                              flownet=PRETRAINED_ENCODER)  # fmt: skip
    results = evaluate_variants(root / "eval", work / "data", variants, SCALE.seeds, title)
    commit_seed(seed, root / "eval", root / "runs", under=under)
    return results


def summary(results: dict) -> dict:
    """t_rel (mean over evaluation seeds) and usage of each compared method, and the three
    ratios the issue's goals are about."""
    kept = kept_method(results)
    methods = results["methods"]
    rows = {}
    for name in METHODS:
        m = methods[kept if name == "adaptive" else name]
        rows[name] = {"t_rel": m["mean"]["t_rel"], "usage": m["mean"]["usage"],
                      "selection": m["selection"]}  # fmt: skip
    t = {name: row["t_rel"] for name, row in rows.items()}
    return {
        "methods": rows,
        "adaptive_over_full": t["adaptive"] / t["full"],
        "gain_over_random": 1.0 - t["adaptive"] / t["random"],
        "gain_over_regular": 1.0 - t["adaptive"] / t["regular"],
    }


def spread_markdown(per_seed: dict[int, dict]) -> str:
    """One column per training seed, then mean ± std across them."""
    seeds = sorted(per_seed)

    def stats(values: list[float], digits: int, percent: bool = False) -> list[str]:
        scale = 100.0 if percent else 1.0
        cells = [f"{scale * v:.{digits}f}" for v in values]
        mean, std = statistics.mean(values), statistics.stdev(values)
        return [*cells, f"**{scale * mean:.{digits}f} ± {scale * std:.{digits}f}**"]

    head = ["", *[f"train seed {s}" for s in seeds], "mean ± std"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in METHODS:
        t = [per_seed[s]["methods"][name]["t_rel"] for s in seeds]
        lines.append("| " + " | ".join([f"t_rel `{name}` %", *stats(t, 2)]) + " |")
    usage = [per_seed[s]["methods"]["adaptive"]["usage"] for s in seeds]
    lines.append("| " + " | ".join(["usage `adaptive` %", *stats(usage, 1)]) + " |")
    sel = [f"`{per_seed[s]['methods']['random']['selection']}`, "
           f"`{per_seed[s]['methods']['regular']['selection']}`" for s in seeds]  # fmt: skip
    lines.append("| " + " | ".join(["matched baselines", *sel, ""]) + " |")
    for key, label, percent in (
        ("adaptive_over_full", "adaptive / full (goal ≤ 1.1)", False),
        ("gain_over_random", "gain over random % (goal ≥ 15)", True),
        ("gain_over_regular", "gain over regular % (goal ≥ 15)", True),
    ):
        values = [per_seed[s][key] for s in seeds]
        lines.append(
            "| " + " | ".join([label, *stats(values, 1 if percent else 2, percent)]) + " |"
        )
    return "\n".join(lines) + "\n"


def commit_seed(seed: int, eval_dir: Path, runs: Path, under: Path | None = None) -> None:
    """Copy a scored seed's results and its runs' config and log into ``results/seed<N>/``
    (or ``under/seed<N>/``)."""
    target = (under or HERE / "results") / f"seed{seed}"
    target.mkdir(parents=True, exist_ok=True)
    for file in ("results.json", "report.md"):
        shutil.copy(eval_dir / file, target / file)
    for run in sorted(p for p in runs.iterdir() if (p / "config.yaml").is_file()):
        (target / "runs" / run.name).mkdir(parents=True, exist_ok=True)
        for file in ("config.yaml", "train.log"):
            if (run / file).is_file():
                shutil.copy(run / file, target / "runs" / run.name / file)


def committed_results(seed: int) -> dict:
    """The results of training seed ``seed`` as committed (seed 0: the recipe's own)."""
    path = HERE / "results" / ("results.json" if seed == 0 else f"seed{seed}/results.json")
    if not path.is_file():
        raise typer.BadParameter(
            f"{path}: no committed results for training seed {seed}; train it first "
            "(without --tabulate)"
        )
    return json.loads(path.read_text())


def main(
    work: Path = typer.Option(
        Path("kitti_sim_work"), "--work", help="The recipe's working folder."
    ),
    kitti: Path = typer.Option(KITTI, "--kitti", help="KITTI poses/ and imus/ folder."),
    seeds: str = typer.Option("1,2", "--seeds", help="Training seeds besides the recipe's 0."),
    report: bool = typer.Option(
        True, "--report/--no-report", help="Write results/training_seeds.*"
    ),
    tabulate: bool = typer.Option(
        False, "--tabulate", help="Train nothing: tabulate the committed results/seed<N>/."
    ),
) -> None:
    """Retrain the compared variants with other training seeds and tabulate the spread."""
    extra = parse_seeds(seeds, "1,2")
    if any(s <= 0 for s in extra):
        raise typer.BadParameter("seed 0 is the recipe's own run: give seeds from 1 on")
    from vsvio.logs import setup_logging

    setup_logging()
    if tabulate:
        write_report({seed: summary(committed_results(seed)) for seed in (0, *extra)})
        return
    import torch

    torch.set_num_threads(1)  # as the recipe: one thread for evaluation too
    committed = committed_results(0)
    manifest = json.loads((HERE / "checkpoints" / "manifest.json").read_text())["models"]
    kept_lambda = next(m["lambda"] for m in manifest.values() if m.get("kept"))
    render_stage(work, kitti, "train")
    render_stage(work, kitti, "test")
    per_seed = {0: summary(committed)}
    for seed in extra:
        root = work / "training_seeds" / f"seed{seed}"
        title = f"KITTI motion, rendered camera: 06 and 09, training seed {seed}"
        per_seed[seed] = summary(
            train_and_score(work, seed, seed_scale(seed, kept_lambda), root, title)
        )
    if report:
        write_report(per_seed)


def write_report(per_seed: dict[int, dict], out: Path = HERE / "results") -> None:
    """``out/training_seeds.{json,md}`` from each training seed's summary."""
    (out / "training_seeds.json").write_text(json.dumps(per_seed, indent=2) + "\n")
    (out / "training_seeds.md").write_text(spread_markdown(per_seed))
    logger.info("wrote %s", out / "training_seeds.md")


if __name__ == "__main__":
    typer.run(main)
