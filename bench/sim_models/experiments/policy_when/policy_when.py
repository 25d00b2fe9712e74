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

from vsvio.recipes.variants import fixed_after_warmup, run_config, train_or_resume  # noqa: E402

app = typer.Typer(add_completion=False)
logger = logging.getLogger("policy_when")

#: What the shipped models were trained with, stated explicitly (the runs were made while the
#: tiny preset detached the inertial feature; it no longer does, as the shipped models).
SHIPPED = ("model.policy_detach_inertial=false",)
DETACH = ("model.policy_detach_inertial=true",)
STD = ("model.policy_standardize=true", *DETACH)
BN = ("model.policy_norm=batch", *DETACH)
BURN_IN = ("data.window=21", "train.burn_in=10")
PAPER_INIT = ("train.init=paper",)
#: Candidate → (warm-up group, overrides). Candidates of one group share a warm-up: their
#: warm-up stage is the same (it never runs the policy, and unused standardisation
#: statistics load either way), and so are the warm-up's weights.
CANDIDATES: dict[str, tuple[str, tuple[str, ...]]] = {
    "shipped": ("base", SHIPPED),
    "detach": ("base", DETACH),
    "std": ("base", STD),
    "std-lr10": ("base", (*STD, "train.optimizer.policy_lr_scale=10")),
    "std-nodetach": ("base", ("model.policy_standardize=true", *SHIPPED)),
    "bn": ("bn", BN),
    # the joint and fine-tune stages on 21-frame windows whose first 10 gaps only warm the
    # LSTM state up (train.burn_in): no fresh state, no free visual frame in the trained gaps
    "std-burn": ("base", (*STD, *BURN_IN)),
    "bn-burn": ("bn", (*BN, *BURN_IN)),
    "shipped-burn": ("base", (*SHIPPED, *BURN_IN)),
    # the policy learns each gap's measured gain of vision (both branches, greedy teacher
    # at the target usage) instead of λ's straight-through estimate (docs/policy.md P4)
    "teach": ("base", (*STD, *BURN_IN, "train.loss.policy_target=gain")),
    # the same, each gap's gain measured over it and the 4 blind gaps after it
    # the same, deciding by integrate-and-fire on p in training and when scored
    "teach-fire": (
        "base",
        (*STD, *BURN_IN, "train.loss.policy_target=gain", "train.loss.teacher_decisions=fire"),
    ),  # fmt: skip
    # the same, the pose network also learning from the untaken branch of every gap (P8)
    "teach-fire-both": (
        "base",
        (
            *STD,
            *BURN_IN,
            "train.loss.policy_target=gain",
            "train.loss.teacher_decisions=fire",
            "train.loss.branches=both",
        ),
    ),  # fmt: skip
    # the same, the policy also reading the last visual gap's correction (P10)
    "teach-fire-corr": (
        "base",
        (
            *STD,
            *BURN_IN,
            "train.loss.policy_target=gain",
            "train.loss.teacher_decisions=fire",
            "model.policy_correction=true",
        ),
    ),  # fmt: skip
    "teach-fire-h5": (
        "base",
        (
            *STD,
            *BURN_IN,
            "train.loss.policy_target=gain",
            "train.loss.teacher_decisions=fire",
            "train.loss.teacher_horizon=5",
        ),
    ),  # fmt: skip
    "teach-h5": (
        "base",
        (*STD, *BURN_IN, "train.loss.policy_target=gain", "train.loss.teacher_horizon=5"),
    ),  # fmt: skip
    "teach-lr10": (
        "base",
        (*STD, *BURN_IN, "train.loss.policy_target=gain", "train.optimizer.policy_lr_scale=10"),
    ),  # fmt: skip
    # trained-alike baselines: warm-up shared with the std group, fixed schedule afterwards
    "random": ("base", STD),
    "regular": ("base", STD),
    # the same, on the burn-in windows of std-burn and teach
    "random-burn": ("base", (*STD, *BURN_IN)),
    "regular-burn": ("base", (*STD, *BURN_IN)),
    "full-burn": ("base", (*STD, *BURN_IN)),
    # the same, trained on both branches of every gap as teach-fire-both is (P8)
    "regular-both": ("base", (*STD, *BURN_IN, "train.loss.branches=both")),
    "random-both": ("base", (*STD, *BURN_IN, "train.loss.branches=both")),
    # the group's warm-up stage alone, for a new training seed
    "warmup": ("base", (*STD, "train.stages.joint.epochs=0", "train.stages.finetune.epochs=0")),
    # the paper's initialisation (Kaiming-normal, LSTM forget-gate bias 1; P11): its own
    # warm-up, then the taught policy and the baselines trained alike from it
    "warmup-pinit": (
        "pinit",
        (*STD, *PAPER_INIT, "train.stages.joint.epochs=0", "train.stages.finetune.epochs=0"),
    ),
    "teach-fire-pinit": (
        "pinit",
        (
            *STD,
            *BURN_IN,
            *PAPER_INIT,
            "train.loss.policy_target=gain",
            "train.loss.teacher_decisions=fire",
        ),
    ),  # fmt: skip
    "regular-burn-pinit": ("pinit", (*STD, *BURN_IN, *PAPER_INIT)),
    "full-burn-pinit": ("pinit", (*STD, *BURN_IN, *PAPER_INIT)),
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
    from vsvio.logs import setup_logging

    setup_logging()
    group, overrides = CANDIDATES[candidate]
    runs = work / "runs"
    overrides = (
        f"train.flownet={flownet}", f"train.seed={seed}", f"train.loss.usage_weight={lam}",
        *overrides, *extra,
    )  # fmt: skip
    cfg = run_config(SCALE, data, work / "cache", "cpu", overrides)
    if candidate.startswith(("random", "regular", "full")):
        if not selection:
            raise typer.BadParameter("random/regular/full need --selection")
        cfg = run_config(SCALE, data, work / "cache", "cpu",
                         (*overrides, *fixed_after_warmup(cfg, selection)))  # fmt: skip
        name = f"{candidate}-{selection.replace(':', '')}-s{seed}"
    elif candidate == "warmup":
        name = f"warmup-s{seed}"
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
         "selection": selection or ("learned:fire" if "fire" in candidate else "learned"),
         "overrides": list(overrides),
         "warmup_from": str(warmup) if warmup else None}, indent=2))  # fmt: skip


