"""Learning curves to convergence (issue 22 item 2): full modality, a window at every frame.

``train`` builds one dataset root from a recipe's training worlds and its unseen test drives
(symlinks, nothing copied), writes the curve's config next to the run and starts
``vsvio train`` on it, or resumes it (``--resume``) when the run folder already holds a
``last.pt``, so the same command continues the curve after an interruption or in a later
session. The trainer's own validation streams the unseen drives after every epoch: each
``train.log`` line with ``val t_rel`` is one point of the curve.

``points`` reads those lines back into ``curve.csv`` (epoch, optimiser steps, the training
loss and the unseen drives' t_rel, r_rel and per-gap translation RMSE) and draws
``curve.png`` (t_rel against optimiser steps).

Usage (SIM = the ``--work`` folder of bench/sim_models, KSIM that of bench/kitti_sim)::

    python bench/curves/learning_curve.py train --base SIM/runs/full/config.yaml \\
        --train-root SIM/train_data --test-root SIM/test --work curves_work/sim \\
        --set train.keep_every=3
    python bench/curves/learning_curve.py train --base KSIM/runs/full/config.yaml \\
        --train-root KSIM/data --test-root KSIM/data --test-seqs 06,09 \\
        --work curves_work/kitti_sim --set train.keep_every=3
    python bench/curves/learning_curve.py points --run curves_work/sim/run \\
        --out bench/curves/sim

``--extra-train-root R`` adds every drive of ``R`` to the training worlds (more worlds for
the same recipe: the simulator's 40 worlds are the limit of its curve, docs/generalization.md
E18). ``--init-from CKPT`` starts from the recipe's warm-up checkpoint, keeping its first
stage in the config (KITTI-sim's full modality needs the warm-up's blind frames, E21).
"""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import typer
from omegaconf import OmegaConf

app = typer.Typer(add_completion=False, no_args_is_help=True)

#: The parts of a dataset root that hold one entry per sequence (``NN`` or ``NN.*``).
PARTS = ("sequences", "poses", "imus")

EPOCH_LINE = re.compile(
    r"epoch (?P<epoch>\d+)/\d+ \[(?P<stage>\w+)\] loss (?P<loss>[\d.e+-]+) .*?"
    r"\| val t_rel (?P<t_rel>[\d.]+)% r_rel (?P<r_rel>[\d.]+) t_rmse (?P<t_rmse>[\d.]+) m"
)
STEPS_LINE = re.compile(r"(?P<windows>\d+) training windows, (?P<steps>\d+) steps per epoch")
#: a run that averages its weights (train.ema_decay) also scores the raw ones
RAW_PART = re.compile(
    r"\(raw weights: t_rel (?P<raw_t_rel>[\d.]+)% t_rmse (?P<raw_t_rmse>[\d.]+) m\)"
)
#: the one stage a curve trains (its epochs and lr come from the command line)
CURVE_STAGE = {"name": "joint", "selection": "full", "policy_trainable": False}
#: a run started from another's checkpoint (``--init-from``): its epochs before are not the curve's
START_LINE = re.compile(r"starting from .* at epoch (?P<epoch>\d+) ")


def link_root(
    out: Path, train_root: Path, train: list[str], test_root: Path, test: list[str]
) -> list[str]:
    """``out`` as a dataset root: the training worlds ``train`` under their names and the
    test drives ``test`` (every drive of ``test_root`` when empty), renamed after every
    sequence of ``train_root`` unless they live in it. Returns the test drives' new names."""
    test_src = test or sorted(p.name for p in (test_root / "sequences").iterdir())
    if test_root.resolve() == train_root.resolve():
        new_test = list(test_src)
    else:
        first = len(list((train_root / "sequences").iterdir()))
        new_test = [f"{first + i:02d}" for i in range(len(test_src))]
    for part in PARTS:
        (out / part).mkdir(parents=True, exist_ok=True)
    for root, names, new_names in ((train_root, train, train), (test_root, test_src, new_test)):
        for old, new in zip(names, new_names, strict=True):
            _link(out, root, old, new)
    return new_test


