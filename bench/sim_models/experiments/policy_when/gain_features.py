"""Issue 21: what predicts the gaps where vision pays? (docs/policy.md P9)

The greedy oracle finds 14–59 % to gain over regular spacing, the taught policy about 2–5 %,
and its cross-entropy barely beats a constant's. Either the gain of vision at a gap can be
predicted from what a deployed policy could know, and the policy lacks an input, or it
cannot, and no policy gets near the oracle. This script measures which.

It streams a checkpoint over drives with its own selection (``learned:fire`` for the taught
models), and at every gap also runs the branch not taken (as the oracle does, one step
from the same state), so each gap has its gain of vision ``error without − error with``
(the training loss's weighting). Beside the gain it records features:

- observable at decision time: the policy's p; gaps since the last visual gap; the size of
  the last visual gap's correction (how far the two branches' poses were apart there,
  ``|pose with − pose without|`` in the same weighting: the "drift" a vision step removed);
  the previous gap's estimated speed; the IMU window's gyro and accelerometer spread;
- privileged (ground truth): speed and angular speed.

It reports, pooled over the drives, each feature's Spearman correlation with the gain and
its AUC for the gaps whose gain is in the top ``usage`` share (the ones an oracle at that
usage would pick), and the leave-one-drive-out AUC of a linear score over all observable
features (fitted on ranks by least squares)::

    python bench/sim_models/experiments/policy_when/gain_features.py features \
        --data sim_models_work/test --sequences 00,01,02 \
        --checkpoint /work/exp/pw/runs/teach-fire-l0-s0/last.pt --out results/gain_s0.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import typer
from scipy.stats import mannwhitneyu, rankdata, spearmanr

from vsvio.data.kitti import load_kitti_sequence
from vsvio.data.preprocess import resize_uint8
from vsvio.engine.reference import ReferenceEngine
from vsvio.evaluate.oracle import gap_error
from vsvio.geometry import relative_poses
from vsvio.inference import StreamingVIO
from vsvio.model import load_checkpoint
from vsvio.model.selection import parse_selection, vision_probability

app = typer.Typer(add_completion=False)

OBSERVABLE = ("p", "since", "last_correction", "prev_speed", "gyro", "accel_spread")
PRIVILEGED = ("speed", "angular_speed")


class BothBranches(ReferenceEngine):
    """The reference engine deciding by its selection, with the other branch run as well."""

    name = "both-branches"

    def __init__(self, model, device="cpu") -> None:
        super().__init__(model, device=device)
        self.records: list[dict] = []

    def step(self, imu, selection, step, generator, camera_ok=True):
        self.begin(imu)
        logits = self.logits() if selection.uses_policy and step > 0 else None
        decision, prob = selection.decide(
            step, 1, logits=logits, training=False, generator=generator, device=self.device
        )
        p = float("nan") if logits is None else float(vision_probability(logits)[0])
        used = bool(decision[0] > 0.5) and camera_ok  # the camera check, as every engine
        self.encode()
        with_vision, state_with = self.advance(True)
        without, state_without = self.advance(False)
        self._hc = state_with if used else state_without
        window = imu.cpu().numpy()
        gyro, accel = window[:, 3:6], window[:, 0:3]
        self.records.append({"used": used, "p": p, "with": with_vision, "without": without,
                             "gyro": float(np.linalg.norm(gyro.mean(0))),
                             "accel_spread": float(np.linalg.norm(accel.std(0)))})  # fmt: skip
        return (with_vision if used else without), used, float(prob[0])


def stream(model, sequence, engine, selection: str = "full", seed: int = 0):
    """Push every frame of ``sequence`` through ``engine``: the poses ``(N, 4, 4)`` (the
    first is the ground truth's) and each gap's decision."""
    vio = StreamingVIO(model, selection=parse_selection(selection), device="cpu", engine=engine,
                       seed=seed)  # fmt: skip
    vio.reset(initial_pose=sequence.poses[0])
    size = tuple(model.config.image_size)
    frames = list(sequence.frames())
    vio.push_resized(resize_uint8(frames[0].image, size), None)
    poses, used = [sequence.poses[0]], []
    for frame in frames[1:]:
        result = vio.push_resized(resize_uint8(frame.image, size), frame.imu)
        poses.append(result.pose)
        used.append(result.used_visual)
    return np.asarray(poses), np.asarray(used, dtype=bool)


def drive_table(model, sequence, selection: str, seed: int) -> dict[str, np.ndarray]:
    """Every gap of one drive (the forced first one left out): gain and features."""
    engine = BothBranches(model)
    stream(model, sequence, engine, selection, seed)
    gt = relative_poses(sequence.poses)
    rows = engine.records
    dt = float(np.median(np.diff(sequence.timestamps)))
    out: dict[str, list] = {k: [] for k in ("gain", "used", *OBSERVABLE, *PRIVILEGED)}
    since, correction = 0, 0.0
    for k, r in enumerate(rows):
        if k > 0:
            out["gain"].append(gap_error(r["without"], gt[k]) - gap_error(r["with"], gt[k]))
            out["used"].append(r["used"])
            out["p"].append(r["p"])
            out["since"].append(since)
            out["last_correction"].append(correction)
            previous = rows[k - 1]["with" if rows[k - 1]["used"] else "without"]
            out["prev_speed"].append(np.linalg.norm(previous[3:]) / dt)
            out["gyro"].append(r["gyro"])
            out["accel_spread"].append(r["accel_spread"])
            out["speed"].append(np.linalg.norm(gt[k][3:]) / dt)
            out["angular_speed"].append(np.linalg.norm(gt[k][:3]) / dt)
        if r["used"]:
            since, correction = 1, float(gap_error(r["with"], r["without"]))
        else:
            since += 1
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def auc(score: np.ndarray, positive: np.ndarray) -> float:
    """The probability that a positive gap scores above a negative one."""
    pos, neg = score[positive], score[~positive]
    if not len(pos) or not len(neg):
        return float("nan")
    return float(mannwhitneyu(pos, neg).statistic / (len(pos) * len(neg)))


def top_share(gain: np.ndarray, usage: float) -> np.ndarray:
    """The gaps whose gain ranks in the top ``usage`` share (of their drive)."""
    return gain >= np.quantile(gain, 1.0 - usage)


def linear_rank_score(train: list[dict], test: dict, names: tuple[str, ...]) -> np.ndarray:
    """A least-squares fit of the gain's rank on the features' ranks, scored on ``test``."""

    def design(table):
        cols = [rankdata(table[n]) / len(table[n]) for n in names]
        return np.column_stack([*cols, np.ones(len(table["gain"]))])

    x = np.vstack([design(t) for t in train])
    y = np.concatenate([rankdata(t["gain"]) / len(t["gain"]) for t in train])
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    return design(test) @ coef


def held_out_aucs(tables: list[dict], names: tuple[str, ...], usage: float) -> list[float]:
    """Each drive's AUC of the linear rank score fitted on the other drives."""
    return [
        auc(linear_rank_score(tables[:i] + tables[i + 1 :], t, names), top_share(t["gain"], usage))
        for i, t in enumerate(tables)
    ]


def load_model_and_drives(checkpoint: Path, data: Path, sequences: str):
    """The checkpoint's model in eval mode (one thread) and the drives, with their poses."""
    torch.set_num_threads(1)
    model, _ = load_checkpoint(checkpoint)
    model.eval()
    names = [s for s in sequences.split(",") if s]
    return model, [load_kitti_sequence(data, n, require_poses=True) for n in names]


@app.command()
def features(
    data: Path = typer.Option(..., help="KITTI-layout root of the drives."),
    sequences: str = typer.Option(..., help="Comma-separated drives."),
    checkpoint: Path = typer.Option(..., help="A taught model's checkpoint."),
    selection: str = typer.Option("learned:fire", help="How the stream decides."),
    usage: float = typer.Option(0.2, help="The share of gaps counted as vision's best."),
    seed: int = typer.Option(0, help="The selection's seed (fire's starting charge)."),
    out: Path = typer.Option(..., help="JSON file for the figures."),
) -> None:
    """Gain of vision per gap against the features a policy has, and the privileged ones."""
    model, drives = load_model_and_drives(checkpoint, data, sequences)
    names = [d.name for d in drives]
    with torch.no_grad():
        tables = [drive_table(model, drive, selection, seed) for drive in drives]
    pooled = {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}
    positive = np.concatenate([top_share(t["gain"], usage) for t in tables])
    figures = {"checkpoint": str(checkpoint), "data": str(data), "sequences": names,
               "selection": selection, "usage": usage, "gaps": int(len(pooled["gain"])),
               "visual_share": float(pooled["used"].mean()),
               "gain_positive_share": float((pooled["gain"] > 0).mean()),
               "features": {}}  # fmt: skip
    for feature in (*OBSERVABLE, *PRIVILEGED):
        values = pooled[feature]
        figures["features"][feature] = {
            "spearman_with_gain": float(spearmanr(values, pooled["gain"]).statistic),
            "auc_top": auc(values, positive),
        }
    held_out = held_out_aucs(tables, OBSERVABLE, usage)
    figures["observable_linear_auc_held_out"] = held_out
    # the policy's own p on each drive, to set beside the held-out linear scores
    figures["p_auc_by_drive"] = [auc(t["p"], top_share(t["gain"], usage)) for t in tables]
    figures["all_linear_auc_held_out"] = held_out_aucs(tables, (*OBSERVABLE, *PRIVILEGED), usage)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=1) + "\n")
    print(f"{figures['gaps']} gaps, vision on {100 * figures['visual_share']:.1f} %")
    for feature, f in figures["features"].items():
        print(f"  {feature:16s} spearman {f['spearman_with_gain']:+.3f}  AUC {f['auc_top']:.3f}")
    print("  p alone, by drive, AUC:", " ".join(f"{a:.3f}" for a in figures["p_auc_by_drive"]))
    print("  linear, observable, held-out AUC:", " ".join(f"{a:.3f}" for a in held_out))
    print("  linear, with privileged, held-out AUC:",
          " ".join(f"{a:.3f}" for a in figures["all_linear_auc_held_out"]))  # fmt: skip


