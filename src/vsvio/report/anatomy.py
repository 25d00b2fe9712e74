"""The report's policy-anatomy section: how each learned policy's probability moves.

Pure functions on the ``"anatomy"`` entry that :func:`vsvio.evaluate.evaluate_methods` adds
to every method whose selection runs the policy::

    {"runs": [{"sequence", "seed", KEY: float | None, "since_last_visual": {"mean", "n"}}],
     "sequences": {SEQ: {KEY: {"mean", "std", "n"}, "since_last_visual": {...}}},
     "mean": {KEY: float | None}, "std": {KEY: float | None},
     "since_last_visual": {"bins": ["1", …, "10+"], "mean": [...], "n": [...]}}

The keys are those of :data:`vsvio.evaluate.anatomy.KEYS`; see that module for what each
one measures.
"""

from __future__ import annotations

from collections.abc import Mapping

from vsvio.report.tables import fmt, markdown_table

#: Report columns: (key, header).
COLUMNS: tuple[tuple[str, str], ...] = (
    ("p_after_used", "p after a used gap"),
    ("p_after_skipped", "p after a skipped gap"),
    ("p_ratio", "ratio"),
    ("p_std", "std of p"),
    ("spearman_speed", "ρ(p, speed)"),
    ("spearman_angular_speed", "ρ(p, angular speed)"),
)


def anatomy_methods(results: Mapping) -> dict[str, Mapping]:
    """``{name: anatomy entry}`` of the methods that have one, in the results' order."""
    return {n: m["anatomy"] for n, m in results["methods"].items() if m.get("anatomy")}


def anatomy_markdown(results: Mapping) -> str | None:
    """Per method and drive, and on average: the figures of :data:`COLUMNS`, mean ± std."""
    methods = anatomy_methods(results)
    if not methods:
        return None
    header = ["Method", "Drive", *(title for _, title in COLUMNS)]
    rows = []
    for name, entry in methods.items():
        for seq, stats in entry["sequences"].items():
            cells = [fmt(stats[k]["mean"], stats[k]["std"], k) for k, _ in COLUMNS]
            rows.append([name, str(seq), *cells])
        cells = [fmt(entry["mean"].get(k), entry["std"].get(k), k) for k, _ in COLUMNS]
        rows.append([f"**{name}**", "all", *cells])
    return markdown_table(header, rows, text_columns=2)


def since_markdown(results: Mapping) -> str | None:
    """Mean ``p`` by frames since the last visual frame, pooled over every run's gaps."""
    methods = anatomy_methods(results)
    if not methods:
        return None
    bins = next(iter(methods.values()))["since_last_visual"]["bins"]
    rows = []
    for name, entry in methods.items():
        profile = entry["since_last_visual"]
        rows.append([name, "mean p", *(fmt(v) for v in profile["mean"])])
        rows.append(["", "gaps", *(str(n) for n in profile["n"])])
    return markdown_table(["Method", "", *bins], rows, text_columns=2)


def anatomy_section(results: Mapping) -> list[str]:
    """The report's Markdown lines; none when no method runs the policy."""
    table = anatomy_markdown(results)
    if table is None:
        return []
    return [
        "## Policy anatomy",
        "",
        "For each method whose selection runs the policy: p is its probability of using "
        "vision on a frame gap (the forced first gap has none). *p after a used / skipped "
        "gap* is the mean p on the gaps right after a gap that ran the visual encoder / "
        "skipped it, and *ratio* is the first over the second (the paper's integrate-and-"
        "fire policy has a ratio near 0). *std of p* is taken along each drive. ρ is "
        "Spearman's rank correlation of p with the ground-truth speed and angular speed of "
        "each gap (the paper's Fig. 6 direction: positive with speed, negative with angular "
        "speed). Each figure is computed per run, then averaged as the tables above.",
        "",
        table,
        "",
        "Mean p by frames since the last visual frame (1 = right after one), pooled over "
        "all runs' gaps; an integrate-and-fire policy climbs from left to right:",
        "",
        str(since_markdown(results)),
        "",
    ]
