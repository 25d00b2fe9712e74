"""The one progress bar every long loop shows: rich, on stderr, or nothing at all.

stdout carries results (``--json`` must stay parseable), so the bar always draws on stderr.
Disabled (``enabled=False``: tests, other DDP ranks, ``--json`` runs) every call is a no-op,
so loops call :meth:`ProgressBar.advance` unconditionally.

>>> with ProgressBar(enabled=False) as bar:
...     task = bar.add_task("frames", total=3)
...     for _ in range(3):
...         bar.advance(task)
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from types import TracebackType
from typing import Any, TypeVar

T = TypeVar("T")


class ProgressBar:
    """A rich progress bar (description, bar, done/total, elapsed, ETA, extra fields).

    Args:
        enabled: draw it; ``False`` makes every method a no-op.
        transient: remove the bar when it stops (``False`` leaves the finished bars).
        fields: names of extra per-task text fields shown after the ETA, e.g. ``("loss",)``;
            :meth:`advance` updates them.
    """

    def __init__(
        self, enabled: bool = True, transient: bool = True, fields: Sequence[str] = ()
    ) -> None:
        self.enabled = enabled
        self.transient = transient
        self.fields = tuple(fields)
        self._progress: Any = None

    def start(self) -> ProgressBar:
        """Show the bar (idempotent)."""
        if not self.enabled or self._progress is not None:
            return self
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        columns = [
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            *(TextColumn(f"{name} {{task.fields[{name}]}}") for name in self.fields),
        ]
        self._progress = Progress(*columns, console=Console(stderr=True), transient=self.transient)
        self._progress.start()
        return self

    def stop(self) -> None:
        """Remove (or, when not transient, leave) the bar."""
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def __enter__(self) -> ProgressBar:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def add_task(self, label: str, total: int, completed: int = 0) -> int | None:
        """A new line of ``total`` steps, ``completed`` of them done already (a resume)."""
        if self._progress is None:
            return None
        return self._progress.add_task(
            label, total=total, completed=completed, **{name: "…" for name in self.fields}
        )

    def advance(self, task: int | None, steps: int = 1, **fields: str) -> None:
        """``steps`` more done on ``task``; ``fields`` update the extra text columns."""
        if self._progress is not None and task is not None:
            self._progress.update(task, advance=steps, **fields)

    def track(self, items: Iterable[T], label: str, total: int) -> Iterator[T]:
        """Yield ``items``, advancing a new task of ``total`` steps after each one."""
        task = self.add_task(label, total)
        for item in items:
            yield item
            self.advance(task)
