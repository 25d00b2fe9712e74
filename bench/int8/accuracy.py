"""The accuracy cost of the int8 encoder: fp32 against int8, same drives, same seeds.

For each model, both runs go through the onnx engine (``--engine onnx``), so that the only
difference is the encoder graph: ``--dtype fp32`` runs ``visual_encoder.onnx``, ``--dtype
int8`` the same graph statically quantised (:mod:`vsvio.export_int8`) on calibration drives
that are not test drives. Each model is evaluated with ``vsvio evaluate``'s pipeline
(:func:`vsvio.evaluate.evaluate_methods`, no matched baselines), ``full`` once (it is
deterministic) and ``learned`` over the seeds.

    python bench/int8/accuracy.py --sim-test sim_models_work/test \
        --sim-calibration sim_models_work/train_data:00 \
        --kitti-sim WORK/data --out bench/int8/accuracy.json

``--kitti-sim`` is the bench/kitti_sim render folder: its test drives 06 and 09 are
evaluated and its validation drive 90 calibrates. The shipped models' test drives are
bench/sim_models' reference drives (``vsvio simulate D --count 3 --frames 600 --seed
2026``), calibrated on training drive 00 (``--seed 100``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
KITTI_CKPT = ROOT / "bench" / "kitti_sim" / "checkpoints"
METRICS = ("t_rel", "r_rel", "usage")


def _models(args) -> list[dict]:
    """Each model with its test drives and calibration set."""
    sim = {"data": args.sim_test, "sequences": ["00", "01", "02"],
           "calibration": args.sim_calibration}  # fmt: skip
    kitti = {"data": args.kitti_sim, "sequences": ["06", "09"],
             "calibration": f"{args.kitti_sim}:90"}  # fmt: skip
    return [
        {"name": "sim-tiny-full", "checkpoint": "sim-tiny-full", "selection": "full", **sim},
        {"name": "sim-tiny-adaptive", "checkpoint": "sim-tiny-adaptive",
         "selection": "learned:fire", **sim},
        {"name": "kitti-sim full", "checkpoint": str(KITTI_CKPT / "full.pt"),
         "selection": "full", **kitti},
        {"name": "kitti-sim adaptive (taught)",
         "checkpoint": str(KITTI_CKPT / "adaptive-u0.2.pt"), "selection": "learned:fire", **kitti},
    ]  # fmt: skip


def _summary(rows: list[dict], sequences: list[str]) -> dict:
    from vsvio.report.summary import aggregate_runs

    entry = aggregate_runs(rows, sequences, METRICS)
    out = {m: entry["mean"][m] for m in METRICS}
    out.update({f"{m}_std": entry["std"][m] for m in METRICS})
    out["sequences"] = {s: {m: entry["sequences"][s][m]["mean"] for m in METRICS}
                        for s in sequences}  # fmt: skip
    return out


def _drives(root: str, names: list[str], size) -> dict:
    """Each drive's resized frames, IMU and GT, read once."""
    import torch

    from vsvio.data.preprocess import resize_uint8
    from vsvio.evaluate import load_dataset

    data = load_dataset("kitti", root, names)
    out = {}
    for name in names:
        seq = data.sequences[name]
        frames = torch.stack([resize_uint8(seq.load_image(i), size) for i in range(len(seq))])
        out[name] = (frames, seq.imu.astype("float32"), seq.poses)
    return out


def _rows(model, engine, selection: str, drives: dict, seeds: list[int]) -> list[dict]:
    from vsvio.inference import StreamingVIO
    from vsvio.metrics import trajectory_metrics, visual_usage

    rows = []
    for name, (frames, imu, poses) in drives.items():
        for seed in seeds:
            vio = StreamingVIO(model, selection=selection, seed=seed, engine=engine)
            vio.reset(initial_pose=poses[0])
            out = vio.run(frames, imu)
            m = trajectory_metrics(poses, out["poses"])
            rows.append({"sequence": name, "seed": seed, "t_rel": m["t_rel"],
                         "r_rel": m["r_rel"], "usage": visual_usage(out["decisions"])})  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sim-test", required=True)
    parser.add_argument("--sim-calibration", required=True)
    parser.add_argument("--kitti-sim", required=True)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "int8" / "accuracy.json")
    parser.add_argument("--only", default=None, help="Evaluate only the model of this name.")
    args = parser.parse_args()

    import torch

    from vsvio.engine.choice import choose_engine
    from vsvio.model.checkpoint import load_checkpoint
    from vsvio.model.selection import parse_selection
    from vsvio.model.zoo import resolve_checkpoint

    torch.set_num_threads(1)  # tiny models: their operations do not split across cores
    results = json.loads(args.out.read_text()) if args.out.is_file() else {"models": {}}
    results.update(seeds=args.seeds, engine="onnx", threads=1)
    for spec in _models(args):
        if args.only and spec["name"] != args.only:
            continue
        checkpoint = resolve_checkpoint(spec["checkpoint"])
        model = load_checkpoint(checkpoint)[0].eval()
        drives = _drives(spec["data"], spec["sequences"], tuple(model.config.image_size))
        deterministic = parse_selection(spec["selection"]).deterministic
        seeds = [0] if deterministic else list(range(args.seeds))
        row = {k: spec[k] for k in ("checkpoint", "selection", "sequences")}
        row.update(data=str(Path(spec["data"]).resolve()), seeds=seeds)
        for dtype in ("fp32", "int8"):
            calibration = spec["calibration"] if dtype == "int8" else None
            tick = time.perf_counter()
            engine = choose_engine("onnx", dtype, calibration=calibration).build(model)
            row[dtype] = _summary(_rows(model, engine, spec["selection"], drives, seeds),
                                  spec["sequences"])  # fmt: skip
            if dtype == "int8":
                record = engine.int8
                row["calibration"] = {k: v for k, v in record["calibration"].items()
                                      if k != "gaps"}  # fmt: skip
                row["quantised_ops"] = record["quantised_ops"]
            print(f"{spec['name']} {dtype}: " + ", ".join(
                f"{m} {row[dtype][m]:.3f}" for m in METRICS
            ) + f" ({time.perf_counter() - tick:.0f} s)", flush=True)  # fmt: skip
        row["t_rel_change_pct"] = 100 * (row["int8"]["t_rel"] / row["fp32"]["t_rel"] - 1)
        row["r_rel_change_pct"] = 100 * (row["int8"]["r_rel"] / row["fp32"]["r_rel"] - 1)
        row["usage_change_points"] = row["int8"]["usage"] - row["fp32"]["usage"]
        results["models"][spec["name"]] = row
        args.out.write_text(json.dumps(results, indent=2, ensure_ascii=False) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
