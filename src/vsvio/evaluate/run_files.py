"""The files of one streaming run: predicted poses, decisions and, with GT, its metrics."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from vsvio.atomic import atomic_write_text
from vsvio.evaluate.stream import SequenceRun
from vsvio.metrics import json_ready


def write_run_files(run: SequenceRun, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``NN_pred.txt`` (KITTI), ``NN_pred.tum``, ``NN_decisions.csv`` and, with GT,
    ``NN_metrics.json`` into ``out_dir``.

    The decisions CSV has one row per frame gap: ``frame`` is the frame that closed the gap
    (1 … N-1), ``used_visual`` 0/1, ``p_visual`` the policy's probability (empty if none).

    Returns:
        kind (``kitti``, ``tum``, ``decisions``, ``metrics``) → path written.
    """
    from vsvio.trajectory_io import write_kitti, write_tum

    out_dir = Path(out_dir)
    name = run.sequence
    paths = {
        "kitti": out_dir / f"{name}_pred.txt",
        "tum": out_dir / f"{name}_pred.tum",
        "decisions": out_dir / f"{name}_decisions.csv",
    }
    write_kitti(paths["kitti"], run.poses)
    write_tum(paths["tum"], run.poses, run.timestamps)
    lines = ["frame,used_visual,p_visual"]
    for gap, (d, p) in enumerate(zip(run.decisions, run.probs, strict=True)):
        lines.append(f"{gap + 1},{int(d)},{'' if not np.isfinite(p) else f'{p:.6f}'}")
    atomic_write_text(paths["decisions"], "\n".join(lines) + "\n")
    if run.metrics is not None:
        paths["metrics"] = out_dir / f"{name}_metrics.json"
        payload = {
            "sequence": name,
            "selection": run.selection,
            "seed": run.seed,
            "usage": run.usage,
            "ms_per_frame": run.ms_per_frame,
            **run.metrics,
        }
        atomic_write_text(paths["metrics"], json.dumps(json_ready(payload), indent=2) + "\n")
    return paths
