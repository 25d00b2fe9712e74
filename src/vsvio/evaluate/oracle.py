"""The oracle: a greedy, privileged selection that measures how much *when* to look can gain.

``oracle:U`` is for ``vsvio evaluate`` only, because it reads the ground truth. At each frame
gap it runs the model's step both ways from the current state, vision on and vision off
(:class:`OracleEngine`: the model's update twice). It scores each branch's relative pose against
the ground truth with the training loss's weighting (:func:`gap_error`), uses vision where
the gain ``error without - error with`` exceeds a threshold, and continues from the chosen
branch's state. The first gap uses vision, as with every selection. The threshold is fitted
per drive (:func:`fit_threshold`), so that the drive's usage is U within
:data:`TOLERANCE_GAPS` gap(s).

It is greedy (each gap looks one step ahead) and privileged (no deployed system knows the
ground truth), so it bounds what a policy could gain from timing alone on the same model
and drive, rather than being a method. Each threshold tried is one more streaming pass over
the drive, so an oracle costs up to :data:`MAX_PASSES` evaluations of ``full``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vsvio.engine.reference import ReferenceEngine
from vsvio.errors import EvaluationError
from vsvio.evaluate.stream import SequenceRun, run_sequence
from vsvio.metrics import trajectory_metrics
from vsvio.model.selection import Oracle, parse_selection

logger = logging.getLogger(__name__)

#: Weight of the angle error against the translation error, as in the training loss
#: (:func:`vsvio.train.losses.vio_loss`'s ``angle_weight``): m² + 100 · rad².
ANGLE_WEIGHT = 100.0
#: Streaming passes allowed to fit one drive's threshold.
MAX_PASSES = 12
#: How far (in frame gaps) the fitted drive's visual gaps may lie from U of its gaps.
TOLERANCE_GAPS = 1


def gap_error(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """The training loss's pose error of relative poses: ``|Δt|² + 100·|Δangles|²``.

    Args:
        pred, gt: ``(..., 6)`` ``[rx, ry, rz (rad), tx, ty, tz (m)]``.

    Returns:
        ``(...)`` in m² (the angle part weighted as m²).
    """
    diff = np.asarray(pred, dtype=np.float64) - np.asarray(gt, dtype=np.float64)
    return np.sum(diff[..., 3:] ** 2, axis=-1) + ANGLE_WEIGHT * np.sum(diff[..., :3] ** 2, axis=-1)


class OracleEngine(ReferenceEngine):
    """The model's update both ways at every gap; the branch the threshold picks goes on.

    Args:
        model: the network (eval mode).
        gt_rel: ``(N-1, 6)`` ground-truth relative poses of the drive's gaps.
        threshold: vision where ``error without - error with > threshold``.
        device: where the model is.

    Attributes:
        gains: ``(N-1,)`` each gap's gain along this pass (NaN for the forced gap 0).
    """

    name = "oracle"

    def __init__(self, model, gt_rel: np.ndarray, threshold: float, device="cpu") -> None:
        super().__init__(model, device=device)
        self.gt_rel = np.asarray(gt_rel, dtype=np.float64)
        self.threshold = float(threshold)
        self.gains = np.full(len(self.gt_rel), np.nan)

    def step(self, imu, selection, step, generator, camera_ok=True):
        self.begin(imu)
        if not camera_ok:  # the frames cannot show the gap: blind, as for every selection
            without, self._hc = self.advance(False)
            return without, False, float("nan")
        self.encode()
        with_vision, state = self.advance(True)
        if step == 0:  # the first gap uses vision, as with every selection
            self._hc = state
            return with_vision, True, float("nan")
        without, state_without = self.advance(False)
        gt = self.gt_rel[step]
        gain = float(gap_error(without, gt) - gap_error(with_vision, gt))
        self.gains[step] = gain
        if gain > self.threshold:
            self._hc = state
            return with_vision, True, float("nan")
        self._hc = state_without
        return without, False, float("nan")


@dataclass
class OraclePass:
    """One streaming pass at one threshold: its run and each gap's gain."""

    run: SequenceRun
    gains: np.ndarray

    @property
    def visual_gaps(self) -> int:
        return int(self.run.decisions.sum())


def target_gaps(usage: float, gaps: int) -> int:
    """Visual gaps of a drive of ``gaps`` gaps at usage share ``usage``: the forced first
    one at least, every gap at most."""
    return min(gaps, max(1, round(usage * gaps)))