def _link(out: Path, root: Path, old: str, new: str) -> None:
    """Drive ``old`` of ``root`` (its frames, poses and IMU) as drive ``new`` of ``out``."""
    for part in PARTS:
        for src in (root / part).glob(f"{old}*"):
            if src.name != old and not src.name.startswith(f"{old}."):
                continue
            dst = out / part / (new + src.name[len(old) :])
            if not dst.exists():
                dst.symlink_to(src.resolve())


def link_extra(out: Path, extra_root: Path, taken: list[str]) -> list[str]:
    """Every drive of ``extra_root`` linked into ``out`` under a new number after the highest
    of ``taken``; returns the new names."""
    first = 1 + max(int(name) for name in taken)
    sources = sorted(p.name for p in (extra_root / "sequences").iterdir())
    names = [f"{first + i:02d}" for i in range(len(sources))]
    for old, new in zip(sources, names, strict=True):
        _link(out, extra_root, old, new)
    return names


@app.command()
def train(
    base: Path = typer.Option(..., help="The recipe's full-modality config.yaml (the control)."),
    train_root: Path = typer.Option(..., help="Dataset root of the training worlds."),
    test_root: Path = typer.Option(..., help="Dataset root of the unseen test drives."),
    test_seqs: str = typer.Option("", help="Comma-separated test drives (default: all)."),
    work: Path = typer.Option(..., help="Folder for the linked root, the cache and the run."),
    epochs: int = typer.Option(60, help="Epochs of the one full-modality stage."),
    lr: float = typer.Option(5e-4, help="Constant learning rate of that stage."),
    stride: int = typer.Option(1, help="A window every STRIDE frames (1: every frame)."),
    set_: list[str] = typer.Option([], "--set", help="Further config overrides, a.b=c."),
    extra_train_root: Path | None = typer.Option(
        None, help="More training worlds: every drive of this root, renamed after the base's."
    ),
    init_from: Path | None = typer.Option(
        None,
        help="Start from a checkpoint: the recipe's warm-up (its first stage is kept) "
        "or an epoch of another curve (its history is the curve stage's).",
    ),
) -> None:
    """Start the curve's run, or resume it where it stopped."""
    run = work / "run"
    if (run / "last.pt").exists():
        sys.exit(_vsvio("train", "--resume", str(run), "--no-progress"))
    root = work / "data"
    cfg = OmegaConf.load(base)
    train_names = list(cfg.data.train_sequences)
    tests = [name for name in test_seqs.split(",") if name]
    test_names = link_root(root, train_root, train_names, test_root, tests)
    if extra_train_root is not None:
        train_names += link_extra(root, extra_train_root, [*train_names, *test_names])
    settings = {"data.root": str(root), "data.cache_dir": str(work / "cache"),
                "data.stride": stride, "data.train_sequences": train_names,
                "data.val_sequences": test_names}  # fmt: skip
    keep_warmup = init_from is not None and began_with_warmup(init_from)
    cfg = curve_stages(cfg, epochs, lr, keep_warmup=keep_warmup, settings=settings)
    cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(set_))
    work.mkdir(parents=True, exist_ok=True)
    config = work / "curve.yaml"
    OmegaConf.save(cfg, config)
    start = ["--init-from", str(init_from)] if init_from else []
    sys.exit(_vsvio("train", "--preset", str(config), "--out", str(run), "--no-progress", *start))


def curve_stages(cfg, epochs: int, lr: float, keep_warmup: bool, settings: dict):
    """The base config as the curve trains it: one full-modality stage of ``epochs`` at
    ``lr``, validated every epoch, with ``settings`` (dotted keys) applied. ``keep_warmup``
    keeps the base's first stage before it, as trained (a run started from that warm-up's
    checkpoint must repeat its history, which the trainer checks); full modality is then
    the curve stage's own selection instead of an override of every stage."""
    stage = {**CURVE_STAGE, "epochs": epochs, "lr": lr}
    warmup = [OmegaConf.to_container(cfg.train.stages[0])] if keep_warmup else []
    OmegaConf.update(cfg, "train.stages", [*warmup, stage], merge=False)
    settings = {**settings, "train.val_every": 1,
                "train.selection_override": None if keep_warmup else "full"}  # fmt: skip
    for key, value in settings.items():
        OmegaConf.update(cfg, key, value, merge=False)
    return cfg


