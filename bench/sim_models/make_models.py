"""Regenerate the shipped ``sim-tiny-*`` models: simulate, pretrain flow, train, evaluate, ship.

Run from the repository root (see bench/sim_models/README.md for the time it takes)::

    python bench/sim_models/make_models.py --work /tmp/sim_models

Every step writes into ``--work`` and is skipped when its output is complete, and every
training run resumes where it stopped, so an interrupted recipe is continued by running the
same command again. ``--ship`` (the default) then copies the model weights into
``src/vsvio/pretrained/`` with ``manifest.json``, and each run's ``config.yaml`` and
``train.log`` plus the results into ``bench/sim_models/``.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import replace
from pathlib import Path

import typer

from vsvio.recipes.demo import method_list
from vsvio.recipes.schedules import schedule_overrides
from vsvio.recipes.variants import DemoScale, Variant, train_variants

HERE = Path(__file__).resolve().parent
PACKAGE_MODELS = HERE.parents[1] / "src" / "vsvio" / "pretrained"

#: The training worlds: many short drives (each its own world), with exact flow for
#: pretraining. Seeds 100/101 are used by nothing else; the reference test drives are
#: REFERENCE_TEST below.
SCALE = DemoScale(
    train=tuple(f"{i:02d}" for i in range(40)),
    val=("40",),
    test=(),
    frames=250,
    test_frames=0,
    seeds=10,
    # issue 21's taught policy on the shipped schedule; after one shared warm-up every
    # variant trains on burn-in windows, so that the four are trained alike
    train_overrides=(*schedule_overrides("sim-models"), *schedule_overrides("taught-policy")),
    after_warmup=schedule_overrides("burn-in"),
    # Full modality trained with the inertial feature on blind gaps only; the three
    # reduced-usage variants trained with the paper's fusion and switched after (E33/E34).
    full_overrides=schedule_overrides("inertial-on-blind-gaps"),
    reconfigure_reduced=schedule_overrides("inertial-on-blind-gaps"),
    train_seed=100,
)
FLOW_VAL = {"count": 2, "frames": 200, "seed": 101}
#: `vsvio simulate D --count 3 --frames 600 --seed 2026` at the models' resolution.
REFERENCE_TEST = {"count": 3, "frames": 600, "seed": 2026}
FLOW_OVERRIDES = [
    "data.stride=2",  # every other pair: ~5,000 pairs an epoch
    "train.epochs=12",
    "train.lr_decay_epochs=[8,10]",
    "train.threads=2",
]

logger = logging.getLogger("sim_models")


def _simulate(work: Path, flow: bool = True) -> dict[str, Path]:
    """The recipe's worlds; ``flow=False`` (a run given an encoder) leaves out the exact flow
    and its validation worlds, which only the pretraining reads (the images are the same)."""
    from vsvio.sim import simulate

    roots = {"train": work / "train_data", "flow_val": work / "flow_val", "test": work / "test"}
    jobs = [
        (roots["train"], [*SCALE.train, *SCALE.val], SCALE.frames, SCALE.train_seed, flow),
        (roots["flow_val"], [f"{i:02d}" for i in range(FLOW_VAL["count"])], FLOW_VAL["frames"],
         FLOW_VAL["seed"], True),
        (roots["test"], [f"{i:02d}" for i in range(REFERENCE_TEST["count"])],
         REFERENCE_TEST["frames"], REFERENCE_TEST["seed"], False),
    ]  # fmt: skip
    if not flow:
        del jobs[1]
    for root, names, frames, seed, with_flow in jobs:
        logger.info("simulating %s (%d drives, seed %d)", root, len(names), seed)
        # Without force, sequences that sim.yaml records with these settings are kept: a
        # rerun after an interruption writes only the rest (sim.yaml grows one sequence at
        # a time, so its presence alone does not mean the set is complete).
        simulate(root, names=names, frames=frames, resolution=SCALE.resolution, seed=seed,
                 flow=with_flow, workers=None)  # fmt: skip
    return roots


def _pretrain(work: Path, roots: dict[str, Path]) -> Path:
    from vsvio.flow.config import load_flow_config, load_flow_run_config
    from vsvio.flow.trainer import FLOWNET_FILE, pretrain_flow

    run = work / "flow"
    if _finished(run):
        return run / FLOWNET_FILE
    if (run / "config.yaml").is_file() and (run / "last.pt").is_file():
        cfg, resume = load_flow_run_config(run / "config.yaml"), True
    else:
        shutil.rmtree(run, ignore_errors=True)
        cfg = load_flow_config("tiny", [
            f"data.root={roots['train']}",
            f"data.train_sequences=[{','.join(SCALE.train)}]",
            f"data.val_root={roots['flow_val']}",
            f"data.val_sequences=[{','.join(f'{i:02d}' for i in range(FLOW_VAL['count']))}]",
            f"data.cache_dir={work / 'cache'}",
            *FLOW_OVERRIDES,
        ])  # fmt: skip
        resume = False
    result = pretrain_flow(cfg, run, resume=resume)
    if result.interrupted:
        raise typer.Exit(130)
    return run / FLOWNET_FILE


def _finished(run: Path) -> bool:
    """Whether a pretraining run has done all its epochs (its metrics list every one)."""
    import yaml

    try:
        epochs = yaml.safe_load((run / "config.yaml").read_text())["train"]["epochs"]
        done = json.loads((run / "metrics.json").read_text())["epochs"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return len(done) >= int(epochs) and (run / "flownet.pt").is_file()


def _evaluate(work: Path, roots: dict[str, Path], variants: dict[str, Variant]) -> dict:
    import torch

    from vsvio.data.registry import build_dataset
    from vsvio.evaluate import evaluate_methods

    out = work / "eval"
    if (out / "results.json").is_file():
        return json.loads((out / "results.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    methods = method_list(variants)
    # The reproduction command scores IMU only with the full model; method_list's
    # imu-only uses the adaptive one, which has learned to go without vision.
    methods.append(("imu-only-full", variants["full"].checkpoint, "imu-only", None))
    methods.append(("full-scratch", variants["full-scratch"].checkpoint, "full", None))
    sequences = [f"{i:02d}" for i in range(REFERENCE_TEST["count"])]
    dataset = build_dataset("kitti", roots["test"], sequences)
    # One thread, as `vsvio evaluate --threads 1`: the tiny models' small ops stall on a
    # second thread whenever another process holds a core (20x slower, measured).
    torch.set_num_threads(1)
    return evaluate_methods(
        methods, dataset, sequences, SCALE.seeds, out, matched=False,
        title="shipped sim-tiny models on the reference test drives",
    )  # fmt: skip


def _trained_on() -> str:
    return f"{len(SCALE.train)} sim drives x {SCALE.frames} frames, seed {SCALE.train_seed}"


def _write_manifest(entries: dict) -> None:
    """Merge ``entries`` into the package manifest (the encoder ships before the models)."""
    path = PACKAGE_MODELS / "manifest.json"
    manifest = json.loads(path.read_text()) if path.is_file() else {"models": {}}
    manifest["models"].update(entries)
    path.write_text(json.dumps(manifest, indent=2) + "\n")


def _copy_run_files(source: Path, name: str, files=("config.yaml", "train.log")) -> None:
    target = HERE / "runs" / name
    target.mkdir(parents=True, exist_ok=True)
    for file in files:
        if (source / file).is_file():
            shutil.copy(source / file, target / file)


def ship_encoder(work: Path) -> None:
    """``sim-tiny-flownet``: the pretrained encoder's weights (decoder dropped: VIO ignores it)."""
    import torch

    from vsvio.flow.trainer import FLOWNET_FILE

    PACKAGE_MODELS.mkdir(parents=True, exist_ok=True)
    encoder = torch.load(work / "flow" / FLOWNET_FILE, map_location="cpu", weights_only=True)
    keep = {
        k: v for k, v in encoder["state_dict"].items() if not k.startswith(("deconv", "pre", "up"))
    }
    torch.save({**encoder, "state_dict": keep}, PACKAGE_MODELS / "sim-tiny-flownet.pt")
    last_epoch = json.loads((work / "flow" / "metrics.json").read_text())["epochs"][-1]
    _write_manifest({"sim-tiny-flownet": {
        "file": "sim-tiny-flownet.pt", "kind": "flownet", "preset": "tiny",
        "image_size": list(SCALE.resolution), "trained_on": _trained_on(),
        "selection": "", "usage": None, "t_rel": None,
        "val_epe_px": last_epoch.get("val_epe"),
        "val_zero_flow_epe_px": last_epoch.get("val_zero_epe"),
    }})  # fmt: skip
    _copy_run_files(work / "flow", "flow", ("config.yaml", "train.log", "metrics.json"))