def _guess(gains: np.ndarray, target: int) -> float:
    """The threshold that gives ``target`` visual gaps if the gains stayed as in this pass:
    midway between the gains ranked ``target-1`` and ``target`` (the forced gap is free)."""
    ranked = np.sort(gains[np.isfinite(gains)])[::-1]
    want = target - 1
    if want <= 0:
        return float(ranked[0]) if ranked.size else math.inf
    if want >= ranked.size:
        return -math.inf
    return float(0.5 * (ranked[want - 1] + ranked[want]))


def _secant(a: tuple[float, int], b: tuple[float, int], target: int) -> float:
    """Where the line through two ``(threshold, visual gaps)`` points meets ``target``;
    NaN where the points do not fall with the threshold (no line to follow)."""
    (t1, c1), (t2, c2) = a, b
    if not (math.isfinite(t1) and math.isfinite(t2)) or t1 == t2 or (c2 - c1) * (t2 - t1) >= 0:
        return math.nan
    return t2 + (target - c2) * (t2 - t1) / (c2 - c1)


def fit_threshold(
    run_pass: Callable[[float], OraclePass],
    gaps: int,
    usage: float,
    max_passes: int = MAX_PASSES,
    tolerance: int = TOLERANCE_GAPS,
) -> tuple[OraclePass, float, int]:
    """Search the threshold whose pass uses vision on ``target_gaps(usage, gaps)`` gaps.

    A bracketed search on the count of visual gaps, which falls as the threshold rises.
    The first pass (threshold 0: vision wherever it helps at all) ranks its own gains for
    the next guess. After that the line through the bracket's ends (regula falsi), or
    through the last two passes while one end is open, gives the guess; a guess outside
    the bracket, or a third move of the same end in a row, takes the bracket's midpoint
    instead. The count need not be monotone (a decision changes the later states), so the
    pass closest to the target is kept.

    Args:
        run_pass: streams the drive at a threshold.
        gaps: the drive's frame gaps.
        usage: the target share in (0, 1].
        max_passes: passes allowed.
        tolerance: the visual-gap distance from the target that ends the search.

    Returns:
        ``(the closest pass, its threshold, passes made)``.
    """
    target = target_gaps(usage, gaps)
    if target >= gaps:  # every gap: no threshold to search
        return run_pass(-math.inf), -math.inf, 1
    lo, hi = (-math.inf, gaps), (math.inf, 1)  # (threshold, count): count(lo) > target > …
    threshold, points, moves = 0.0, [], []
    best: tuple[OraclePass, float] | None = None
    while len(points) < max_passes:
        result = run_pass(threshold)
        points.append((threshold, result.visual_gaps))
        miss = abs(result.visual_gaps - target)
        if best is None or miss < abs(best[0].visual_gaps - target):
            best = (result, threshold)
        if miss <= tolerance:
            break
        side = "lo" if result.visual_gaps > target else "hi"
        lo, hi = (points[-1], hi) if side == "lo" else (lo, points[-1])
        moves.append(side)
        finite = math.isfinite(lo[0]) and math.isfinite(hi[0])
        if len(points) == 1:
            guess = _guess(result.gains, target)
        elif finite:
            guess = _secant(lo, hi, target)
        else:
            guess = _secant(points[-2], points[-1], target)
        stuck = len(moves) >= 3 and len(set(moves[-3:])) == 1
        if lo[0] < guess < hi[0] and not (stuck and finite):
            threshold = guess
        elif finite:
            threshold = 0.5 * (lo[0] + hi[0])
        else:  # one end is open: this pass's ranking, or a step of the gains' own size
            ranked = _guess(result.gains, target)
            step = max(abs(threshold), float(np.nanmedian(np.abs(result.gains[1:]))), 1e-12)
            if math.isfinite(lo[0]):  # every pass so far used vision too often
                threshold = ranked if ranked > lo[0] else lo[0] + step
            else:
                threshold = ranked if ranked < hi[0] else hi[0] - step
    assert best is not None
    return best[0], best[1], len(points)


