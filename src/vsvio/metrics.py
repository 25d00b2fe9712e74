"""Odometry metrics: the KITTI devkit's t_rel / r_rel, relative-pose RMSE, ATE and usage.

Pure maths on ``(N, 4, 4)`` numpy poses; no I/O. The KITTI metric follows
``evaluate_odometry.cpp`` exactly (see ``../shared/data/README.md``): distances from the
ground truth only, first frames every 10, segment lengths 100…800 m, no alignment, and a
plain mean over all segments, pooled across sequences.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from vsvio.conventions import FRAME_PERIOD_S
from vsvio.errors import MetricError
from vsvio.geometry import path_length, relative_poses, rotation_angle

logger = logging.getLogger(__name__)

KITTI_LENGTHS: tuple[int, ...] = (100, 200, 300, 400, 500, 600, 700, 800)
KITTI_STEP = 10  # first frames 0, 10, 20, … as in the devkit


@dataclass(frozen=True)
class SegmentErrors:
    """The devkit's per-segment errors, in the devkit's order (first frame, then length).

    Attributes are ``(S,)`` arrays: ``first_frame``; ``r_err`` in rad/m; ``t_err`` in m/m;
    ``length`` in m; ``speed`` in m/s.
    """

    first_frame: np.ndarray
    r_err: np.ndarray
    t_err: np.ndarray
    length: np.ndarray
    speed: np.ndarray

    def __len__(self) -> int:
        return len(self.first_frame)

    @staticmethod
    def concat(parts: Iterable[SegmentErrors]) -> SegmentErrors:
        parts = list(parts)
        if not parts:
            empty = np.zeros(0)
            return SegmentErrors(empty.astype(int), empty, empty, empty, empty)
        return SegmentErrors(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in SegmentErrors._fields())
        )

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("first_frame", "r_err", "t_err", "length", "speed")


@dataclass(frozen=True)
class KittiScore:
    """t_rel in %, r_rel in deg/100m, the segment count, and the same per segment length."""

    t_rel: float
    r_rel: float
    segments: int
    per_length: dict[int, dict[str, float]] = field(default_factory=dict)


def _check_pair(gt: np.ndarray, est: np.ndarray) -> None:
    if gt.shape != est.shape or gt.ndim != 3 or gt.shape[1:] != (4, 4):
        raise MetricError(
            f"ground truth has {len(gt)} poses but the estimate has {len(est)}; "
            "they must have one pose per frame each"
        )


def kitti_segment_errors(
    gt: np.ndarray,
    est: np.ndarray,
    lengths: Sequence[float] = KITTI_LENGTHS,
    step: int = KITTI_STEP,
) -> SegmentErrors:
    """Per-segment errors exactly as the KITTI devkit's ``calcSequenceErrors``.

    Args:
        gt: ``(N, 4, 4)`` ground-truth poses.
        est: ``(N, 4, 4)`` estimated poses, one per ground-truth frame.
    """
    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    _check_pair(gt, est)
    dist = path_length(gt)
    firsts = np.arange(0, len(gt), step)
    # Devkit order: outer loop over first frames, inner loop over lengths.
    first_grid, len_grid = np.meshgrid(firsts, np.asarray(lengths, dtype=np.float64), indexing="ij")
    first_grid, len_grid = first_grid.ravel(), len_grid.ravel()
    # `last` is the first frame whose distance exceeds dist[first] + len (strictly).
    last = np.searchsorted(dist, dist[first_grid] + len_grid, side="right")
    keep = last < len(gt)
    first_grid, len_grid, last = first_grid[keep], len_grid[keep], last[keep]
    # The devkit uses general matrix inverses; so do we, to match it to the last digit.
    delta_gt = np.linalg.inv(gt[first_grid]) @ gt[last]
    delta_est = np.linalg.inv(est[first_grid]) @ est[last]
    error = np.linalg.inv(delta_est) @ delta_gt
    r_err = rotation_angle(error[:, :3, :3])
    t_err = np.linalg.norm(error[:, :3, 3], axis=1)
    speed = len_grid / (FRAME_PERIOD_S * (last - first_grid + 1))
    return SegmentErrors(first_grid, r_err / len_grid, t_err / len_grid, len_grid, speed)


def kitti_score(segments: SegmentErrors | Iterable[SegmentErrors]) -> KittiScore:
    """Pool segment errors (of one or several sequences) into t_rel (%) and r_rel (deg/100m).

    Returns NaN scores when no segment fits (a trajectory shorter than 100 m).
    """
    if not isinstance(segments, SegmentErrors):
        segments = SegmentErrors.concat(segments)
    per_length: dict[int, dict[str, float]] = {}
    for length in np.unique(segments.length):
        mask = segments.length == length
        per_length[int(length)] = _score_dict(segments.t_err[mask], segments.r_err[mask])
    overall = _score_dict(segments.t_err, segments.r_err)
    return KittiScore(overall["t_rel"], overall["r_rel"], int(overall["segments"]), per_length)


def _score_dict(t_err: np.ndarray, r_err: np.ndarray) -> dict[str, float]:
    if len(t_err) == 0:
        return {"t_rel": math.nan, "r_rel": math.nan, "segments": 0}
    return {
        "t_rel": float(100.0 * np.mean(t_err)),
        "r_rel": float(np.degrees(np.mean(r_err)) * 100.0),
        "segments": int(len(t_err)),
    }


def relative_pose_rmse(gt: np.ndarray, est: np.ndarray) -> tuple[float, float]:
    """RMSE of the relative pose vectors, as in the paper's Table 1.

    Returns:
        ``(t_rmse, r_rmse)``: translation in m (norm of the 3-vector error) and rotation in
        degrees (norm of the Euler-angle error).
    """
    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    _check_pair(gt, est)
    if len(gt) < 2:
        raise MetricError("relative-pose RMSE needs at least two poses")
    return relative_vector_rmse(relative_poses(gt), relative_poses(est))


def relative_vector_rmse(rel_gt: np.ndarray, rel_est: np.ndarray) -> tuple[float, float]:
    """``(t_rmse m, r_rmse deg)`` of ``(N, 6)`` relative vectors ``[rx, ry, rz, tx, ty, tz]``."""
    diff = np.asarray(rel_est, dtype=np.float64) - np.asarray(rel_gt, dtype=np.float64)
    t_rmse = float(np.sqrt(np.mean(np.sum(diff[:, 3:] ** 2, axis=1))))
    r_rmse = float(np.degrees(np.sqrt(np.mean(np.sum(diff[:, :3] ** 2, axis=1)))))
    return t_rmse, r_rmse


def ate_rmse(gt: np.ndarray, est: np.ndarray, alignment: str = "se3") -> float:
    """Absolute trajectory error (RMSE of positions, m) through evo.

    Args:
        alignment: ``"se3"`` (Umeyama rigid), ``"sim3"`` (with scale), ``"origin"`` (the
            first poses made to coincide) or ``"none"``.

    Returns:
        The RMSE in metres; NaN when an ``se3``/``sim3`` alignment is undetermined
        (collinear or too few positions), since no other alignment may stand in under
        that name.
    """
    from evo.core import metrics as evo_metrics
    from evo.core.geometry import GeometryException
    from evo.core.trajectory import PosePath3D

    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    _check_pair(gt, est)
    if alignment not in ("se3", "sim3", "origin", "none"):
        raise MetricError(f"unknown ATE alignment {alignment!r}: use se3, sim3, origin or none")
    ref = PosePath3D(poses_se3=list(gt))
    traj = PosePath3D(poses_se3=list(est))
    if alignment == "origin":
        traj.align_origin(ref)
    elif alignment != "none":
        try:
            traj.align(ref, correct_scale=alignment == "sim3")
        except GeometryException:
            # Collinear or too few positions: the rotation about the line is undetermined.
            logger.warning("ATE (%s): the alignment is degenerate; reported as null", alignment)
            return float("nan")
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, traj))
    return float(ape.get_statistic(evo_metrics.StatisticsType.rmse))


def scale_factors(gt: np.ndarray, est: np.ndarray) -> dict[str, float]:
    """How long the estimate is against the ground truth: two scale factors.

    Returns:
        ``{"scale": s, "path_ratio": r}``. ``s`` is the Sim(3) (Umeyama) alignment's scale
        through evo, the factor that best maps the estimated positions onto the true ones:
        below 1 the estimate is too long, above 1 too short (NaN where the alignment is
        undetermined). ``r`` is the estimated path length over the true one (NaN for a
        standing path): below 1 the estimate is too short. For a drive without drift
        ``s ≈ 1 / r``.
    """
    from evo.core.geometry import GeometryException
    from evo.core.trajectory import PosePath3D

    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    _check_pair(gt, est)
    true_length = float(path_length(gt)[-1])
    ratio = float(path_length(est)[-1]) / true_length if true_length > 0 else math.nan
    try:
        _, _, scale = PosePath3D(poses_se3=list(est)).align(
            PosePath3D(poses_se3=list(gt)), correct_scale=True
        )
    except GeometryException:
        logger.warning("scale: the Sim(3) alignment is degenerate; reported as null")
        scale = math.nan
    return {"scale": float(scale), "path_ratio": float(ratio)}


def visual_usage(decisions: np.ndarray) -> float:
    """Share of frame gaps whose visual encoder ran, in %."""
    decisions = np.asarray(decisions, dtype=np.float64).reshape(-1)
    if decisions.size == 0:
        raise MetricError("visual usage needs at least one decision")
    return float(100.0 * decisions.mean())


def trajectory_metrics(gt: np.ndarray, est: np.ndarray) -> dict:
    """Every trajectory metric of one sequence as a JSON-ready dict.

    Keys: ``t_rel`` (%), ``r_rel`` (deg/100m), ``segments``, ``t_rmse`` (m), ``r_rmse``
    (deg), ``ate_rmse`` (m, SE(3)-aligned), ``ate_sim3_rmse`` (m, Sim(3)-aligned),
    ``ate_origin_rmse`` (m, first poses aligned), ``scale`` and ``path_ratio``
    (:func:`scale_factors`), ``per_length``. NaN (no segment fits, or
    an undetermined alignment) becomes ``None``.
    """
    score = kitti_score(kitti_segment_errors(gt, est))
    t_rmse, r_rmse = relative_pose_rmse(gt, est)
    out = {
        "t_rel": score.t_rel,
        "r_rel": score.r_rel,
        "segments": score.segments,
        "t_rmse": t_rmse,
        "r_rmse": r_rmse,
        "ate_rmse": ate_rmse(gt, est, "se3"),
        "ate_sim3_rmse": ate_rmse(gt, est, "sim3"),
        "ate_origin_rmse": ate_rmse(gt, est, "origin"),
        **scale_factors(gt, est),
        "per_length": {str(k): v for k, v in score.per_length.items()},
    }
    return json_ready(out)


def json_ready(value):
    """Recursively turn NaN/inf floats into ``None`` and numpy scalars into Python ones."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
