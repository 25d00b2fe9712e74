"""The robustness table: t_rel, r_rel and usage of every method under every sensor fault.

Pure functions on the ``results["robustness"]`` part of an evaluation's results::

    {"faults": ["none", "blur:9", "imu-bias:0.3@100-200", ...],
     "methods": {NAME: {"selection": str,
                        "faults": {FAULT: {"mean": {METRIC: float | None},
                                           "std": {METRIC: float | None},
                                           "sequences": {SEQ: {METRIC: {"mean", "std", "n"}}}}}}}}

``"none"`` is the clean evaluation of Tables 1–3. Metrics and units are those of
:mod:`vsvio.report.summary`.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping

from vsvio.report.tables import csv_value, fmt, markdown_table

COLUMNS: tuple[str, ...] = ("t_rel", "r_rel", "usage")


def robustness_rows(robustness: Mapping) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)``: one row per fault and method with t_rel, r_rel and usage (mean ±
    std over seeds), and the change of t_rel and usage from the clean run. The report's
    table and the console's are drawn from these."""
    header = ["fault", "method", "t_rel (%)", "r_rel (deg/100m)", "usage (%)",
              "Δ t_rel", "Δ usage"]  # fmt: skip
    rows = []
    for fault in robustness["faults"]:
        for name, method in robustness["methods"].items():
            entry = method["faults"].get(fault)
            if entry is None:
                continue
            clean = method["faults"].get("none")
            cells = [fmt(entry["mean"].get(k), entry["std"].get(k), k) for k in COLUMNS]
            rows.append(
                [fault if fault != "none" else "none (clean)", name, *cells,
                 _delta(entry, clean, "t_rel"), _delta(entry, clean, "usage")]
            )  # fmt: skip
    return header, rows


def robustness_markdown(robustness: Mapping) -> str:
    """:func:`robustness_rows` as a Markdown table (faults as code)."""
    header, rows = robustness_rows(robustness)
    rows = [[f"`{r[0]}`" if r[0] != "none (clean)" else r[0], *r[1:]] for r in rows]
    return markdown_table(header, rows, text_columns=2)


def _delta(entry: Mapping, clean: Mapping | None, metric: str) -> str:
    if clean is None or entry is clean:
        return ""
    now, before = entry["mean"].get(metric), clean["mean"].get(metric)
    if now is None or before is None:
        return "n/a"
    return f"{now - before:+.{1 if metric == 'usage' else 2}f}"


def robustness_section(robustness: Mapping) -> list[str]:
    """The report's Markdown lines: what was done, the table, how to read it."""
    return [
        "## Robustness under sensor faults",
        "",
        "Each method streamed again with faulty sensors (`--degrade MODE[:LEVEL][@FRAMES]`, "
        "one fault at a time; see `vsvio.evaluate.degrade` for the modes). Every method meets the "
        "same degraded frames and IMU for a given seed. Δ is the change from the clean run "
        "(t_rel in points of %, usage in points of %).",
        "",
        robustness_markdown(robustness),
        "",
    ]


def robustness_csv(robustness: Mapping) -> str:
    """``fault, method, selection, t_rel_mean, t_rel_std, …`` for every fault and method."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    header = ["fault", "method", "selection"]
    for metric in COLUMNS:
        header += [f"{metric}_mean", f"{metric}_std"]
    writer.writerow(header)
    for fault in robustness["faults"]:
        for name, method in robustness["methods"].items():
            entry = method["faults"].get(fault)
            if entry is None:
                continue
            row = [fault, name, method["selection"]]
            for metric in COLUMNS:
                row += [csv_value(entry["mean"].get(metric)), csv_value(entry["std"].get(metric))]
            writer.writerow(row)
    return buf.getvalue()
