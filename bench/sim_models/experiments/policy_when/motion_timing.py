"""Issue 21: what timing gains when it knows the motion exactly (docs/policy.md P12).

The privileged oracle finds 40–60 % over regular spacing on the switched models, and no
trained policy has taken it. This probe asks how much of it a policy *could* take if it
knew the true motion, which bounds any policy whose inputs (the IMU window and the LSTM
state) are a noisy view of that motion. It does two things per drive:

1. **Explains the oracle's choices by the motion.** It reads (or runs) the oracle's visual
   gaps on the same weights and reports how well the true speed, angular speed, change of
   speed, the IMU window's accelerometer and gyro magnitude, and the gaps since the last
   visual gap predict them (AUC; and in-sample, a logistic fit of all of them together);
   and, apart, two cheap image cues (the frame difference and the texture).
2. **Streams integrate-and-fire on privileged motion rates.** A rate per gap,
   ``U · f^a / mean(f^a)`` (clipped to [0, 1], its mean held at ``U``), drives the fire rule
   that ``learned:fire`` uses, from a random phase: a constant rate (regular spacing at a
   random phase), speed, 1/speed, angular speed, change of speed, and the in-sample
   logistic score of step 1, the motion's best account of the oracle. Each is scored by
   t_rel against ``regular:N`` on the same weights, over ``--seeds`` phases.

Privileged and in-sample throughout, so it is an upper bound for motion-driven timing::

    python bench/sim_models/experiments/policy_when/motion_timing.py \\
        --checkpoint bench/kitti_sim/checkpoints/regular.pt --data kitti_sim_work/data \\
        --sequences 06,09 --out results/motion_timing/ksim_regular.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import typer
from scipy.optimize import minimize
from scipy.special import expit
from scipy.stats import mannwhitneyu

from vsvio.conventions import FRAME_PERIOD_S
from vsvio.evaluate.anatomy import frames_since_visual, gap_motion
from vsvio.model.selection import Selection, fire
from vsvio.sim.imu import GRAVITY


class RateFire(Selection):
    """Integrate-and-fire on a fixed rate per gap (``rates[k]`` for gap ``k``)."""

    def __init__(self, name: str, rates: np.ndarray) -> None:
        self.name, self.rates, self._charge = name, torch.as_tensor(rates).float(), None

    @property
    def spec(self) -> str:
        return f"fire:{self.name}"

    @property
    def deterministic(self) -> bool:
        return False

    def decide(self, step, batch, **kwargs):
        if step == 0:
            self._charge = None
        return super().decide(step, batch, **kwargs)

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        if self._charge is None:
            self._charge = torch.rand(1, generator=generator)
        rate = self.rates[step : step + 1]
        decisions, self._charge = fire(self._charge, rate)
        return decisions.to(device), rate.to(device)


def auc(labels: np.ndarray, score: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` for the binary ``labels`` (ties count half):
    the Mann-Whitney U of the positives over the negatives, normalised."""
    positive = np.asarray(labels) == 1
    pos, neg = score[positive], score[~positive]
    return float(mannwhitneyu(pos, neg).statistic / (len(pos) * len(neg)))


