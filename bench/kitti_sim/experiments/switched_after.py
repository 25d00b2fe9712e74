"""KITTI-sim's variants trained with the paper's fusion, switched after training (E34).

Seed 0 is the committed checkpoints (``checkpoints/``); other seeds are
``training_seeds.py``'s variants, retrained in ``WORK/switched_after/seed<N>/runs``. Every
checkpoint is copied with ``model.inertial_with_vision=false`` (:mod:`vsvio.model.reconfigure`,
the weights unchanged) and both sets are scored as the recipe scores them (06 and 09,
10 evaluation seeds) into ``WORK/switched_after/seed<N>/eval_{paper,switched}``::

    python bench/kitti_sim/experiments/switched_after.py --work kitti_sim_work --seed 1
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import typer

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))  # the recipe's modules
from make_kitti_sim import SCALE, evaluate_variants  # noqa: E402
from training_seeds import seed_scale, summary  # noqa: E402

from vsvio.recipes.demo import PRETRAINED_ENCODER  # noqa: E402
from vsvio.recipes.variants import Variant, train_variants  # noqa: E402

SWITCH = "model.inertial_with_vision=false"


def committed_variants() -> dict[str, Variant]:
    """The committed checkpoints as the recipe's variants (seed 0)."""
    ck = HERE / "checkpoints"
    manifest = json.loads((ck / "manifest.json").read_text())["models"]
    out = {name: Variant(ck / m["file"], m["selection"], m["lambda"], m["usage"])
           for name, m in manifest.items()}  # fmt: skip
    kept = next(name for name, m in manifest.items() if m.get("kept"))
    out["adaptive"] = out[kept]
    return out


def main(
    work: Path = typer.Option(Path("kitti_sim_work"), "--work", help="The recipe's folder."),
    seed: int = typer.Option(0, "--seed", help="Training seed (0: the committed checkpoints)."),
) -> None:
    """Score one training seed's variants as trained and switched."""
    import torch

    from vsvio.logs import setup_logging
    from vsvio.model.reconfigure import reconfigure_checkpoint

    torch.set_num_threads(1)  # as the recipe
    setup_logging()
    root = work / "switched_after" / f"seed{seed}"
    if seed == 0:
        variants = committed_variants()
    else:
        # the paper's fusion in every run (the recipe's own switch is what this measured)
        paper = replace(seed_scale(seed, None), full_overrides=(), reconfigure_reduced=())
        variants = train_variants(paper, work / "data", work / "cache", root / "runs",
                                  flownet=PRETRAINED_ENCODER)  # fmt: skip
    switched = {}
    for name, variant in variants.items():  # one copy per checkpoint (adaptive is a λ run's)
        target = (
            root / "switched" / f"{variant.checkpoint.parent.name}-{variant.checkpoint.stem}.pt"
        )
        if not target.exists():
            reconfigure_checkpoint(variant.checkpoint, target, [SWITCH])
        switched[name] = replace(variant, checkpoint=target)
    for mode, use in (("paper", variants), ("switched", switched)):
        title = f"KITTI motion, 06 and 09, training seed {seed}, {mode}"
        results = evaluate_variants(root / f"eval_{mode}", work / "data", use, SCALE.seeds, title)
        print(mode, json.dumps(summary(results)))


if __name__ == "__main__":
    typer.run(main)