def run_oracle(
    model,
    sequence,
    selection: str,
    seed: int = 0,
    device: str = "cpu",
    on_frame: Callable[[], None] | None = None,
) -> SequenceRun:
    """Stream ``oracle:U`` over one drive: fit its threshold, return the closest pass.

    Args:
        model: a :class:`vsvio.model.VIO` in eval mode.
        sequence: a sequence with images and ground-truth poses (possibly degraded).
        selection: ``oracle:U``.
        seed: recorded with the run (the oracle draws nothing).
        device: torch device string.
        on_frame: called per pushed frame; topped up to :data:`MAX_PASSES` passes at the end,
            as the evaluation's progress bar counts an oracle.

    Returns:
        The run, with ``extra = {"threshold", "passes", "target_gaps", "visual_gaps",
        "tolerance_gaps"}``.

    Raises:
        EvaluationError: the sequence has no ground truth.
    """
    from vsvio.data.preprocess import resize_uint8
    from vsvio.geometry import relative_poses
    from vsvio.inference import StreamingVIO

    oracle = parse_selection(selection)
    if not isinstance(oracle, Oracle):
        raise EvaluationError(f"selection {selection!r} is not an oracle")
    if sequence.poses is None:
        raise EvaluationError(f"{selection} needs ground-truth poses; sequence "
                              f"{sequence.name} has none")  # fmt: skip
    frames, windows = [], []
    for frame in sequence.frames():  # decoded once (degraded, if so), pushed every pass
        frames.append(resize_uint8(frame.image, tuple(model.config.image_size)))
        windows.append(frame.imu)
    gt_rel = relative_poses(sequence.poses)
    tick = on_frame or (lambda: None)

    def run_pass(threshold: float) -> OraclePass:
        engine = OracleEngine(model, gt_rel, threshold, device=device)
        vio = StreamingVIO(model, selection=oracle, device=device, engine=engine)
        vio.reset(initial_pose=sequence.poses[0])
        n = len(frames)
        rel, poses = np.zeros((n - 1, 6)), np.zeros((n, 4, 4))
        poses[0] = sequence.poses[0]
        decisions = np.zeros(n - 1, dtype=np.int64)
        vio.push_resized(frames[0], None)
        tick()
        start = time.perf_counter()
        for k in range(1, n):
            result = vio.push_resized(frames[k], windows[k])
            rel[k - 1], poses[k], decisions[k - 1] = (
                result.rel_pose,
                result.pose,
                result.used_visual,
            )
            tick()
        ms = 1000.0 * (time.perf_counter() - start) / max(1, n - 1)
        run = SequenceRun(
            sequence=sequence.name, selection=oracle.spec, seed=int(seed), rel_poses=rel,
            poses=poses, decisions=decisions, probs=np.full(n - 1, np.nan), ms_per_frame=ms,
            timestamps=np.asarray(sequence.timestamps, dtype=np.float64),
            metrics=trajectory_metrics(sequence.poses, poses),
        )  # fmt: skip
        return OraclePass(run, engine.gains.copy())

    best, threshold, passes = fit_threshold(run_pass, len(frames) - 1, oracle.usage)
    for _ in range((MAX_PASSES - passes) * len(frames)):
        tick()
    target = target_gaps(oracle.usage, len(frames) - 1)
    if abs(best.visual_gaps - target) > TOLERANCE_GAPS:
        logger.warning("%s on %s: %d visual gaps after %d passes, target %d", oracle.spec,
                       sequence.name, best.visual_gaps, passes, target)  # fmt: skip
    best.run.extra = {
        "threshold": threshold,
        "passes": passes,
        "target_gaps": target,
        "visual_gaps": best.visual_gaps,
        "tolerance_gaps": TOLERANCE_GAPS,
    }
    return best.run


def run_selection(
    model,
    sequence,
    selection: str,
    seed: int = 0,
    device: str = "cpu",
    on_frame: Callable[[], None] | None = None,
    engine=None,
) -> SequenceRun:
    """One evaluation run of any selection: the oracle's fitted passes for ``oracle:U``
    (its seed does not matter; always on the reference step), :func:`run_sequence` on
    ``engine`` (an :class:`~vsvio.engine.choice.EngineChoice`, ``None``: the reference)
    for every other."""
    if parse_selection(selection).privileged:
        return run_oracle(model, sequence, selection, seed, device, on_frame)
    return run_sequence(model, sequence, selection, seed, device, on_frame=on_frame,
                        engine=engine or "reference")  # fmt: skip
