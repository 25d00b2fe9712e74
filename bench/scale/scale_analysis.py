"""Where the full-modality model's scale error comes from: per-drive scale, and per-gap
predicted against true translation by true speed, with vision or inertia taken away.

For each model (``--method NAME=CKPT``) and each test drive it streams the drive
(:func:`vsvio.evaluate.stream.run_sequence`, the reference step that ``vsvio evaluate``
runs) three ways:

* ``full``: the model as trained (vision on every gap);
* ``imu-only``: the visual feature zeroed (the ``imu-only`` selection);
* ``no-imu``: vision on every gap, the inertial feature zeroed (a forward hook on the
  inertial encoder), the gyro prior still added where the model has one.

and reports per drive the Sim(3) scale and the path-length ratio
(:func:`vsvio.metrics.scale_factors`), and over all drives, binned by the true per-gap
speed, ``sum |t_pred| / sum |t_true|`` per bin, beside the share of training gaps in that
bin (``--train-poses``): a ratio that falls with speed below 1 and rises above 1 at low
speed is regression to the training mean (MSE shrinkage), a ratio that drops only where
training has no gaps is extrapolation, and one that drops at speed with vision but not
without it points at the flow.

Usage::

    python bench/scale/scale_analysis.py --data D --sequences 00,01,02 \\
        --method full=sim-tiny-full --train-poses TRAIN/poses \\
        --out scale.json
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import typer

from vsvio.data.registry import build_dataset
from vsvio.evaluate.stream import run_sequence
from vsvio.geometry import relative_poses
from vsvio.metrics import scale_factors
from vsvio.model.checkpoint import load_checkpoint
from vsvio.trajectory_io import read_kitti

#: Speed bin edges, m/s (10 Hz frames: a gap's translation × 10).
EDGES = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0, 25.0, 40.0)
MODES = ("full", "imu-only", "no-imu")


def speeds(poses: np.ndarray) -> np.ndarray:
    """``(N-1,)`` true per-gap speed in m/s."""
    return 10.0 * np.linalg.norm(relative_poses(poses)[:, 3:], axis=1)


def stream(model, sequence, mode: str):
    """One run of ``sequence`` in ``mode``; the inertial feature zeroed for ``no-imu``."""
    if mode != "no-imu":
        return run_sequence(model, sequence, mode)
    hook = model.inertial_encoder.register_forward_hook(lambda _m, _i, out: torch.zeros_like(out))
    try:
        return run_sequence(model, sequence, "full")
    finally:
        hook.remove()


def binned(true_speed: np.ndarray, pred_speed: np.ndarray, train_speed: np.ndarray) -> list:
    rows = []
    for lo, hi in zip(EDGES[:-1], EDGES[1:], strict=True):
        sel = (true_speed >= lo) & (true_speed < hi)
        if not sel.any():
            continue
        rows.append({
            "bin": f"{lo:g}-{hi:g}",
            "gaps": int(sel.sum()),
            "true_mean": float(true_speed[sel].mean()),
            "pred_mean": float(pred_speed[sel].mean()),
            "ratio": float(pred_speed[sel].sum() / true_speed[sel].sum()),
            "train_share": float(((train_speed >= lo) & (train_speed < hi)).mean())
            if train_speed.size else None,
        })  # fmt: skip
    return rows


def pose_files(paths: list[Path]) -> list[Path]:
    """The pose files that ``paths`` name: a file as it is, a folder as its ``*.txt``, sorted."""
    return [f for p in paths for f in (sorted(p.glob("*.txt")) if p.is_dir() else [p])]


def main(
    data: Path = typer.Option(..., help="KITTI-layout root of the test drives."),
    sequences: str = typer.Option(..., help="Comma-separated test drives."),
    method: list[str] = typer.Option(..., help="NAME=CKPT (a file or a shipped model)."),
    train_poses: list[Path] = typer.Option(
        [], help="KITTI pose file of training drives, or a folder of them (repeat)."
    ),
    modes: str = typer.Option(",".join(MODES), help="Comma-separated: full, imu-only, no-imu."),
    out: Path | None = typer.Option(None, help="Write the JSON here."),
) -> None:
    """Per-drive scale and per-speed-bin translation ratio of each model and mode."""
    torch.set_num_threads(1)
    test = build_dataset("kitti", data, sequences.split(","), require_poses=True).sequences
    files = pose_files(train_poses)
    train_speed = np.concatenate([np.zeros(0), *(speeds(read_kitti(p)) for p in files)])
    result = {
        "train_speed": {
            "mean": float(train_speed.mean()) if train_speed.size else None,
            "p99": float(np.percentile(train_speed, 99)) if train_speed.size else None,
            "max": float(train_speed.max()) if train_speed.size else None,
        },
        "test_speed": {
            name: {"mean": float(speeds(s.poses).mean()), "max": float(speeds(s.poses).max())}
            for name, s in test.items()
        },  # fmt: skip
        "methods": {},
    }
    for spec in method:
        name, ckpt = spec.split("=", 1)
        model, _ = load_checkpoint(ckpt)
        entry = {}
        for mode in modes.split(","):
            per_drive, true_all, pred_all = {}, [], []
            for seq_name, seq in test.items():
                run = stream(model, seq, mode)
                per_drive[seq_name] = {
                    **scale_factors(seq.poses, run.poses),
                    "t_rel": (run.metrics or {}).get("t_rel"),
                }
                true_all.append(speeds(seq.poses))
                pred_all.append(10.0 * np.linalg.norm(run.rel_poses[:, 3:], axis=1))
                print(name, mode, seq_name, json.dumps(per_drive[seq_name]), flush=True)
            true_s, pred_s = np.concatenate(true_all), np.concatenate(pred_all)
            entry[mode] = {
                "drives": per_drive,
                "ratio_all": float(pred_s.sum() / true_s.sum()),
                "bins": binned(true_s, pred_s, train_speed),
            }
        result["methods"][name] = entry
    text = json.dumps(result, indent=1)
    if out is not None:
        out.write_text(text)
    print(text)


if __name__ == "__main__":
    typer.run(main)
