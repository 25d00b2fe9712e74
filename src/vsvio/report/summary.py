"""Evaluation results → mean ± std summaries and Markdown / CSV / JSON tables.

Pure functions on the plain results dict that :func:`vsvio.evaluate.evaluate_methods` builds,
plus :func:`write_report`, which writes every table atomically. The Markdown tables take the
shapes of the paper's Tables 1–3:

1. accuracy and cost per method: t_rmse, r_rmse, usage, GFLOPs (and ms) per frame;
2. t_rel / r_rel / usage per sequence and on average;
3. the adaptive policy against random sampling and regular skipping at its own usage.

The results dict::

    {"dataset": "kitti", "data_root": str, "sequences": ["05", ...], "seeds": [0, ...],
     "methods": {NAME: {"checkpoint": str, "selection": str, "deterministic": bool,
                        "seeds": [int, ...], "matched_to": None | {"method", "usage"},
                        "runs": [{"sequence", "seed", METRIC: float | None, ...}, ...],
                        "sequences": {SEQ: {METRIC: {"mean", "std", "n"}}},
                        "mean": {METRIC: float | None}, "std": {METRIC: float | None}}},
     "plots": {KIND: ...relative PNG paths...}}

Units: usage and t_rel in %, r_rel in deg/100m, t_rmse and ATE in m, r_rmse in degrees,
GFLOPs per frame, ms per frame. Std is the population std (ddof 0) over seeds.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from vsvio.atomic import atomic_write_text
from vsvio.metrics import json_ready
from vsvio.report.matched import privileged_note, shown_name, table3_markdown
from vsvio.report.tables import csv_value as _csv
from vsvio.report.tables import (
    fmt,  # noqa: F401  (callers format with report.fmt)
    method_cell,
)
from vsvio.report.tables import markdown_table as _table

METRICS: tuple[str, ...] = (
    "t_rel",
    "r_rel",
    "t_rmse",
    "r_rmse",
    "ate",
    "scale",
    "path_ratio",
    "usage",
    "gflops",
    "ms_per_frame",
)
UNITS: dict[str, str] = {
    "t_rel": "%",
    "r_rel": "deg/100m",
    "t_rmse": "m",
    "r_rmse": "deg",
    "ate": "m",
    "scale": "",
    "path_ratio": "",
    "usage": "%",
    "gflops": "GFLOPs/frame",
    "ms_per_frame": "ms/frame",
}


def _value(row: Mapping, metric: str) -> float:
    value = row.get(metric)
    return math.nan if value is None else float(value)


def _stats(values: Iterable[float]) -> dict:
    arr = np.asarray(list(values), dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(arr.mean()), "std": float(arr.std()), "n": int(arr.size)}


def aggregate_runs(
    runs: list[Mapping], sequences: list[str] | None = None, metrics: tuple[str, ...] = METRICS
) -> dict:
    """Mean ± std over seeds, per sequence and on average over sequences.

    The average is taken per seed first (plain mean over the sequences that seed ran; a
    sequence without a value, e.g. t_rel of a path shorter than 100 m, is left out), and
    the mean ± std is then over those per-seed averages. A deterministic method has one
    run per sequence, so its std is 0.

    Args:
        runs: one row per (sequence, seed): ``{"sequence", "seed", METRIC: float | None}``.
        sequences: the order of the per-sequence entries; the order of first appearance
            when ``None``.
        metrics: the row keys to aggregate (the policy anatomy has its own).

    Returns:
        ``{"sequences": {SEQ: {METRIC: {"mean", "std", "n"}}}, "mean": {METRIC: float |
        None}, "std": {METRIC: float | None}}``.
    """
    if sequences is None:
        sequences = list(dict.fromkeys(str(r["sequence"]) for r in runs))
    per_sequence = {}
    for seq in sequences:
        rows = [r for r in runs if str(r["sequence"]) == seq]
        per_sequence[seq] = {m: _stats(_value(r, m) for r in rows) for m in metrics}
    seeds = list(dict.fromkeys(int(r["seed"]) for r in runs))
    mean: dict[str, float | None] = {}
    std: dict[str, float | None] = {}
    for metric in metrics:
        per_seed = []
        for seed in seeds:
            values = np.array([_value(r, metric) for r in runs if int(r["seed"]) == seed])
            values = values[np.isfinite(values)]
            if values.size:
                per_seed.append(float(values.mean()))
        stats = _stats(per_seed)
        mean[metric], std[metric] = stats["mean"], stats["std"]
    return json_ready({"sequences": per_sequence, "mean": mean, "std": std})


def summary(results: Mapping) -> dict:
    """The ``--json`` shape: ``{"methods": {NAME: {"sequences", "mean", "std", ...}}}``, and
    after ``--degrade`` ``"robustness": {"faults": [...], "methods": {NAME: {FAULT: {"mean",
    "std"}}}}``.

    Besides the aggregates each method keeps ``checkpoint``, ``selection``,
    ``deterministic``, ``privileged`` and ``seeds`` so that the numbers can be traced to
    their runs, and a learned method its ``anatomy`` (mean, std, since_last_visual).
    """
    keep = ("checkpoint", "selection", "deterministic", "privileged", "seeds", "matched_to")
    methods = {}
    for name, method in results["methods"].items():
        entry = {k: method[k] for k in keep if k in method}
        entry.update(
            {
                "sequences": method["sequences"],
                "mean": method["mean"],
                "std": method["std"],
            }
        )
        if method.get("anatomy"):
            entry["anatomy"] = {
                k: method["anatomy"][k] for k in ("mean", "std", "since_last_visual")
            }
        methods[name] = entry
    out: dict = {"methods": methods}
    if results.get("robustness"):  # every fault's aggregates, without the per-run rows
        rob = results["robustness"]
        out["robustness"] = {
            "faults": list(rob["faults"]),
            "methods": {
                name: {
                    fault: {"mean": e["mean"], "std": e["std"]} for fault, e in m["faults"].items()
                }  # fmt: skip
                for name, m in rob["methods"].items()
            },
        }
    return json_ready(out)


def table1_markdown(results: Mapping) -> str:
    """Paper Table 1: relative-pose RMSE, usage and cost per method (mean ± std)."""
    header = [
        "Method",
        "Selection",
        "Runs",
        "t_rmse (m)",
        "r_rmse (deg)",
        "ATE (m)",
        "Usage (%)",
        "GFLOPs/frame",
        "ms/frame",
    ]
    rows = []
    for name, m in results["methods"].items():
        rows.append(
            [shown_name(name, m), f"`{m['selection']}`", str(len(m.get("seeds", [])))]
            + [
                method_cell(m, k)
                for k in ("t_rmse", "r_rmse", "ate", "usage", "gflops", "ms_per_frame")
            ]
        )
    return _table(header, rows, text_columns=2)


def table2_markdown(results: Mapping) -> str:
    """Paper Table 2: t_rel / r_rel / usage for every sequence and on average."""
    sequences = [str(s) for s in results["sequences"]]
    header = ["Method"]
    for seq in sequences + ["Avg"]:
        header += [f"{seq} t_rel (%)", f"{seq} r_rel (°/100m)", f"{seq} usage (%)"]
    rows = []
    for name, m in results["methods"].items():
        row = [shown_name(name, m)]
        for seq in sequences + [None]:
            row += [method_cell(m, k, seq) for k in ("t_rel", "r_rel", "usage")]
        rows.append(row)
    return _table(header, rows)


def scale_markdown(results: Mapping) -> str:
    """Scale per sequence: the Sim(3) alignment's scale and the path-length ratio."""
    sequences = [str(s) for s in results["sequences"]]
    header = ["Method"]
    for seq in sequences + ["Avg"]:
        header += [f"{seq} scale", f"{seq} path ratio"]
    rows = []
    for name, m in results["methods"].items():
        row = [shown_name(name, m)]
        for seq in sequences + [None]:
            row += [method_cell(m, k, seq) for k in ("scale", "path_ratio")]
        rows.append(row)
    return _table(header, rows)


