"""Where vsvio's log records go: stderr, through rich, so that results on stdout stay parseable.

The CLI and the scripts under ``bench/`` set logging up the same way, from here.
"""

from __future__ import annotations

import logging
import os

from rich.console import Console

err_console = Console(stderr=True)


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