def ship_models(work: Path, variants: dict[str, Variant], results: dict) -> None:
    """The four VIO models (weights only, no optimiser), their runs' files and the results."""
    from vsvio.model import load_checkpoint, save_checkpoint

    test = REFERENCE_TEST
    reference = f"--count {test['count']} --frames {test['frames']} --seed {test['seed']}"
    rows = results["methods"]
    entries = {}
    for short in ("adaptive", "full", "random", "regular"):
        variant = variants[short]
        model, _ = load_checkpoint(variant.checkpoint)
        name = f"sim-tiny-{short}"
        save_checkpoint(PACKAGE_MODELS / f"{name}.pt", model, meta={
            "recipe": "bench/sim_models/make_models.py", "trained_on": _trained_on(),
            "usage_weight": variant.usage_weight, "selection": variant.selection})  # fmt: skip
        entries[name] = {
            "file": f"{name}.pt", "kind": "vio", "preset": "tiny",
            "image_size": list(model.config.image_size), "trained_on": _trained_on(),
            "selection": variant.selection,
            "usage": rows[short]["mean"]["usage"], "t_rel": rows[short]["mean"]["t_rel"],
            "r_rel": rows[short]["mean"]["r_rel"], "usage_weight": variant.usage_weight,
            "notes": f"t_rel/usage: mean over the reference test drives (vsvio simulate D "
                     f"{reference}), {SCALE.seeds} seeds",
        }  # fmt: skip
        _copy_run_files(variant.checkpoint.parent, short)
    for name, variant in variants.items():
        if name.startswith("adaptive-") or name == "full-scratch":
            _copy_run_files(variant.checkpoint.parent, name)
    for warmup in ("warmup", "warmup-full"):  # the shared warm-up(s) the four continue from
        if (work / "runs" / warmup).is_dir():
            _copy_run_files(work / "runs" / warmup, warmup)
    _write_manifest(entries)
    (HERE / "results").mkdir(exist_ok=True)
    for file in ("results.json", "results.csv", "report.md"):
        if (work / "eval" / file).is_file():
            shutil.copy(work / "eval" / file, HERE / "results" / file)
    if (work / "eval" / "plots").is_dir():  # the report's figures, none left from a run before
        shutil.rmtree(HERE / "results" / "plots", ignore_errors=True)
        shutil.copytree(work / "eval" / "plots", HERE / "results" / "plots")


