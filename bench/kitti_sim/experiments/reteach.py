"""The taught policy taught again on the switched model, the pose network held (E37).

The recipe trains the adaptive model with the paper's fusion and switches it after training
(``model.inertial_with_vision=false``), so its policy learned the gains of vision of a model
it no longer runs. Here an adaptive run continues from its ``last.pt`` with the switch on for
``--epochs`` more epochs of the teacher (``learned``, a stage of its own) in which the pose
network's learning rate is ``POSE_LR`` (held: Adam moves a weight by about the learning rate a
step) and the policy's is the recipe's joint one (3e-4 × 100). Training mode still moves the
batch-norm statistics of both encoders (by up to a quarter, measured), so the scored model is
the taught policy on the run's own pose network, every other tensor copied back
(``held.pt``). It is scored on 06 and 09 as the recipe scores, with random and regular
skipping on the same weights, against the regular model trained alike and switched
(``--run`` may be the regular run itself: its policy is taught on the regular pose network,
E40; ``--test-data`` and ``--sequences`` score other drives, the simulator's)::

    python bench/kitti_sim/experiments/reteach.py --run WORK/runs/adaptive-u0.2 \\
        --regular WORK/runs/regular/reconfigured.pt --data WORK/data --cache WORK/cache \\
        --out WORK/reteach/seed0
"""

from __future__ import annotations

import json
from pathlib import Path

import typer
from omegaconf import OmegaConf

POSE_LR = 1e-9
POLICY_LR = 3e-2  # the recipe's joint stage: lr 3e-4, policy_lr_scale 100


def reteach_config(run: Path, data: Path, cache: Path, epochs: int, out: Path, horizon: int = 1):
    """The run's own config with the switch and one more stage that teaches the policy,
    whose teacher measures a gap's gain over ``horizon`` gaps (``train.loss.teacher_horizon``)."""
    from vsvio.config import load_config

    cfg = OmegaConf.load(run / "config.yaml")
    stages = [dict(s) for s in OmegaConf.to_container(cfg.train.stages)]
    stages.append({"name": "reteach", "epochs": epochs, "lr": POSE_LR, "selection": "learned",
                   "policy_trainable": True})  # fmt: skip
    cfg.train.stages = stages
    cfg.train.optimizer.policy_lr_scale = POLICY_LR / POSE_LR
    cfg.model.inertial_with_vision = False
    cfg.train.loss.teacher_horizon = horizon
    cfg.data.root, cfg.data.cache_dir = str(data), str(cache)
    path = out / "reteach.yaml"  # beside the run it configures, not in the source run's folder
    path.parent.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, path)
    return load_config(str(path), [])


def held_pose_network(trained: Path, taught: Path, out: Path) -> Path:
    """``taught``'s policy (parameters and input statistics) on ``trained``'s pose network,
    with ``taught``'s model options (the switch); written to ``out``."""
    from vsvio.model import load_checkpoint, save_checkpoint

    model, _ = load_checkpoint(taught)
    original, _ = load_checkpoint(trained)
    state = original.state_dict()
    state.update({k: v for k, v in model.state_dict().items() if k.startswith("policy.")})
    model.load_state_dict(state, strict=True)
    return save_checkpoint(out, model, meta={"policy_from": str(taught), "pose_from": str(trained)})


def main(
    run: Path = typer.Option(..., "--run", help="The adaptive run (config.yaml, last.pt)."),
    regular: Path = typer.Option(..., "--regular", help="Regular trained alike, switched."),
    data: Path = typer.Option(..., "--data", help="The recipe's renders."),
    cache: Path = typer.Option(..., "--cache", help="The recipe's frame cache."),
    out: Path = typer.Option(..., "--out", help="Folder for the run and its scores."),
    epochs: int = typer.Option(2, "--epochs", help="Epochs of the teacher."),
    seeds: int = typer.Option(10, "--seeds", help="Evaluation seeds."),
    horizon: int = typer.Option(1, "--horizon", help="Gaps of a gain (E38: 5)."),
    test_data: Path = typer.Option(None, "--test-data", help="Drives to score (--data's)."),
    sequences: str = typer.Option("06,09", "--sequences", help="The drives scored."),
) -> None:
    """Teach the policy again on the switched model and score it."""
    import torch

    from vsvio.data.registry import build_dataset
    from vsvio.evaluate import evaluate_methods
    from vsvio.logs import setup_logging
    from vsvio.recipes.variants import train_or_resume

    setup_logging()
    torch.set_num_threads(1)
    cfg = reteach_config(run, data, cache, epochs, out, horizon)
    train_or_resume(cfg, out / "run", init_from=run / "last.pt")
    taught = held_pose_network(run / "last.pt", out / "run" / "last.pt", out / "held.pt")
    methods = [
        ("reteach", taught, "learned:fire", None),
        ("regular-alike", regular, "regular:5", None),
    ]
    names = sequences.split(",")
    dataset = build_dataset("kitti", test_data or data, names)
    title = "E37: the policy taught again on the switched model"
    results = evaluate_methods(methods, dataset, names, seeds, out / "eval_held", title=title)
    print(json.dumps({k: v["mean"]["t_rel"] for k, v in results["methods"].items()}))


if __name__ == "__main__":
    typer.run(main)
