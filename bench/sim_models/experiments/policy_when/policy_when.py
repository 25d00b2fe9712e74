"""Issue 21's experiments: does a training change teach the policy *when* to look?

Trains the tiny preset on the shipped-model recipe's worlds (bench/sim_models/make_models.py,
its ``train_data``) from the shipped flow-pretrained encoder, one named candidate at a time,
sharing a warm-up between candidates of the same group and training seed, then scores each
run on the recipe's reference test drives: t_rel and usage of the learned policy, and the
policy's anatomy (p after a used / a skipped gap, p's spread along a drive, its Spearman
correlation with speed and angular speed). Each entry of docs/policy.md names its command::

    python bench/sim_models/experiments/policy_when/policy_when.py train --work W \
        --data sim_models_work/train_data --candidate std --seed 0
    python bench/sim_models/experiments/policy_when/policy_when.py score --work W \
        --test sim_models_work/test
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import numpy as np
import typer

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # bench/sim_models, for the recipe's SCALE
from make_models import SCALE  # noqa: E402

from vsvio.variants import _fixed_after_warmup, run_config, train_or_resume  # noqa: E402

app = typer.Typer(add_completion=False)
logger = logging.getLogger("policy_when")

#: What the shipped models were trained with, stated explicitly (the model's defaults moved).
SHIPPED = ("model.policy_detach_inertial=false",)
BURN_IN = ("data.window=21", "train.burn_in=10")
#: Candidate → (warm-up group, overrides). Candidates of one group share a warm-up: their
#: warm-up stage is the same (it never runs the policy, and unused standardisation
#: statistics load either way), and so are the warm-up's weights.
CANDIDATES: dict[str, tuple[str, tuple[str, ...]]] = {
    "shipped": ("base", SHIPPED),
    "detach": ("base", ()),
    "std": ("base", ("model.policy_standardize=true",)),
    "std-lr10": ("base", ("model.policy_standardize=true", "train.optimizer.policy_lr_scale=10")),
    "std-nodetach": ("base", ("model.policy_standardize=true", *SHIPPED)),
    "bn": ("bn", ("model.policy_norm=batch",)),
    # the joint and fine-tune stages on 21-frame windows whose first 10 gaps only warm the
    # LSTM state up (train.burn_in): no fresh state, no free visual frame in the trained gaps
    "std-burn": ("base", ("model.policy_standardize=true", *BURN_IN)),
    "bn-burn": ("bn", ("model.policy_norm=batch", *BURN_IN)),
    "shipped-burn": ("base", (*SHIPPED, *BURN_IN)),
    # trained-alike baselines: warm-up shared with the std group, fixed schedule afterwards
    "random": ("base", ("model.policy_standardize=true",)),
    "regular": ("base", ("model.policy_standardize=true",)),
}


def _run_name(candidate: str, seed: int, lam: float) -> str:
    return f"{candidate}-l{lam:g}-s{seed}"


@app.command()
def train(
    work: Path = typer.Option(..., help="Experiment folder."),
    data: Path = typer.Option(..., help="The recipe's train_data root."),
    candidate: str = typer.Option(..., help=f"One of {', '.join(CANDIDATES)}."),
    seed: int = typer.Option(0, help="Training seed (train.seed)."),
    lam: float = typer.Option(6e-4, "--lambda", help="Usage weight λ."),
    selection: str = typer.Option("", help="For random/regular: the fixed selection."),
    flownet: str = typer.Option("sim-tiny-flownet", help="Encoder to start from."),
    extra: list[str] = typer.Option([], "--set", help="More overrides."),
) -> None:
    """Train one candidate (resumes if its run folder has a last.pt)."""
    from vsvio.cli._app import setup_logging

    setup_logging()
    group, overrides = CANDIDATES[candidate]
    runs = work / "runs"
    overrides = (
        f"train.flownet={flownet}", f"train.seed={seed}", f"train.loss.usage_weight={lam}",
        *overrides, *extra,
    )  # fmt: skip
    cfg = run_config(SCALE, data, work / "cache", "cpu", overrides)
    if candidate in ("random", "regular"):
        if not selection:
            raise typer.BadParameter("random/regular need --selection")
        cfg = run_config(SCALE, data, work / "cache", "cpu",
                         (*overrides, *_fixed_after_warmup(cfg, selection)))  # fmt: skip
        name = f"{candidate}-{selection.replace(':', '')}-s{seed}"
    else:
        name = _run_name(candidate, seed, lam)
    # the first run of a group and seed trains the warm-up; the others start from it
    marker = work / "warmups" / f"{group}-s{seed}.txt"
    warmup = None
    if marker.is_file():
        warmup = Path(marker.read_text().strip())
    run_dir = runs / name
    train_or_resume(cfg, run_dir, init_from=warmup)
    if warmup is None:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(str(run_dir / f"{cfg.train.stages[0].name}.pt"))
    (run_dir / "experiment.json").write_text(json.dumps(
        {"candidate": candidate, "group": group, "seed": seed, "lambda": lam,
         "selection": selection or "learned", "overrides": list(overrides),
         "warmup_from": str(warmup) if warmup else None}, indent=2))  # fmt: skip


def anatomy(decisions: np.ndarray, probs: np.ndarray, gt_poses: np.ndarray) -> dict:
    """The policy's anatomy on one drive (gaps ≥ 1, where the policy decided)."""
    from scipy.stats import spearmanr

    from vsvio.conventions import FRAME_PERIOD_S
    from vsvio.geometry import invert

    rel = invert(gt_poses[:-1]) @ gt_poses[1:]
    speed = np.linalg.norm(rel[:, :3, 3], axis=1) / FRAME_PERIOD_S
    cos = np.clip((np.trace(rel[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)
    ang = np.arccos(cos) / FRAME_PERIOD_S
    p, d = probs[1:], decisions[:-1]
    after_used, after_skip = p[d == 1].mean(), p[d == 0].mean() if (d == 0).any() else np.nan
    since = np.zeros(len(decisions), dtype=int)  # gaps since the last visual one, at gap g
    count = 0
    for g in range(len(decisions)):
        since[g] = count
        count = 1 if decisions[g] else count + 1
    by_since = {k: float(p[since[1:] == k].mean()) for k in range(1, 11) if (since[1:] == k).any()}
    return {
        "p_after_used": float(after_used),
        "p_after_skipped": float(after_skip),
        "ratio": float(after_used / after_skip),
        "p_std": float(p.std()),
        "spearman_speed": float(spearmanr(p, speed[1:]).statistic),
        "spearman_angular": float(spearmanr(p, ang[1:]).statistic),
        "p_by_since": by_since,
    }


@app.command()
def score(
    work: Path = typer.Option(..., help="Experiment folder."),
    test: Path = typer.Option(..., help="The recipe's reference test root."),
    seeds: int = typer.Option(3, help="Evaluation seeds."),
    only: str = typer.Option("", help="Score only runs whose name contains this."),
) -> None:
    """Score every finished run not yet scored into ``work/scores.jsonl``."""
    import torch

    from vsvio.data.registry import build_dataset
    from vsvio.evaluate.stream import run_sequence
    from vsvio.model import load_checkpoint
    from vsvio.model.selection import matched_selections

    torch.set_num_threads(1)
    names = ["00", "01", "02"]
    dataset = build_dataset("kitti", test, names)
    out = work / "scores.jsonl"
    done = set()
    if out.is_file():
        done = {json.loads(line)["run"] for line in out.read_text().splitlines()}
    for run_dir in sorted((work / "runs").iterdir()):
        info_file = run_dir / "experiment.json"
        if run_dir.name in done or not info_file.is_file() or only not in run_dir.name:
            continue
        info = json.loads(info_file.read_text())
        model, _ = load_checkpoint(run_dir / "last.pt")
        learned = info["selection"] == "learned"
        rows = {}
        sels = [info["selection"]]
        for sel in sels:
            runs = [run_sequence(model, dataset.sequences[n], sel, seed=s, engine="fast")
                    for n in names for s in range(seeds)]  # fmt: skip
            rows[sel] = {
                "t_rel": float(np.mean([r.metrics["t_rel"] for r in runs])),
                "t_rel_per_drive": [
                    float(np.mean([r.metrics["t_rel"] for r in runs if r.sequence == n]))
                    for n in names
                ],
                "usage": float(np.mean([r.usage for r in runs])),
            }
            if learned:
                per = [anatomy(r.decisions, r.probs, dataset.sequences[r.sequence].poses)
                       for r in runs]  # fmt: skip
                rows[sel]["anatomy"] = {
                    k: float(np.nanmean([a[k] for a in per])) for k in per[0] if k != "p_by_since"
                }
                rows[sel]["anatomy"]["p_by_since"] = {
                    k: float(np.mean([a["p_by_since"][k] for a in per if k in a["p_by_since"]]))
                    for k in range(1, 11)
                    if any(k in a["p_by_since"] for a in per)
                }
                usage = rows[sel]["usage"]
                sels.extend(matched_selections(usage).values())
        entry = {"run": run_dir.name, **info, "results": rows}
        with out.open("a") as f:
            f.write(json.dumps(entry) + "\n")
        print(json.dumps({"run": run_dir.name, **{
            s: {k: v for k, v in r.items() if k != "anatomy"} | r.get("anatomy", {})
            for s, r in rows.items()}}, indent=1))  # fmt: skip


if __name__ == "__main__":
    app()
