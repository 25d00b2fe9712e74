"""The shared typer app and consoles (stdout for results, stderr for messages)."""

from __future__ import annotations

import logging
import os

import typer
from rich.console import Console

from vsvio import __version__

app = typer.Typer(
    name="vsvio",
    help="Efficient deep visual-inertial odometry with adaptive visual modality selection.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
console = Console()
err_console = Console(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        console.print(f"vsvio {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Efficient deep visual-inertial odometry with adaptive visual modality selection."""


def parse_list(text: str | None) -> list[str] | None:
    """``"00,01, 02"`` → ``["00", "01", "02"]``; ``None`` stays ``None``."""
    if text is None:
        return None
    return [item.strip() for item in text.split(",") if item.strip()]


def setup_logging(verbose: bool = False) -> None:
    """Send vsvio's log records to stderr through rich, once per process.

    Results go to stdout (``--json`` must stay parseable), so logs never do. Under torchrun
    every rank would print the same lines; only rank 0 talks.
    """
    from rich.logging import RichHandler

    rank = int(os.environ.get("RANK", "0"))
    level = logging.DEBUG if verbose else (logging.INFO if rank == 0 else logging.WARNING)
    package_logger = logging.getLogger("vsvio")
    package_logger.setLevel(level)
    if not any(isinstance(h, RichHandler) for h in package_logger.handlers):
        handler = RichHandler(console=err_console, show_path=False, show_time=False, markup=False)
        handler.setLevel(level)
        package_logger.addHandler(handler)
