"""The report's Table 3 and the label of privileged methods.

Table 3 (the paper's) sets each adaptive method against fixed schedules at its own measured
usage: random sampling, regular skipping and, when asked for, the privileged oracle
(:mod:`vsvio.evaluate.oracle`), which reads the ground truth. Such a method is marked with
:data:`PRIVILEGED_MARK` in every table and explained once under the report's heading.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from vsvio.report.tables import markdown_table, method_cell

#: The mark of a privileged method in the report's tables.
PRIVILEGED_MARK = "†"


def shown_name(name: str, method: Mapping) -> str:
    """A method's name in a table: ``NAME †`` for a privileged one."""
    return f"{name} {PRIVILEGED_MARK}" if method.get("privileged") else name


def privileged_note(results: Mapping) -> list[str]:
    """The report's lines that explain the mark; none without a privileged method."""
    names = [n for n, m in results["methods"].items() if m.get("privileged")]
    if not names:
        return []
    return [
        f"{PRIVILEGED_MARK} **Privileged** ({', '.join(names)}): `oracle:U` reads the ground "
        "truth. At each frame gap it runs the step with and without vision from the current "
        "state, and uses vision where that lowers the gap's pose error (m² + 100 · rad²) by "
        "more than a threshold, fitted per drive so that its usage is U (within one gap). It "
        "is greedy and evaluation-only: a bound on what timing alone could gain with this "
        "model, not a method.",
        "",
    ]


def table3_markdown(results: Mapping) -> str | None:
    """Paper Table 3: each adaptive method against random and regular (and the oracle, if
    asked for) at its usage.

    Rows come from methods whose ``matched_to`` names the adaptive method; ``None`` when no
    method was matched.
    """
    groups: dict[str, list[str]] = {}
    for name, m in results["methods"].items():
        target = (m.get("matched_to") or {}).get("method")
        if target is not None and target in results["methods"]:
            groups.setdefault(target, []).append(name)
    if not groups:
        return None
    header = [
        "Adaptive method",
        "Strategy",
        "Selection",
        "Checkpoint",
        "Usage (%)",
        "t_rel (%)",
        "r_rel (°/100m)",
        "t_rmse (m)",
        "r_rmse (deg)",
        "GFLOPs/frame",
    ]
    rows = []
    for target, names in groups.items():
        for name in [target] + names:
            m = results["methods"][name]
            strategy = "adaptive" if name == target else shown_name(m["selection"].split(":")[0], m)
            same = name != target and m.get("checkpoint") == results["methods"][target].get(
                "checkpoint"
            )
            checkpoint = "the adaptive one" if same else f"`{_short_path(m.get('checkpoint'))}`"
            rows.append(
                [target, strategy, f"`{m['selection']}`", checkpoint]
                + [
                    method_cell(m, k)
                    for k in ("usage", "t_rel", "r_rel", "t_rmse", "r_rmse", "gflops")
                ]
            )
    return markdown_table(header, rows, text_columns=4)


def _short_path(path: str | None) -> str:
    """``…/RUN/last.pt`` → ``RUN/last.pt``: enough to tell checkpoints apart in a table."""
    if not path:
        return "?"
    parts = Path(path).parts
    return "/".join(parts[-2:])


def _short_path(path: str | None) -> str:
    """``…/RUN/last.pt`` → ``RUN/last.pt``: enough to tell checkpoints apart in a table."""
    if not path:
        return "?"
    parts = Path(path).parts
    return "/".join(parts[-2:])