class RuleFire(ReferenceEngine):
    """Integrate-and-fire on a rate a rule sets at each gap (the ``probe`` command).

    Rules: ``regular`` (0.2 every gap), ``policy`` (the policy's p: ``learned:fire``),
    ``correction:A`` (0.2 · (1 + A · (q − ½)), q the rank of the last visual gap's correction
    among the drive's corrections so far, in [0, 1]: a factor of mean 1, so the usage stays
    near 0.2, and never 0, so the stream never stops looking) and ``policy-correction:A``
    (p times the same factor). The correction needs the blind branch at visual gaps only:
    one LSTM step with a zero visual feature, no encoder.
    """

    name = "rule-fire"

    def __init__(self, model, rule: str, charge: float) -> None:
        super().__init__(model, device="cpu")
        self.rule, _, arg = rule.partition(":")
        self.alpha = float(arg or 1.0)
        self.charge, self.last, self.corrections = charge, None, []

    def rate(self) -> float:
        if self.rule == "regular":
            return 0.2
        p = float(vision_probability(self.logits())[0])
        if self.rule == "policy":
            return p
        rank = float(np.mean(np.asarray(self.corrections) <= self.last))  # the last's, causal
        factor = 1.0 + self.alpha * (rank - 0.5)
        return 0.2 * factor if self.rule == "correction" else p * factor

    def step(self, imu, selection, step, generator, camera_ok=True):
        self.begin(imu)
        used = step == 0
        if not used:
            self.charge += self.rate()
            used = self.charge >= 1.0
            self.charge -= float(used)
        if not (used and camera_ok):
            return self.update(False), False, float("nan")
        self.encode()
        without, _ = self.advance(False)
        pose = self.update(True)
        self.last = float(gap_error(pose, without))
        self.corrections.append(self.last)
        return pose, True, float("nan")


