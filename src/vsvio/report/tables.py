"""Number formatting and Markdown tables shared by every report (pure text, no I/O)."""

from __future__ import annotations

import math
from collections.abc import Mapping

#: Decimal places per metric in the reports.
DIGITS: dict[str, int] = {
    "t_rel": 2,
    "r_rel": 2,
    "t_rmse": 4,
    "r_rmse": 4,
    "ate": 3,
    "scale": 3,
    "path_ratio": 3,
    "usage": 1,
    "gflops": 3,
    "ms_per_frame": 2,
    "p_std": 4,  # a flat policy's std is ~1e-4: three places would read 0
}


def fmt(mean: float | None, std: float | None = None, metric: str = "") -> str:
    """``"1.23 ± 0.04"`` with the metric's digits; ``"n/a"`` for a missing value."""
    if mean is None or not math.isfinite(mean):
        return "n/a"
    digits = DIGITS.get(metric, 3)
    if std is None:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def method_cell(method: Mapping, metric: str, sequence: str | None = None) -> str:
    """A method's ``mean ± std`` of ``metric``: on average, or on one sequence."""
    if sequence is None:
        return fmt(method["mean"].get(metric), method["std"].get(metric), metric)
    stats = method["sequences"].get(sequence, {}).get(metric, {})
    return fmt(stats.get("mean"), stats.get("std"), metric)


def markdown_table(header: list[str], rows: list[list[str]], text_columns: int = 1) -> str:
    """A GitHub Markdown table; the first ``text_columns`` are left-aligned, numbers right."""
    lines = ["| " + " | ".join(header) + " |"]
    align = [":--"] * text_columns + ["--:"] * (len(header) - text_columns)
    lines.append("|" + "|".join(align) + "|")
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def csv_value(value: float | None) -> str:
    """A CSV cell: empty for a missing or non-finite value, 6 significant digits."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return f"{value:.6g}" if isinstance(value, float) else str(value)