def began_with_warmup(checkpoint: Path) -> bool:
    """Whether the run that saved ``checkpoint`` began with a stage other than the curve's
    own (a recipe's warm-up), so that a curve started from it repeats that stage (the
    trainer checks the history); an epoch of another curve began with the curve stage."""
    from vsvio.model.checkpoint import read_checkpoint

    stages = read_checkpoint(checkpoint).get("run_config", {}).get("train", {}).get("stages", [])
    return bool(stages) and stages[0].get("name") != CURVE_STAGE["name"]


def _vsvio(*args: str) -> int:
    return subprocess.call([sys.executable, "-m", "vsvio", *args])


def read_points(log: Path) -> list[dict]:
    """One row per validated epoch of ``train.log``: epoch, steps, loss, t_rel, r_rel, t_rmse
    (those of the weight average where the run keeps one, with ``raw_t_rel`` and
    ``raw_t_rmse`` for its raw weights).

    ``steps`` counts the curve's own optimiser steps: those of a warm-up the run started
    from (``--init-from``, other windows and batches) are not in them."""
    rows, steps, start = {}, None, 0
    for line in log.read_text().splitlines():
        if m := START_LINE.search(line):
            start = int(m["epoch"])
        elif m := STEPS_LINE.search(line):
            steps = int(m["steps"])
        elif m := EPOCH_LINE.search(line):
            epoch = int(m["epoch"])  # a resumed epoch's line replaces the interrupted one's
            rows[epoch] = {"epoch": epoch, "steps": (epoch - start) * steps, "stage": m["stage"],
                           "loss": float(m["loss"]), "t_rel": float(m["t_rel"]),
                           "r_rel": float(m["r_rel"]), "t_rmse": float(m["t_rmse"])}  # fmt: skip
            if raw := RAW_PART.search(line):
                rows[epoch].update({k: float(v) for k, v in raw.groupdict().items()})
    return [rows[k] for k in sorted(rows)]


@app.command()
def points(
    run: Path = typer.Option(..., help="The curve's run folder (holds train.log)."),
    out: Path = typer.Option(..., help="Folder for curve.csv and curve.png."),
    title: str = typer.Option("full modality, a window at every frame", help="Plot title."),
) -> None:
    """``curve.csv`` and ``curve.png`` from the run's ``train.log``."""
    rows = read_points(run / "train.log")
    if not rows:
        raise SystemExit(f"{run / 'train.log'}: no validated epoch yet")
    out.mkdir(parents=True, exist_ok=True)
    with (out / "curve.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        writer.writeheader()
        writer.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    averaged = "raw_t_rel" in rows[-1]
    ax.plot([r["steps"] for r in rows], [r["t_rel"] for r in rows], marker="o", ms=3,
            label="weight average" if averaged else None)  # fmt: skip
    if averaged:
        raw = [r for r in rows if "raw_t_rel" in r]
        ax.plot([r["steps"] for r in raw], [r["raw_t_rel"] for r in raw], marker="x", ms=3,
                alpha=0.6, label="raw weights")  # fmt: skip
        ax.legend(fontsize=8)
    ax.set_xlabel("optimiser steps")
    ax.set_ylabel("unseen drives t_rel (%)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "curve.png")
    best = min(rows, key=lambda r: r["t_rel"])
    print(f"{len(rows)} points; last t_rel {rows[-1]['t_rel']:.2f}% at epoch {rows[-1]['epoch']}"
          f"; best {best['t_rel']:.2f}% at epoch {best['epoch']}")  # fmt: skip


if __name__ == "__main__":
    app()
