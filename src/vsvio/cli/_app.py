"""The shared typer app and consoles (stdout for results, stderr for messages)."""

from __future__ import annotations

import typer
from rich.console import Console

from vsvio import __version__

# The commands take the stderr console and the logging set-up from here, with the app.
from vsvio.logs import err_console as err_console
from vsvio.logs import setup_logging as setup_logging

app = typer.Typer(
    name="vsvio",
    help="Efficient deep visual-inertial odometry with adaptive visual modality selection.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
console = Console()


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


# The engine options of run, evaluate and bench (checked by vsvio.engine.choice; the help
# is here so that --help does not import torch).
ENGINE_HELP = "reference (VIO.step, fp32), fast (torch: fp32, bf16) or onnx (fp32, int8)."
DTYPE_HELP = "fp32, bf16 (fast), int8 (onnx) or auto: bf16 for fast where native, else fp32."
CALIBRATION_HELP = (
    "int8: frames that set the encoder's int8 ranges, ROOT[:SEQ,SEQ] (KITTI layout; not your "
    "test drives). Default: the int8 export that vsvio export --int8 left for this model."
)