def main(
    work: Path = typer.Option(Path("sim_models_work"), "--work", help="Working folder."),
    ship: bool = typer.Option(True, "--ship/--no-ship", help="Copy the models into the package."),
    sets: list[str] = typer.Option(
        [], "--set", help="Extra config override for every VIO run (an experiment's change)."
    ),
    lambdas: str = typer.Option("", help="Comma-separated λ to sweep instead of the recipe's."),
    encoder: str = typer.Option(
        "",
        help="Start every VIO run from this encoder (a shipped name such as "
        "sim-tiny-flownet, or a file) instead of pretraining one; the encoder is not shipped.",
    ),
) -> None:
    """Simulate, pretrain, train, evaluate and ship the sim-tiny models.

    Without ``--set`` and ``--lambdas`` this is the recipe of the shipped models; with them,
    an experiment on the same worlds and encoder (docs/generalization.md), best run with
    ``--no-ship`` and its own ``--work``.
    """
    from vsvio.logs import setup_logging

    # Only the training runs see an experiment's changes; the worlds, the encoder's
    # pretraining and the evaluation keep the recipe's SCALE.
    scale = replace(
        SCALE,
        train_overrides=(*SCALE.train_overrides, *sets),
        lambdas=tuple(float(x) for x in lambdas.split(",")) if lambdas else SCALE.lambdas,
    )

    setup_logging()
    logging.getLogger("sim_models").setLevel(logging.INFO)
    work.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    roots = _simulate(work, flow=not encoder)
    timings["simulate"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    flownet = encoder or _pretrain(work, roots)
    timings["pretrain-flow"] = time.perf_counter() - t1
    runs = work / "runs"
    variants = train_variants(scale, roots["train"], work / "cache", runs, flownet=str(flownet),
                              timings=timings)  # fmt: skip
    # The same full-modality run without flow pretraining: the pretraining's effect.
    scratch = replace(scale, lambdas=(), after_warmup=())
    from vsvio.recipes.variants import run_config, train_or_resume

    t2 = time.perf_counter()
    # train.flownet=null: the tiny preset itself starts from the shipped encoder
    cfg = run_config(
        scratch, roots["train"], work / "cache", "cpu",
        ["train.flownet=null", "train.selection_override=full", *scale.full_overrides],
    )  # fmt: skip
    train_or_resume(cfg, runs / "full-scratch")
    timings["train full-scratch"] = time.perf_counter() - t2
    variants["full-scratch"] = Variant(runs / "full-scratch" / "last.pt", "full")
    t3 = time.perf_counter()
    results = _evaluate(work, roots, variants)
    timings["evaluate"] = time.perf_counter() - t3
    (work / "timings.json").write_text(json.dumps(timings, indent=2))
    if ship:
        if not encoder:
            ship_encoder(work)
        ship_models(work, variants, results)
    logger.info("done: %s", json.dumps(timings))


if __name__ == "__main__":
    typer.run(main)