def _stream(model, frames, start_pose, selection: str, seed: int):
    """Decisions, probabilities and poses of one streaming run over decoded frames."""
    from vsvio.inference import StreamingVIO

    vio = StreamingVIO(model, selection=selection, seed=seed, engine="fast", dtype="fp32")
    vio.reset(initial_pose=start_pose)
    results = [vio.push(image, imu) for image, imu in frames]
    poses = np.stack([start_pose, *[r.pose for r in results[1:]]])
    decisions = np.array([int(bool(r.used_visual)) for r in results[1:]])
    probs = np.array([np.nan if r.p_visual is None else r.p_visual for r in results[1:]])
    return decisions, probs, poses


def _drives(test: Path, names: list[str]) -> dict:
    """Each test drive's sequence and its frames, decoded once (decoding dominated a run)."""
    from vsvio.data.registry import build_dataset

    sequences = build_dataset("kitti", test, names).sequences
    return {n: (sequences[n], [(f.image, f.imu) for f in sequences[n].frames()]) for n in names}


@app.command()
def score(
    work: Path = typer.Option(..., help="Experiment folder."),
    test: Path = typer.Option(..., help="The recipe's reference test root."),
    seeds: int = typer.Option(3, help="Evaluation seeds."),
    only: str = typer.Option("", help="Score only runs whose name contains this."),
) -> None:
    """Score every finished run not yet scored into ``work/scores.jsonl``: t_rel and usage of
    its selection (for learned runs also the anatomy, and random/regular at its usage with
    the same weights)."""
    import torch

    from vsvio.evaluate.anatomy import policy_anatomy
    from vsvio.metrics import trajectory_metrics
    from vsvio.model import load_checkpoint
    from vsvio.model.selection import matched_selections

    torch.set_num_threads(1)
    drives = _drives(test, ["00", "01", "02"])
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
        rows, sels = {}, [info["selection"]]
        for sel in sels:
            t_rel, usage, per = {n: [] for n in drives}, [], []
            for name, (seq, frames) in drives.items():
                for s in range(seeds):
                    decisions, probs, poses = _stream(model, frames, seq.poses[0], sel, s)
                    t_rel[name].append(trajectory_metrics(seq.poses, poses)["t_rel"])
                    usage.append(100.0 * decisions.mean())
                    if sel.startswith("learned"):
                        per.append(policy_anatomy(decisions, probs, seq.poses))
            rows[sel] = {
                "t_rel": float(np.mean([v for vs in t_rel.values() for v in vs])),
                "t_rel_per_drive": [float(np.mean(vs)) for vs in t_rel.values()],
                "usage": float(np.mean(usage)),
            }
            if per:
                rows[sel]["anatomy"] = {
                    k: float(np.nanmean([a[k] for a in per]))
                    for k in per[0] if k != "since_last_visual"
                }  # fmt: skip
                rows[sel]["anatomy"]["p_by_since"] = np.nanmean(
                    [a["since_last_visual"]["mean"] for a in per], axis=0
                ).tolist()
                matched = matched_selections(rows[sel]["usage"])
                sels.extend([matched["random"], matched["regular"]])  # the oracle: vsvio evaluate
        entry = {"run": run_dir.name, **info, "results": rows}
        with out.open("a") as f:
            f.write(json.dumps(entry) + "\n")
        print(json.dumps({"run": run_dir.name, **rows}, default=float))


@app.command("anatomy")
def anatomy_command(
    checkpoints: list[Path] = typer.Argument(..., help="last.pt files to stream."),
    test: Path = typer.Option(..., help="The recipe's reference test root."),
    drive: str = typer.Option("00", help="Test drive."),
    seed: int = typer.Option(0, help="Seed of the Bernoulli decisions."),
) -> None:
    """Quick look: usage and anatomy of ``learned`` on one drive."""
    import torch

    from vsvio.evaluate.anatomy import policy_anatomy
    from vsvio.model import load_checkpoint

    torch.set_num_threads(1)
    seq, frames = _drives(test, [drive])[drive]
    for path in checkpoints:
        model, _ = load_checkpoint(path)
        decisions, probs, _ = _stream(model, frames, seq.poses[0], "learned", seed)
        found = policy_anatomy(decisions, probs, seq.poses)
        found["p_by_since"] = [round(v, 3) for v in found.pop("since_last_visual")["mean"]]
        print(json.dumps({"run": path.parent.name, "usage": round(100 * decisions.mean(), 1),
                          **{k: round(v, 3) if isinstance(v, float) else v
                             for k, v in found.items()}}))  # fmt: skip


if __name__ == "__main__":
    app()
