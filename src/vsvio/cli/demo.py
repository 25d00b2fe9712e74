"""``vsvio demo``: simulate, train, evaluate and report, end to end on the simulator."""

from __future__ import annotations

from pathlib import Path

import typer

from vsvio.cli._app import app, console, setup_logging


@app.command()
def demo(
    out: Path = typer.Option(Path("demo_out"), "--out", help="Demo folder (report.md inside)."),
    quick: bool = typer.Option(False, "--quick", help="Toy scale: same path in about a minute."),
    force: bool = typer.Option(False, "--force", help="Replace a previous demo in --out."),
    device: str = typer.Option("cpu", "--device", help="Torch device, e.g. cpu or cuda:0."),
    threads: int = typer.Option(
        0, "--threads", help="torch CPU threads (default 0: torch's, one per core)."
    ),
    from_scratch: bool = typer.Option(
        False,
        "--from-scratch",
        help="Random encoder weights, not the shipped flow-pretrained ones.",
    ),
    seed: int = typer.Option(
        0, "--seed", help="Training seed of every run; the simulated drives stay the same."
    ),
    set_: list[str] = typer.Option(
        [], "--set", help="Config override for every training run, a.b=c (repeatable)."
    ),
) -> None:
    """The main job: simulate a dataset, train adaptive + baselines, evaluate, write a report."""
    from vsvio.cli.evaluate import set_threads
    from vsvio.recipes.demo import run_demo

    set_threads(threads)
    setup_logging()
    result = run_demo(
        out, quick=quick, force=force, device=device, progress=True, from_scratch=from_scratch,
        seed=seed, overrides=tuple(set_),
    )  # fmt: skip
    total = result.timings["total"]
    console.print(
        f"\n[bold green]Demo finished[/] in {total / 60:.1f} min. Report: "
        f"[bold]{result.report}[/]\nOpen it in a Markdown viewer (e.g. VS Code's preview, or "
        f"`python -m rich.markdown {result.report}` in a terminal); the plots are in "
        f"{result.out_dir / 'plots'}.",
        highlight=False,
    )
