"""KITTI-sim's skipping models compared at one usage, with regular skipping over its phases (E44).

The recipe compares the taught policy at the usage it reaches (18 % on 06/09 for seed 0) with
baselines at the 20 % it was trained for, and regular skipping at one phase (vision on gaps
0, 5, 10, …), a single draw of where the visual gaps fall on a drive. This scores, for one
training seed:

- the policy at its own usage (``learned:fire``) and with its p scaled to the baselines'
  usage (``learned:fire:G``; G from the usage at gain 1, refined once on the same drives:
  only the usage is read, never the error);
- regular skipping at each of its five phases (``regular:5:K``), and their mean.

Seed 0 is the committed checkpoints; other seeds are ``training_seeds.py``'s variants in
``WORK/training_seeds/seed<N>/runs``. Each seed's evaluation goes to
``WORK/matched/seed<N>``, its results to ``results/matched/seed<N>.json``, and the table of
every scored seed to ``results/matched/README.md``::

    python bench/kitti_sim/experiments/matched.py --work kitti_sim_work --seeds 0,1,2

``--new-world`` scores the same test routes rendered in worlds that no run trained or chose
on (the recipe's ``data_new_world``) instead, into ``WORK/matched_new_world`` and
``results/matched/new_world/`` (E45): a new trial of the ordering, with images no run saw.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

import typer

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))  # the recipe's modules
from make_kitti_sim import SCALE, evaluate_on_test  # noqa: E402
from training_seeds import parse_seeds  # noqa: E402

OUT = HERE / "results" / "matched"
#: Each trial's drives and evaluations under WORK, and its results: 06/09 (E44), the same
#: routes in worlds no run saw (``--new-world``, E45).
TRIALS = {False: ("data", "matched", OUT),
          True: ("data_new_world", "matched_new_world", OUT / "new_world")}  # fmt: skip
PHASES = 5  # regular:5, the baselines' 20 %
TARGET_USAGE = 100.0 / PHASES


def checkpoints(work: Path, seed: int) -> dict[str, Path]:
    """The adaptive, regular and random checkpoints of one training seed, as the recipe
    scores them (the switched copies); a seed not trained yet is a usage error."""
    names = ("adaptive-u0.2", "regular", "random")
    if seed == 0:
        found = {name: HERE / "checkpoints" / f"{name}.pt" for name in names}
    else:
        runs = work / "training_seeds" / f"seed{seed}" / "runs"
        found = {name: runs / name / "reconfigured.pt" for name in names}
    if missing := [str(path) for path in found.values() if not path.is_file()]:
        raise typer.BadParameter(f"training seed {seed}: no {', '.join(missing)}; train it "
                                 "first with training_seeds.py")  # fmt: skip
    return found


def score_seed(work: Path, seed: int, drives: Path, evaluations: Path) -> dict:
    """The policy at its own usage and at the baselines', and regular at every phase, on
    the test drives under ``drives``, evaluated into ``evaluations/seed<N>``."""
    ck = checkpoints(work, seed)
    adaptive = ck["adaptive-u0.2"]
    root = evaluations / f"seed{seed}"
    methods = [("adaptive", adaptive, "learned:fire", None),
               ("random", ck["random"], f"random:{TARGET_USAGE / 100:.4f}", None)]  # fmt: skip
    methods += [(f"regular-k{k}", ck["regular"], f"regular:{PHASES}:{k}", None)
                for k in range(PHASES)]  # fmt: skip
    base = evaluate_on_test(root / "base", drives, methods, SCALE.seeds,
                            f"KITTI motion, training seed {seed}")  # fmt: skip
    usage = reached = base["methods"]["adaptive"]["mean"]["usage"]
    gain = 1.0
    for step in (1, 2):  # the usage is not quite linear in the gain: one refinement
        gain *= TARGET_USAGE / reached
        spec = f"learned:fire:{gain:.3f}"
        scaled = evaluate_on_test(root / f"gain{step}", drives,
                                  [("adaptive-matched", adaptive, spec, None)], SCALE.seeds,
                                  f"KITTI motion, training seed {seed}, {spec}")  # fmt: skip
        reached = scaled["methods"]["adaptive-matched"]["mean"]["usage"]
    m = {**base["methods"], **scaled["methods"]}

    def t(name: str) -> float:
        return m[name]["mean"]["t_rel"]

    phases = [t(f"regular-k{k}") for k in range(PHASES)]
    regular = statistics.mean(phases)
    return {
        "seed": seed,
        "adaptive": {"t_rel": t("adaptive"), "usage": usage},
        "adaptive_matched": {
            "t_rel": t("adaptive-matched"),
            "selection": m["adaptive-matched"]["selection"],
            "usage": m["adaptive-matched"]["mean"]["usage"],
        },
        "random": {"t_rel": t("random"), "usage": m["random"]["mean"]["usage"]},
        "regular_phases": phases,
        "regular": {"t_rel": regular, "phase_std": statistics.stdev(phases)},
        "gain_over_regular": 1.0 - t("adaptive-matched") / regular,
        "gain_over_regular_phase0": 1.0 - t("adaptive-matched") / phases[0],
        "gain_over_random": 1.0 - t("adaptive-matched") / t("random"),
    }


def table(rows: list[dict]) -> str:
    """One row per training seed, then mean ± std over them."""
    columns = (  # header, a row's value, whether it is a gain (shown in signed %)
        ("adaptive, own usage", lambda r: r["adaptive"]["t_rel"], False),
        ("adaptive at the baselines' usage", lambda r: r["adaptive_matched"]["t_rel"], False),
        ("random", lambda r: r["random"]["t_rel"], False),
        ("regular, phase 0", lambda r: r["regular_phases"][0], False),
        ("regular, mean of 5 phases", lambda r: r["regular"]["t_rel"], False),
        ("gain over regular (5 phases)", lambda r: r["gain_over_regular"], True),
        ("over regular, phase 0", lambda r: r["gain_over_regular_phase0"], True),
        ("over random", lambda r: r["gain_over_random"], True),
    )

    def cell(value: float, percent: bool) -> str:
        return f"{100 * value:+.1f} %" if percent else f"{value:.2f}"

    lines = ["| training seed | " + " | ".join(c[0] for c in columns) + " |",
             "|---" * (len(columns) + 1) + "|"]  # fmt: skip
    for r in rows:
        lines.append(
            f"| {r['seed']} | " + " | ".join(cell(f(r), pc) for _, f, pc in columns) + " |"
        )
    if len(rows) > 1:
        stats = []
        for _, f, pc in columns:
            values = [f(r) for r in rows]
            mean, std = statistics.mean(values), statistics.stdev(values)
            stats.append(f"{cell(mean, pc)} ± {cell(std, pc).lstrip('+')}")
        lines.append("| mean ± std | " + " | ".join(stats) + " |")
    details = []
    for r in rows:
        matched = r["adaptive_matched"]
        phases = ", ".join(f"{v:.2f}" for v in r["regular_phases"])
        details.append(f"- seed {r['seed']}: own usage {r['adaptive']['usage']:.1f} %, "
                       f"{matched['usage']:.1f} % with `{matched['selection']}`; "
                       f"regular's phases 0–4 {phases}")  # fmt: skip
    return "\n".join(lines) + "\n\n" + "\n".join(details) + "\n"


def main(
    work: Path = typer.Option(Path("kitti_sim_work"), "--work", help="The recipe's folder."),
    seeds: str = typer.Option("0", "--seeds", help="Training seeds, e.g. 0,1,2."),
    new_world: bool = typer.Option(
        False, "--new-world", help="The test routes in worlds no run saw (E45), not 06/09's."
    ),
) -> None:
    """Score the given training seeds and write the table of every scored one."""
    import torch

    from vsvio.logs import setup_logging

    torch.set_num_threads(1)  # as the recipe
    setup_logging()
    drives, evaluations, out = TRIALS[new_world]
    out.mkdir(parents=True, exist_ok=True)
    for seed in parse_seeds(seeds, "0,1,2"):
        row = score_seed(work, seed, work / drives, work / evaluations)
        (out / f"seed{seed}.json").write_text(json.dumps(row, indent=2) + "\n")
    rows = [json.loads(p.read_text()) for p in sorted(out.glob("seed*.json"))]
    where = ("the routes of 06/09 in worlds no run saw (E45)" if new_world
             else "06/09 (E44)")  # fmt: skip
    text = (
        "# The skipping models at one usage, regular over its phases\n\n"
        f"t_rel % on {where}, 10 evaluation seeds, written by `matched.py"
        f"{' --new-world' if new_world else ''}`; gains are those of the adaptive model at "
        "the baselines' usage.\n\n" + table(rows)
    )
    (out / "README.md").write_text(text)
    print(text)


if __name__ == "__main__":
    typer.run(main)
