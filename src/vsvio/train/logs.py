"""What a run reports: TensorBoard scalars, a text log, running loss means.

Only rank 0 builds a :class:`RunLog` that writes anything; the other ranks get a silent one,
so the trainer calls the same methods on every rank.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from types import TracebackType
from typing import Any

logger = logging.getLogger(__name__)

TEXT_LOG = "train.log"
TENSORBOARD_DIR = "tensorboard"


class RunLog:
    """TensorBoard scalars and the run folder's text log (``train.log``).

    The text log is appended line by line as the run goes (a log, unlike results, is meant
    to be read while it grows, so it is the one file not written atomically).

    Args:
        run_dir: the run folder; ``None`` or ``enabled=False`` writes nothing.
        enabled: rank 0.
    """

    def __init__(self, run_dir: Path | None, enabled: bool = True) -> None:
        self.enabled = enabled and run_dir is not None
        self._writer: Any = None
        self._handler: logging.Handler | None = None
        if not self.enabled:
            return
        assert run_dir is not None
        run_dir.mkdir(parents=True, exist_ok=True)
        self._handler = logging.FileHandler(run_dir / TEXT_LOG, encoding="utf-8")
        self._handler.setFormatter(
            logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s")
        )
        self._handler.setLevel(logging.INFO)
        package_logger = logging.getLogger("vsvio")
        package_logger.addHandler(self._handler)
        self._old_level = package_logger.level
        if package_logger.getEffectiveLevel() > logging.INFO:
            package_logger.setLevel(logging.INFO)
        from torch.utils.tensorboard import SummaryWriter

        self._writer = SummaryWriter(log_dir=str(run_dir / TENSORBOARD_DIR))

    def scalars(self, values: dict[str, float | None], step: int) -> None:
        """Write ``{tag: value}`` at ``step``; ``None`` values are skipped."""
        if self._writer is None:
            return
        for tag, value in values.items():
            if value is not None:
                self._writer.add_scalar(tag, float(value), step)

    def flush(self) -> None:
        """Push buffered scalars and log lines to disk (before a checkpoint)."""
        if self._writer is not None:
            self._writer.flush()
        if self._handler is not None:
            self._handler.flush()

    def close(self) -> None:
        """Close the TensorBoard writer and detach the text log."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._handler is not None:
            logging.getLogger("vsvio").removeHandler(self._handler)
            logging.getLogger("vsvio").setLevel(self._old_level)
            self._handler.close()
            self._handler = None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Meter:
    """Running sums of the per-step loss parts, weighted by the windows in each step."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.count = 0
        self.steps = 0
        self.started = time.perf_counter()

    def add(self, values: dict[str, float], windows: int) -> None:
        """Add one step's values (means over its ``windows``)."""
        for key, value in values.items():
            self.sums[key] = self.sums.get(key, 0.0) + value * windows
        self.count += windows
        self.steps += 1

    def to_dict(self) -> dict:
        """The sums as plain data (saved in a mid-epoch checkpoint)."""
        return {"sums": dict(self.sums), "count": self.count, "steps": self.steps}

    @classmethod
    def from_dict(cls, data: dict) -> Meter:
        """Continue the sums of :meth:`to_dict` (the timer restarts)."""
        meter = cls()
        meter.sums = {str(k): float(v) for k, v in data["sums"].items()}
        meter.count, meter.steps = int(data["count"]), int(data["steps"])
        return meter

    def mean(self, key: str) -> float:
        """The running mean of ``key`` (NaN before the first step)."""
        return self.sums.get(key, float("nan")) / self.count if self.count else float("nan")
