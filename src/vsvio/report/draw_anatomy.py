"""The policy-anatomy figure: mean p by frames since the last visual frame.

The paper's Figure 5 shows an integrate-and-fire policy along a drive: p falls to about 0
when the encoder runs and climbs until the next visual frame. This figure folds that
pattern over every gap of every run: one line per learned method, p against how many gaps
ago vision last ran. A flat line is a policy that ignores when it last looked. It draws
through :mod:`vsvio.report.canvas`'s figure and file helpers.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from vsvio.report.canvas import figure, line_colors, save_png


def plot_since_visual(path: str | os.PathLike, methods: Mapping[str, Mapping], title: str = ""):
    """:func:`since_visual_figure` as a PNG at ``path``."""
    return save_png(since_visual_figure(methods, title), Path(path))


def since_visual_figure(methods: Mapping[str, Mapping], title: str = ""):
    """Mean p per bin of frames since the last visual frame, one line per method.

    Args:
        methods: name → ``{"bins": [B labels], "mean": [B] (None/NaN for an empty bin),
            "n": [B] gap counts}``, as :func:`vsvio.evaluate.anatomy.pool_since` gives.
    """
    fig = figure(7.5, 3.8)
    ax = fig.subplots()
    bins: list[str] = []
    totals = None
    for (name, profile), color in zip(methods.items(), line_colors(len(methods)), strict=True):
        bins = list(profile["bins"])
        mean = np.array([np.nan if v is None else v for v in profile["mean"]], dtype=float)
        counts = np.asarray(profile["n"], dtype=int)
        totals = counts if totals is None else np.maximum(totals, counts)
        ax.plot(np.arange(len(bins)), mean, color=color, marker="o", lw=1.6, label=name)
    x = np.arange(len(bins))
    ax.set_xticks(x)
    # Gap counts under each bin: a mean over 3 gaps means little.
    counts = totals if totals is not None else np.zeros(len(bins), dtype=int)
    ax.set_xticklabels([f"{b}\nn={n}" for b, n in zip(bins, counts, strict=True)], fontsize=8)
    ax.set_xlabel("frame gaps since the last visual frame (1 = right after one)")
    ax.set_ylabel("mean probability of vision p")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or "policy anatomy: p by frames since the last visual frame")
    return fig
