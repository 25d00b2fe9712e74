"""Stream one sequence through a model, frame by frame, and keep what it decided.

:func:`run_sequence` is the one place a sequence meets :class:`vsvio.inference.StreamingVIO`
during evaluation, and training validation calls it too, so a validation t_rel and the
``vsvio evaluate`` t_rel of a checkpoint are the same code.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vsvio.metrics import trajectory_metrics, visual_usage
from vsvio.progress import ProgressBar

logger = logging.getLogger(__name__)


@dataclass
class SequenceRun:
    """One streaming run of one sequence.

    Attributes:
        sequence: sequence name.
        selection: the selection string it ran with.
        seed: the seed of the run's random source.
        rel_poses: ``(N-1, 6)`` predicted relative poses ``[rx, ry, rz, tx, ty, tz]``.
        poses: ``(N, 4, 4)`` accumulated poses; ``poses[0]`` is the first GT pose (identity
            without GT), so that the path is drawn in the GT's frame.
        decisions: ``(N-1,)`` int 0/1, ``1`` = the visual encoder ran for that gap.
        probs: ``(N-1,)`` float probability of using vision (NaN where there was none).
        ms_per_frame: mean wall time of one ``push``, ms.
        timestamps: ``(N,)`` seconds.
        metrics: :func:`vsvio.metrics.trajectory_metrics` output, ``None`` without GT.
        extra: what a selection adds about its run (the oracle's fitted threshold).
        camera_faults: gaps the camera check took blind (blank or frozen frames, and the
            gap after them: :mod:`vsvio.camera_check`).
    """

    sequence: str
    selection: str
    seed: int
    rel_poses: np.ndarray
    poses: np.ndarray
    decisions: np.ndarray
    probs: np.ndarray
    ms_per_frame: float
    timestamps: np.ndarray
    metrics: dict | None
    extra: dict | None = None
    camera_faults: int = 0

    @property
    def usage(self) -> float:
        """Visual usage in %."""
        return visual_usage(self.decisions)


def run_sequence(
    model,
    sequence,
    selection: str,
    seed: int = 0,
    device: str = "cpu",
    progress: bool = False,
    on_frame: Callable[[], None] | None = None,
    engine="reference",
    dtype: str = "fp32",
) -> SequenceRun:
    """Stream one sequence through the model, frame by frame, as a deployed system would.

    Args:
        model: a :class:`vsvio.model.VIO` (any preset) in eval mode, or an
            :class:`~vsvio.export.ExportedModel` for the onnx engine.
        sequence: a :class:`vsvio.data.sequence.Sequence` with images.
        selection: selection string (``learned``, ``full``, ``random:0.3``, …).
        seed: seed of the strategy's random source.
        device: torch device string.
        progress: show a progress bar (for interactive use).
        on_frame: called after every pushed frame (the evaluation's overall bar).
        engine, dtype: how a step is computed (:data:`vsvio.engine.ENGINES`); the default
            ``reference`` fp32 is the model's own step. ``engine`` may be a
            :class:`vsvio.engine.choice.EngineChoice` (``--engine``/``--dtype``), which
            then names the dtype too.

    Returns:
        The :class:`SequenceRun`; ``metrics`` is filled when the sequence has GT.
    """
    from vsvio.engine.choice import EngineChoice
    from vsvio.inference import StreamingVIO

    if isinstance(engine, EngineChoice):
        engine = engine.build(model, device)
    vio = StreamingVIO(model, selection=selection, device=device, seed=seed, engine=engine,
                       dtype=dtype)  # fmt: skip
    start = None if sequence.poses is None else sequence.poses[0]
    vio.reset(initial_pose=start)
    with ProgressBar(progress) as bar:
        task = bar.add_task(f"{sequence.name} · {selection}", total=len(sequence))

        def advance() -> None:
            bar.advance(task)
            if on_frame is not None:
                on_frame()

        pushes = ((frame.image, frame.imu) for frame in sequence.frames())
        out = vio.stream(pushes, after_push=advance)
    faults = 0 if vio.camera is None else vio.camera.faults
    if faults:
        logger.info("%s · %s: the camera check took %d of %d gaps blind (blank or frozen "
                    "frames, and the gap after them)", sequence.name, selection, faults,
                    vio.steps)  # fmt: skip
    poses = out["poses"]
    metrics = None if sequence.poses is None else trajectory_metrics(sequence.poses, poses)
    return SequenceRun(
        sequence=sequence.name,
        selection=selection,
        seed=int(seed),
        rel_poses=out["rel_poses"],
        poses=poses,
        decisions=out["decisions"],
        probs=out["probs"],
        ms_per_frame=1000.0 * float(out["seconds"].sum()) / max(1, len(sequence) - 1),
        timestamps=np.asarray(sequence.timestamps, dtype=np.float64),
        metrics=metrics,
        camera_faults=faults,
    )
