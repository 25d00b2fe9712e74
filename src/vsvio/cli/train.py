"""``vsvio train`` and ``vsvio config show``: run a training recipe, print a resolved config."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer

from vsvio.cli._app import app, console, err_console, parse_list, setup_logging

config_app = typer.Typer(help="Run configs: presets and --set overrides.", no_args_is_help=True)
app.add_typer(config_app, name="config")


def _cli_overrides(
    data: Path | None,
    train_seqs: str | None,
    val_seqs: str | None,
    baseline: str | None,
    device: str | None,
) -> list[str]:
    """The dedicated options as ``--set`` items (JSON values are valid YAML, quoted safely)."""
    items = []
    if data is not None:
        items.append(f"data.root={json.dumps(str(data))}")
    if train_seqs is not None:
        items.append(f"data.train_sequences={json.dumps(parse_list(train_seqs))}")
    if val_seqs is not None:
        items.append(f"data.val_sequences={json.dumps(parse_list(val_seqs))}")
    if baseline is not None:
        items.append(f"train.selection_override={json.dumps(baseline)}")
    if device is not None:
        items.append(f"train.device={json.dumps(device)}")
    return items


def _check_default_sequences(
    cfg, preset: str, train_seqs: str | None, val_seqs: str | None, sets: list[str]
) -> None:
    """Say when the preset's own sequence names are used, and refuse them if the data lacks
    them: a default that silently picks other drives than the user meant is worse than none.
    """
    from vsvio.cli._app import err_console
    from vsvio.data.registry import list_sequences
    from vsvio.errors import ConfigError

    given = {"train_sequences": train_seqs, "val_sequences": val_seqs}
    option = {"train_sequences": "--train-seqs", "val_sequences": "--val-seqs"}
    defaults = [
        key
        for key, value in given.items()
        if value is None
        and not any(item.split("=")[0].strip() == f"data.{key}" for item in sets)
        and cfg.data[key]
    ]
    if not defaults or not cfg.data.root:
        return
    have = list_sequences(cfg.data.dataset, cfg.data.root)
    for key in defaults:
        names = list(cfg.data[key])
        missing = [n for n in names if have is not None and n not in have]
        if missing:
            raise ConfigError(
                f"{option[key]} not given, and the {preset} preset names {', '.join(names)}, "
                f"but {cfg.data.root} has no {', '.join(missing)} (it has "
                f"{', '.join(have or [])}); give {option[key]}"
            )
        verb = "training on" if key == "train_sequences" else "validating on"
        err_console.print(
            f"{verb} {', '.join(names)}: the {preset} preset's default ({option[key]} to choose)",
            highlight=False,
            soft_wrap=True,
        )


def _check_disjoint(cfg) -> None:
    """Refuse validation drives that are also training drives: that measures memorisation."""
    from vsvio.errors import ConfigError

    both = [name for name in cfg.data.val_sequences if name in set(cfg.data.train_sequences)]
    if both:
        raise ConfigError(
            f"--val-seqs {','.join(cfg.data.val_sequences)}: {', '.join(both)} is also in "
            "--train-seqs; validating on a training drive measures memorisation, not "
            "odometry: give drives that training does not see"
        )


@app.command()
def train(
    preset: str = typer.Option("tiny", "--preset", help="Run preset (paper, tiny) or a YAML file."),
    data: Path | None = typer.Option(None, "--data", help="Dataset root (sets data.root)."),
    train_seqs: str | None = typer.Option(None, "--train-seqs", help="Training sequences, 00,01"),
    val_seqs: str | None = typer.Option(None, "--val-seqs", help="Validation sequences, 02"),
    out: Path | None = typer.Option(None, "--out", help="New run folder (must be empty)."),
    sets: list[str] = typer.Option([], "--set", help="Override a config key: a.b=c (repeat)."),
    baseline: str | None = typer.Option(
        None,
        "--baseline",
        help="Train a fixed-selection baseline (full, random:P, regular:N) in every stage; "
        "sets train.selection_override.",
    ),
    device: str | None = typer.Option(None, "--device", help="cpu, cuda (sets train.device)."),
    resume: Path | None = typer.Option(
        None, "--resume", help="Continue the run in this folder exactly, from its last.pt."
    ),
    init_from: Path | None = typer.Option(
        None,
        "--init-from",
        help="Start from another run's end-of-epoch checkpoint, e.g. RUN/warmup.pt.",
    ),
    from_scratch: bool = typer.Option(
        False,
        "--from-scratch",
        help="Random encoder weights (train.flownet=null), not the preset's start (the tiny "
        "preset's is the shipped flow-pretrained sim-tiny-flownet).",
    ),
    threads: int | None = typer.Option(
        None, "--threads", help="torch CPU threads (sets train.threads; default torch's)."
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging."),
) -> None:
    """Train a model: the paper's three-stage recipe (or a baseline) as a declared config.

    Multi-GPU / multi-node: [bold]torchrun --nproc_per_node=N -m vsvio train …[/]
    """
    from vsvio.config import load_config
    from vsvio.errors import ConfigError
    from vsvio.train import train as run_training
    from vsvio.train.checkpoints import CONFIG_FILE, load_resume_config

    setup_logging(verbose)
    overrides = _cli_overrides(data, train_seqs, val_seqs, baseline, device)
    if threads is not None:
        overrides.append(f"train.threads={threads}")
    if from_scratch:
        overrides.append("train.flownet=null")
    if resume is not None:
        if out is not None and out.resolve() != resume.resolve():
            raise ConfigError(f"--resume {resume} and --out {out} name different run folders")
        if overrides or sets or init_from is not None or preset != "tiny":
            raise ConfigError(
                f"--resume {resume} continues the run as saved in {resume / CONFIG_FILE}; "
                "drop --preset/--set/--data/--train-seqs/--val-seqs/--baseline/--init-from"
            )
        cfg = load_resume_config(resume)
        run_dir = resume
    else:
        if out is None:
            raise ConfigError("give --out RUN_DIR for a new run (or --resume RUN_DIR)")
        cfg = load_config(preset, [*overrides, *sets])
        _check_default_sequences(cfg, preset, train_seqs, val_seqs, sets)
        _check_disjoint(cfg)
        run_dir = out
    result = run_training(
        cfg, run_dir, resume=resume is not None, init_from=init_from, progress=progress
    )
    if int(os.environ.get("RANK", "0")) != 0:
        return
    state = result.state
    if result.interrupted:
        where = (
            f"in epoch {state.epoch + 1} (step {state.step_in_epoch})"
            if state.step_in_epoch
            else f"after epoch {state.epoch}"
        )
        err_console.print(
            f"interrupted {where}, saved to {run_dir / 'last.pt'}; continue with: "
            f"vsvio train --resume {run_dir}",
            highlight=False,
            soft_wrap=True,  # one line however long the path: scripts read it
        )
        raise typer.Exit(130)
    best = ""
    if state.best_value is not None:
        best = f"; best val {state.best_metric} {state.best_value:.4g} (epoch {state.best_epoch})"
    console.print(f"trained {state.epoch} epochs → {run_dir / 'last.pt'}{best}", highlight=False)


@config_app.command("show")
def config_show(
    preset: str = typer.Argument(..., help="Run preset (paper, tiny) or a YAML file."),
    sets: list[str] = typer.Option([], "--set", help="Override a config key: a.b=c (repeat)."),
) -> None:
    """Print the resolved run config as YAML."""
    from vsvio.config import load_config, to_yaml

    typer.echo(to_yaml(load_config(preset, sets)), nl=False)