def logistic_score(features: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The in-sample logistic regression's probability of ``labels`` from ``features``."""
    x = (features - features.mean(0)) / (features.std(0) + 1e-12)
    x = np.c_[x, np.ones(len(x))]

    def loss(w):
        z = x @ w
        return float(np.sum(np.logaddexp(0.0, z) - labels * z))

    w = minimize(loss, np.zeros(x.shape[1])).x
    return expit(x @ w)  # the logistic, without exp's overflow on a separable fit


def motion(sequence) -> dict[str, np.ndarray]:
    """Per gap, from the ground truth and the IMU: speed (m/s), angular speed (rad/s),
    change of speed (m/s²), and the window's mean |accelerometer − g| and |gyro|."""
    speed, angular = gap_motion(sequence.poses)
    windows = np.stack([sequence.imu_window(k) for k in range(len(speed))])
    return {
        "speed": speed,
        "angular": angular,
        "dspeed": np.abs(np.diff(np.r_[speed[0], speed])) / FRAME_PERIOD_S,
        "imu_acc": np.abs(np.linalg.norm(windows[..., :3], axis=-1) - GRAVITY).mean(1),
        "imu_gyro": np.linalg.norm(windows[..., 3:], axis=-1).mean(1),
    }


def image_cues(sequence, size: tuple[int, int]) -> dict[str, np.ndarray]:
    """Per gap, what a cheap look at the frames (grey, at the model's size) would see before
    the encoder runs: the mean absolute frame difference and the current frame's texture
    (mean absolute horizontal gradient)."""
    from vsvio.data.preprocess import resize_uint8

    grey = [resize_uint8(sequence.load_image(k), size).float().mean(0).numpy()
            for k in range(len(sequence))]  # fmt: skip
    pairs = range(len(grey) - 1)
    return {
        "frame_difference": np.array([np.abs(grey[k + 1] - grey[k]).mean() for k in pairs]),
        "texture": np.array([np.abs(np.diff(grey[k + 1], axis=1)).mean() for k in pairs]),
    }


def rates_at(values: np.ndarray, usage: float) -> np.ndarray:
    """``usage · values / mean(values)``, clipped to [0, 1] with the mean held at ``usage``."""
    rates = np.asarray(values, dtype=np.float64).clip(1e-9)
    rates = usage * rates / rates.mean()
    for _ in range(50):
        rates = rates.clip(0.0, 1.0)
        free = rates < 1.0
        missing = usage * len(rates) - rates.sum()
        if abs(missing) < 1e-9 or not free.any():
            break
        rates[free] *= 1.0 + missing / rates[free].sum()
    return rates.clip(0.0, 1.0)


def mean_over_phases(per_drive: list[list[float]]) -> float:
    """The mean over drives for each phase, then over phases; a deterministic rule's one
    run stands for every phase."""
    phases = max(len(d) for d in per_drive)
    return float(np.mean([np.mean([d[min(i, len(d) - 1)] for d in per_drive])
                          for i in range(phases)]))  # fmt: skip


def main(
    checkpoint: str = typer.Option(..., "--checkpoint", help="A checkpoint or a shipped name."),
    data: Path = typer.Option(..., "--data", help="KITTI-layout drives with images and GT."),
    sequences: str = typer.Option(..., "--sequences", help="Comma-separated drive names."),
    out: Path = typer.Option(..., "--out", help="JSON file for the figures."),
    oracle_runs: Path = typer.Option(None, "--oracle-runs",
                                     help="An evaluation's run folder of the oracle on these "
                                     "weights (NN_decisions.csv); else the oracle runs here."),
    usage: float = typer.Option(0.2, "--usage", help="The share of visual gaps."),
    seeds: int = typer.Option(5, "--seeds", help="Random phases of each fire rule."),
) -> None:  # fmt: skip
    """Explain the oracle by the motion, and stream fire rules on the true motion."""
    from vsvio.data.registry import build_dataset
    from vsvio.evaluate.oracle import run_selection
    from vsvio.evaluate.stream import run_sequence
    from vsvio.model import load_checkpoint

    torch.set_num_threads(1)
    model, _ = load_checkpoint(checkpoint)
    model.eval()
    names = sequences.split(",")
    dataset = build_dataset("kitti", data, names)
    every = round(1.0 / usage)
    report: dict = {"checkpoint": str(checkpoint), "usage": usage, "drives": {}}
    t_rel: dict[str, list[list[float]]] = {}
    for name in names:
        sequence = dataset.sequences[name]
        if oracle_runs is not None:
            table = np.loadtxt(oracle_runs / f"{name}_decisions.csv", delimiter=",",
                               skiprows=1, usecols=(0, 1), ndmin=2)  # fmt: skip
            oracle = table[:, 1].astype(int)
        else:
            oracle = run_selection(model, sequence, f"oracle:{usage}").decisions.astype(int)
        feats = motion(sequence)
        taught = np.arange(len(oracle)) > 0  # the first gap is forced
        labels = oracle[taught]
        columns = {**feats, "since_last": frames_since_visual(oracle)}
        explained = {k: auc(labels, v[taught]) for k, v in columns.items()}
        stacked = np.stack([v[taught] for v in columns.values()], 1)
        explained["all, logistic in-sample"] = auc(labels, logistic_score(stacked, labels))
        cues = image_cues(sequence, tuple(model.config.image_size))
        explained.update({k: auc(labels, v[taught]) for k, v in cues.items()})
        seen = np.stack([v[taught] for v in cues.values()], 1)
        explained["image, logistic in-sample"] = auc(labels, logistic_score(seen, labels))
        motion_only = np.stack([feats[k] for k in ("speed", "angular", "dspeed")], 1)
        fitted = np.r_[usage, logistic_score(motion_only[taught], labels)]
        spacing = np.diff(np.flatnonzero(oracle))
        rules = {
            "constant": np.ones(len(oracle)),
            "speed": feats["speed"],
            "1/speed": 1.0 / feats["speed"].clip(0.5),
            "angular": feats["angular"],
            "dspeed": feats["dspeed"],
            "oracle-fitted motion": fitted,
        }
        runs = {f"regular:{every}": [run_sequence(model, sequence, f"regular:{every}")]}
        for rule, values in rules.items():
            rates = rates_at(values, usage)
            runs[rule] = [run_sequence(model, sequence, RateFire(rule, rates), seed=s)
                          for s in range(seeds)]  # fmt: skip
        for rule, rule_runs in runs.items():
            t_rel.setdefault(rule, []).append([r.metrics["t_rel"] for r in rule_runs])
        report["drives"][name] = {
            "oracle_usage": float(oracle.mean()),
            "oracle_spacing_mean": float(spacing.mean()),
            "oracle_spacing_std": float(spacing.std()),
            "auc_of_oracle_choice": explained,
            "t_rel": {k: [r.metrics["t_rel"] for r in v] for k, v in runs.items()},
            "usage": {k: float(np.mean([r.decisions.mean() for r in v])) for k, v in runs.items()},
        }
        print(name, json.dumps(report["drives"][name]["auc_of_oracle_choice"]), flush=True)
    means = {k: mean_over_phases(per_drive) for k, per_drive in t_rel.items()}
    regular = means[f"regular:{every}"]
    report["t_rel_mean"] = means
    report["gain_over_regular_pct"] = {k: 100.0 * (regular - v) / regular for k, v in means.items()}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1))
    for k, v in means.items():
        gain = report["gain_over_regular_pct"][k]
        print(f"{k:>22}: t_rel {v:6.2f} %  ({gain:+.1f} % against regular)")


if __name__ == "__main__":
    typer.run(main)
