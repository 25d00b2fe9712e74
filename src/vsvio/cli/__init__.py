"""The ``vsvio`` command line: a thin typer app.

Each command group lives in its own module under :mod:`vsvio.cli` and registers itself on
the shared app; the commands only parse arguments and call library functions. Heavy
imports (torch, matplotlib) happen inside the commands so that ``--help`` stays instant.
"""

from __future__ import annotations

import importlib
import sys

from vsvio.cli._app import app, err_console
from vsvio.errors import VSVIOError

# One module per command group; importing it registers its commands on `app`.
COMMAND_MODULES = (
    "metrics",
    "simulate",
    "data",
    "bag",
    "model",
    "train",
    "pretrain",
    "evaluate",
    "bench",
    "demo",
)


def _load_commands() -> None:
    for name in COMMAND_MODULES:
        importlib.import_module(f"vsvio.cli.{name}")
    _wrap_commands(app)


def _wrap_commands(typer_app) -> None:
    """Give every command the Ctrl-C handling of :func:`_interruptible` (once)."""
    for command in typer_app.registered_commands:
        if command.callback is not None and not hasattr(command.callback, "_interruptible"):
            command.callback = _interruptible(command.callback)
    for group in typer_app.registered_groups:
        _wrap_commands(group.typer_instance)


def _interruptible(callback):
    """Ctrl-C in a command → one ``interrupted:`` line saying what was kept, exit 130.

    Typer turns a KeyboardInterrupt that leaves a command into a silent exit 130, so the
    message has to be printed inside the command, where the exception still carries it.
    """
    import functools

    import typer

    @functools.wraps(callback)
    def wrapper(*args, **kwargs):
        try:
            return callback(*args, **kwargs)
        except KeyboardInterrupt as exc:
            _say("interrupted", str(exc) or INTERRUPTED)
            raise typer.Exit(130) from None

    wrapper._interruptible = True  # type: ignore[attr-defined]
    return wrapper


INTERRUPTED = "stopped by Ctrl-C; nothing was left half-written"


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit code. A :class:`VSVIOError` becomes one line and code 2."""
    import typer

    _load_commands()
    errors = _click_errors()
    try:
        # Not standalone: a usage error (an unknown option, "--seeds three") comes back as
        # an exception, to be said in one line like every other error, not in a box.
        code = app(args=argv, prog_name="vsvio", standalone_mode=False)
    except errors.NoArgsIsHelpError as exc:
        err_console.print(exc.format_message(), highlight=False, markup=False)
        return exc.exit_code
    except errors.UsageError as exc:
        hint = f" (see {exc.ctx.command_path} --help)" if exc.ctx is not None else ""
        _say("error", exc.format_message() + hint)
        return exc.exit_code
    except errors.ClickException as exc:
        _say("error", exc.format_message())
        return exc.exit_code
    except typer.Abort:
        _say("interrupted", INTERRUPTED)
        return 130
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except VSVIOError as exc:
        _say("error", str(exc))
        return 2
    except KeyboardInterrupt as exc:
        # Ctrl-C: what was kept and how to go on, when the command knows (one line, no
        # traceback); 130 is the shell's code for a SIGINT.
        _say("interrupted", str(exc) or INTERRUPTED)
        return 130
    except OSError as exc:
        # The machine's refusal (a full disk, a read-only folder) is the user's to fix.
        where = f"{exc.filename}: " if exc.filename else ""
        _say("error", f"{where}{exc.strerror or exc}")
        return 2
    return code if isinstance(code, int) else 0  # --help and typer.Exit give their code


def _click_errors():
    """Click's exception classes: typer ≥ 0.20 vendors click as ``typer._click``."""
    try:
        from typer._click import exceptions
    except ImportError:  # an older typer on the click package
        from click import exceptions
    return exceptions


def _say(kind: str, message: str) -> None:
    from rich.markup import escape

    message = " ".join(message.split())  # one line, whatever the message holds
    err_console.print(f"[bold red]{kind}:[/] {escape(message)}", highlight=False, soft_wrap=True)


__all__ = ["app", "main"]

if __name__ == "__main__":
    sys.exit(main())
