"""The figure and file helpers of vsvio's drawing modules (``vsvio.report.draw*``).

Every figure is a :class:`matplotlib.figure.Figure` on its own Agg canvas, never pyplot's
global state, so drawing works headless, in threads and in tests; a PNG is written
atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vsvio.atomic import atomic_path

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
DPI = 120


def figure(width: float, height: float):
    """An empty ``width`` x ``height`` inch figure on an Agg canvas, constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG at ``path`` (atomically); return the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def plane_xy(poses_or_positions: np.ndarray, plane: tuple[str, str]) -> np.ndarray:
    """``(N, 2)`` coordinates of ``(N, 4, 4)`` poses or ``(N, 3)`` positions on ``plane``."""
    arr = np.asarray(poses_or_positions, dtype=np.float64)
    positions = arr[:, :3, 3] if arr.ndim == 3 else arr[:, :3]
    return positions[:, [_AXIS_INDEX[plane[0]], _AXIS_INDEX[plane[1]]]]


def style_top_view(ax, plane: tuple[str, str]) -> None:
    """Axis labels in metres, equal aspect and a light grid for a top view on ``plane``."""
    ax.set_xlabel(f"{plane[0]} (m)")
    ax.set_ylabel(f"{plane[1]} (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def line_colors(count: int) -> list:
    """``count`` distinct line colours (tab10, repeating)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(count)]
