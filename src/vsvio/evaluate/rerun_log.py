"""A streamed run as a Rerun recording (``vsvio run --rerun FILE.rrd``).

Open the file in the Rerun viewer (``rerun FILE.rrd``) to scrub through a drive: each frame's
image, the policy's decision and probability, and the estimated and true trajectories. The
recording is written after the run from its :class:`~vsvio.evaluate.stream.SequenceRun`, so
the timing of the run is not the logging's. rerun-sdk is an optional extra
(``pip install -e ".[rerun]"``); nothing else in vsvio imports it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vsvio.errors import EvaluationError

APPLICATION = "vsvio"


def require_rerun(option: str = "--rerun") -> None:
    """Refuse early, with the install line, when rerun-sdk is missing."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise EvaluationError(
            f'{option} needs the optional rerun-sdk: pip install -e ".[rerun]" (or pip '
            'install "rerun-sdk>=0.46")'
        ) from None


def write_recording(path: str | os.PathLike, run, sequence) -> Path:
    """Write ``run`` of ``sequence`` as a Rerun recording at ``path``, atomically.

    Entities, on the timelines ``frame`` (0 … N-1) and ``time`` (the sequence's seconds):
    ``camera/image`` (each frame), ``policy/used_visual`` and ``policy/p_visual`` (at the
    frame that closes each gap; no p where the strategy has none), ``world/estimate`` and
    ``world/ground_truth`` (the position at each frame), and the whole paths as static
    ``world/estimate_path`` and ``world/ground_truth_path`` line strips.
    """
    import rerun as rr

    from vsvio.atomic import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(APPLICATION, recording_id=f"{run.sequence}-{run.selection}")
        rec.save(str(tmp))
        estimate = np.asarray(run.poses)[:, :3, 3]
        truth = None if sequence.poses is None else np.asarray(sequence.poses)[:, :3, 3]
        rec.log("world/estimate_path", rr.LineStrips3D([estimate]), static=True)
        if truth is not None:
            rec.log("world/ground_truth_path", rr.LineStrips3D([truth]), static=True)
        for k in range(len(run.poses)):
            rec.set_time("frame", sequence=k)
            rec.set_time("time", duration=float(run.timestamps[k] - run.timestamps[0]))
            if sequence.has_images:
                rec.log("camera/image", rr.Image(sequence.load_image(k)))
            rec.log("world/estimate", rr.Points3D([estimate[k]]))
            if truth is not None:
                rec.log("world/ground_truth", rr.Points3D([truth[k]]))
            if k > 0:  # the gap k-1 → k
                rec.log("policy/used_visual", rr.Scalars(float(run.decisions[k - 1])))
                p = float(run.probs[k - 1])
                if np.isfinite(p):
                    rec.log("policy/p_visual", rr.Scalars(p))
        rec.flush()
        del rec  # closes the file before it is renamed
    return path