def _plot_lines(plots: Mapping) -> list[str]:
    """Markdown image lines for every plot in ``results["plots"]`` (paths relative)."""
    titles = {
        "trajectory": "Trajectories (top view), ground truth against every method",
        "speed": "Speed along the path",
        "usage_heatmap": "Visual usage along the path (moving average over 31 frames)",
        "usage_by_motion": "Usage against angular velocity and speed (paper Fig. 6)",
        "decisions": "Decisions d_t and probabilities p_t (paper Fig. 5)",
        "anatomy": "Policy anatomy: mean p by frames since the last visual frame",
    }
    lines: list[str] = []
    for kind, title in titles.items():
        entries = plots.get(kind)
        if not entries:
            continue
        lines += [f"### {title}", ""]
        for label, rel in _flatten(entries):
            lines += [f"**{label}**" if label else "", "", f"![{kind} {label}]({rel})", ""]
    return lines


def _flatten(entries, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(entries, str):
        return [(prefix, entries)]
    out = []
    for key, value in entries.items():
        out += _flatten(value, f"{prefix} · {key}" if prefix else str(key))
    return out


def markdown_report(results: Mapping) -> str:
    """The whole ``report.md``: settings, Tables 1–3, notes and plots."""
    methods = results["methods"]
    deterministic = [n for n, m in methods.items() if m.get("deterministic")]
    seeds = results.get("seeds", [])
    lines = [f"# {results.get('title') or 'vsvio evaluation report'}", ""]
    if results.get("notes"):
        lines += [*results["notes"], ""]
    lines += [
        f"- dataset: `{results.get('dataset', '?')}` at `{results.get('data_root', '?')}`",
        f"- sequences: {', '.join(str(s) for s in results['sequences'])}",
        f"- seeds: {len(seeds)} ({', '.join(str(s) for s in seeds)})",
        f"- device: `{results.get('device', 'cpu')}`",
        "",
        "Values are mean ± std over seeds (population std). The average over sequences is "
        "taken per seed, then over seeds. Units: usage and t_rel in %, r_rel in deg/100m, "
        "t_rmse and ATE (SE(3)-aligned) in m, r_rmse in degrees; GFLOPs per frame are "
        "counted from the decisions (usage × visual encoder + the rest of the model), ms "
        "per frame are timed.",
        "",
    ]
    if deterministic:
        lines += [
            "Deterministic methods ("
            + ", ".join(f"{n} = `{methods[n]['selection']}`" for n in deterministic)
            + ") give the same result for every seed, so they were run once; their std is 0 "
            "by construction.",
            "",
        ]
    lines += privileged_note(results)
    lines += ["## Table 1: accuracy and cost", "", table1_markdown(results), ""]
    lines += ["## Table 2: per sequence", "", table2_markdown(results), ""]
    lines += [
        "t_rel / r_rel are the KITTI devkit metrics over 100–800 m segments; `n/a` means "
        "the path is shorter than 100 m.",
        "",
        "## Scale per sequence",
        "",
        scale_markdown(results),
        "",
        "scale: the Sim(3) (Umeyama) alignment's scale factor onto the ground truth, above "
        "1 where the estimate is too short; path ratio: estimated over true path length, "
        "below 1 where it is too short.",
        "",
    ]
    table3 = table3_markdown(results)
    lines += ["## Table 3: matched visual usage", ""]
    if table3 is None:
        lines += ["No adaptive (`learned`) method was evaluated, so there is no comparison.", ""]
    else:
        lines += [
            "Each adaptive method against random sampling (`random:P`, P = the adaptive "
            "usage) and regular skipping (`regular:N`, vision every N-th frame gap, "
            "N = round(100 / usage); the matched one at a random phase per seed, "
            "`regular:N:any`, so that its mean is over where its visual gaps fall) at its "
            "measured visual usage. The Checkpoint column "
            "says whether a row reuses the adaptive checkpoint with that selection at "
            "inference, or is a model trained with that selection. `oracle` rows "
            "(`--matched-oracle`) are the privileged oracle at the same usage.",
            "",
            table3,
            "",
        ]
    from vsvio.report.anatomy import anatomy_section

    lines += anatomy_section(results)
    if results.get("robustness"):
        from vsvio.report.robustness import robustness_section

        lines += robustness_section(results["robustness"])
    plot_lines = _plot_lines(results.get("plots", {}))
    if plot_lines:
        lines += ["## Plots", ""] + plot_lines
    return "\n".join(lines).rstrip() + "\n"


def results_csv(results: Mapping) -> str:
    """Aggregated CSV: one row per method and sequence (and ``all`` for the average)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    header = ["method", "selection", "sequence", "runs"]
    for metric in METRICS:
        header += [f"{metric}_mean", f"{metric}_std"]
    writer.writerow(header)
    for name, m in results["methods"].items():
        for seq, stats in m["sequences"].items():
            row = [name, m["selection"], seq, stats["usage"]["n"]]
            for metric in METRICS:
                row += [_csv(stats[metric]["mean"]), _csv(stats[metric]["std"])]
            writer.writerow(row)
        row = [name, m["selection"], "all", len(m.get("seeds", []))]
        for metric in METRICS:
            row += [_csv(m["mean"][metric]), _csv(m["std"][metric])]
        writer.writerow(row)
    return buf.getvalue()


def runs_csv(results: Mapping) -> str:
    """Raw CSV: one row per method, sequence and seed, as measured."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["method", "selection", "sequence", "seed", *METRICS])
    for name, m in results["methods"].items():
        for run in m["runs"]:
            writer.writerow(
                [name, m["selection"], run["sequence"], run["seed"]]
                + [_csv(run.get(metric)) for metric in METRICS]
            )
    return buf.getvalue()


def write_report(results: Mapping, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``results.json``, ``results.csv``, ``runs.csv``, ``report.md`` and, after a
    robustness evaluation, ``robustness.csv``, atomically.

    Returns:
        kind → written path.
    """
    out_dir = Path(out_dir)
    paths = {
        "json": out_dir / "results.json",
        "csv": out_dir / "results.csv",
        "runs_csv": out_dir / "runs.csv",
        "markdown": out_dir / "report.md",
    }
    atomic_write_text(paths["json"], json.dumps(json_ready(dict(results)), indent=2) + "\n")
    atomic_write_text(paths["csv"], results_csv(results))
    atomic_write_text(paths["runs_csv"], runs_csv(results))
    atomic_write_text(paths["markdown"], markdown_report(results))
    if results.get("robustness"):
        from vsvio.report.robustness import robustness_csv

        paths["robustness_csv"] = out_dir / "robustness.csv"
        atomic_write_text(paths["robustness_csv"], robustness_csv(results["robustness"]))
    return paths
