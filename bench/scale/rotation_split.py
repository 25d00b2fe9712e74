"""What a full-modality model's t_rel is made of: its rotation against the gyro's alone.

Each test drive is streamed once with ``full`` (:func:`vsvio.evaluate.stream.run_sequence`);
the relative poses are then accumulated again with one part replaced:

* ``regressed``: as the model gave them;
* ``gyro_rotation``: the rotation of the gyro alone (:func:`vsvio.model.gyro_prior.gyro_euler`
  of each gap's 11 samples), the model's translation;
* ``true_rotation``: the ground truth's rotation, the model's translation;
* ``true_translation``: the model's rotation, the ground truth's translation.

Beside the t_rel / r_rel of each it prints the mean and std per gap (degrees) of the model's
regressed correction (its angles minus the gyro's) and of the gyro's own error, so that a
correction noisier than the error it corrects shows (docs/generalization.md, E24).

Usage::

    python bench/scale/rotation_split.py --data D --sequences 00,01,02 \\
        --checkpoint run/epoch004.pt --checkpoint run/epoch007.pt --out split.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import typer

from vsvio.data.registry import build_dataset
from vsvio.evaluate.stream import run_sequence
from vsvio.geometry import accumulate, relative_poses
from vsvio.metrics import trajectory_metrics
from vsvio.model.checkpoint import load_checkpoint
from vsvio.model.gyro_prior import gyro_euler
from vsvio.model.vio import VIO


def gyro_angles(sequence) -> np.ndarray:
    """``(N-1, 3)`` the gyro's rotation of every gap, camera frame, rad."""
    imu = torch.from_numpy(np.asarray(sequence.imu, dtype=np.float64))[None]
    return gyro_euler(VIO.imu_windows(imu)[0]).numpy()


def split(rel: np.ndarray, truth: np.ndarray, gyro: np.ndarray) -> dict[str, np.ndarray]:
    """The four relative-pose sets, ``(N-1, 6)`` each."""
    return {
        "regressed": rel,
        "gyro_rotation": np.c_[gyro, rel[:, 3:]],
        "true_rotation": np.c_[truth[:, :3], rel[:, 3:]],
        "true_translation": np.c_[rel[:, :3], truth[:, 3:]],
    }


def _stats(deg: np.ndarray) -> dict[str, list[float]]:
    return {"mean": deg.mean(0).round(5).tolist(), "std": deg.std(0).round(5).tolist()}


def main(
    data: Path = typer.Option(..., help="KITTI-layout root of the test drives."),
    sequences: str = typer.Option(..., help="Comma-separated test drives."),
    checkpoint: list[str] = typer.Option(..., help="A checkpoint file or a shipped model."),
    out: Path | None = typer.Option(None, help="Write the JSON here."),
) -> None:
    """t_rel of each checkpoint with its rotation or translation replaced, per drive."""
    torch.set_num_threads(1)
    test = build_dataset("kitti", data, sequences.split(","), require_poses=True).sequences
    result = {}
    for ckpt in checkpoint:
        model, _ = load_checkpoint(ckpt)
        drives = {}
        for name, seq in test.items():
            rel = run_sequence(model, seq, "full").rel_poses
            truth, gyro = relative_poses(seq.poses), gyro_angles(seq)
            entry = {}
            for label, poses in split(rel, truth, gyro).items():
                m = trajectory_metrics(seq.poses, accumulate(poses, seq.poses[0]))
                entry[label] = {"t_rel": round(m["t_rel"], 2), "r_rel": round(m["r_rel"], 2)}
            entry["correction_deg"] = _stats(np.degrees(rel[:, :3] - gyro))
            entry["gyro_error_deg"] = _stats(np.degrees(gyro - truth[:, :3]))
            drives[name] = entry
            print(ckpt, name, json.dumps(entry), flush=True)
        means = {
            label: round(float(np.mean([d[label]["t_rel"] for d in drives.values()])), 2)
            for label in ("regressed", "gyro_rotation", "true_rotation", "true_translation")
        }
        result[ckpt] = {"drives": drives, "mean_t_rel": means}
        print(ckpt, "mean t_rel", json.dumps(means), flush=True)
    if out is not None:
        out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    typer.run(main)