@app.command()
def probe(
    data: Path = typer.Option(..., help="KITTI-layout root of the drives."),
    sequences: str = typer.Option(..., help="Comma-separated drives."),
    checkpoint: Path = typer.Option(..., help="A taught model's checkpoint."),
    rules: str = typer.Option("regular,policy,correction:1,policy-correction:1"),
    seeds: int = typer.Option(3, help="Starting charges drawn per drive (seeds 0 … N-1)."),
    out: Path = typer.Option(..., help="JSON file for the figures."),
) -> None:
    """t_rel and usage of fire rules on one model's weights: does the correction help?"""
    from vsvio.metrics import trajectory_metrics

    model, drives = load_model_and_drives(checkpoint, data, sequences)
    results: dict[str, dict] = {}
    with torch.no_grad():
        for rule in rules.split(","):
            t_rel, usage = [], []
            for seed in range(seeds):
                charge = float(np.random.default_rng(seed).random())
                for drive in drives:
                    poses, used = stream(model, drive, RuleFire(model, rule, charge))
                    error = trajectory_metrics(drive.poses, poses)["t_rel"]
                    if error is None:
                        raise SystemExit(f"{data}: drive {drive.name} is too short for t_rel "
                                         "(no 100 m segment)")  # fmt: skip
                    t_rel.append(error)
                    usage.append(float(np.mean(used)))
            results[rule] = {"t_rel": float(np.mean(t_rel)), "t_rel_runs": t_rel,
                             "usage": float(np.mean(usage))}  # fmt: skip
            print(
                f"  {rule:22s} t_rel {results[rule]['t_rel']:6.2f} %  "
                f"usage {100 * results[rule]['usage']:.1f} %",
                flush=True,
            )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"checkpoint": str(checkpoint), "data": str(data),
                               "sequences": sequences, "seeds": seeds, "rules": results},
                              indent=1) + "\n")  # fmt: skip


if __name__ == "__main__":
    app()
