"""``vsvio pretrain-flow``: pretrain the visual encoder as FlowNet-S on simulated optical flow."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from vsvio.cli._app import app, console, err_console, parse_list, setup_logging


def _cli_overrides(
    data: Path | None,
    val_data: Path | None,
    train_seqs: str | None,
    val_seqs: str | None,
    device: str | None,
) -> list[str]:
    """The dedicated options as ``--set`` items (JSON values are valid YAML, quoted safely)."""
    items = []
    if data is not None:
        items.append(f"data.root={json.dumps(str(data))}")
    if val_data is not None:
        items.append(f"data.val_root={json.dumps(str(val_data))}")
    if train_seqs is not None:
        items.append(f"data.train_sequences={json.dumps(parse_list(train_seqs))}")
    if val_seqs is not None:
        items.append(f"data.val_sequences={json.dumps(parse_list(val_seqs))}")
    if device is not None:
        items.append(f"train.device={json.dumps(device)}")
    return items


@app.command("pretrain-flow")
def pretrain_flow(
    data: Path | None = typer.Option(
        None, "--data", help="Simulated root with flow_2 (vsvio simulate … --flow); data.root."
    ),
    out: Path | None = typer.Option(None, "--out", help="New run folder (must be empty)."),
    preset: str = typer.Option("tiny", "--preset", help="Flow preset (tiny, paper) or a YAML."),
    val_data: Path | None = typer.Option(
        None, "--val-data", help="Root of unseen validation worlds (sets data.val_root)."
    ),
    train_seqs: str | None = typer.Option(None, "--train-seqs", help="Training sequences, 00,01"),
    val_seqs: str | None = typer.Option(None, "--val-seqs", help="Validation sequences, 05"),
    sets: list[str] = typer.Option([], "--set", help="Override a config key: a.b=c (repeat)."),
    device: str | None = typer.Option(None, "--device", help="cpu, cuda (sets train.device)."),
    resume: Path | None = typer.Option(
        None, "--resume", help="Continue the run in this folder exactly, from its last.pt."
    ),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging."),
) -> None:
    """Pretrain the visual encoder as FlowNet-S on the simulator's exact optical flow.

    Writes RUN/flownet.pt for [bold]vsvio train --set train.flownet=RUN/flownet.pt[/], and
    RUN/metrics.json with the EPE on the validation worlds beside the zero-flow EPE.
    """
    from vsvio.errors import ConfigError
    from vsvio.flow.config import load_flow_config, load_flow_run_config
    from vsvio.flow.trainer import FLOWNET_FILE
    from vsvio.flow.trainer import pretrain_flow as run_pretraining
    from vsvio.train.checkpoints import CONFIG_FILE

    setup_logging(verbose)
    overrides = _cli_overrides(data, val_data, train_seqs, val_seqs, device)
    if resume is not None:
        if out is not None and out.resolve() != resume.resolve():
            raise ConfigError(f"--resume {resume} and --out {out} name different run folders")
        if overrides or sets or preset != "tiny":
            raise ConfigError(
                f"--resume {resume} continues the run as saved in {resume / CONFIG_FILE}; "
                "drop --preset/--set/--data/--val-data/--train-seqs/--val-seqs/--device"
            )
        config_file = resume / CONFIG_FILE
        if not config_file.is_file():
            raise ConfigError(f"{resume}: not a run folder (no {CONFIG_FILE}); nothing to resume")
        cfg = load_flow_run_config(config_file)
        run_dir = resume
    else:
        if out is None:
            raise ConfigError("give --out RUN_DIR for a new run (or --resume RUN_DIR)")
        cfg = load_flow_config(preset, [*overrides, *sets])
        run_dir = out
    result = run_pretraining(cfg, run_dir, resume=resume is not None, progress=progress)
    state = result.state
    if result.interrupted:
        err_console.print(
            f"interrupted in epoch {state.epoch + 1}; continue with: "
            f"vsvio pretrain-flow --resume {run_dir}",
            highlight=False,
            soft_wrap=True,  # one line however long the path: scripts read it
        )
        raise typer.Exit(130)
    last = state.history[-1] if state.history else {}
    val = ""
    if last.get("val_epe") is not None:
        val = (
            f"; val EPE {last['val_epe']:.3f} px (zero flow {last['val_zero_epe']:.3f} px), "
            f"{100 * last['val_outliers']:.1f}% of pixels over {cfg.train.outlier_px:g} px"
        )
    console.print(
        f"pretrained {state.epoch} epochs → {run_dir / FLOWNET_FILE}{val}", highlight=False
    )
