"""Timestamped sensor streams → the frame-grid arrays of a :class:`~vsvio.data.Sequence`.

Every source that is not already in the KITTI layout (EuRoC and TUM-VI folders, ROS bags)
arrives as three streams on one clock: camera frame times, an IMU at its own rate, and
optionally ground-truth poses at theirs. :func:`align` is the one place where they become
what vsvio's models read:

* the frames kept are those inside the IMU's (and the ground truth's) time span;
* the IMU is resampled linearly onto the frame grid, 10 intervals per frame gap, sample 10k
  on frame k (:func:`~vsvio.data.frame_grid.frame_grid`), so gap k → k+1 owns ``imu[10k : 10k+11]``;
* the ground truth is interpolated to the frame times (linear position, slerp rotation).

It also reports what a user needs to trust the result (dropped camera frames, IMU gaps) and
refuses what cannot be aligned: no overlap, an IMU gap too long to bridge, and, when poses
are required, ground truth with holes.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field

import numpy as np

from vsvio.data.frame_grid import frame_grid
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

NS = 1e-9  # seconds per nanosecond
IMU_GAP_FACTOR = 3.0  # an IMU step longer than 3 nominal periods is a gap (reported)
FRAME_GAP_FACTOR = 1.5  # a camera step longer than 1.5 periods means frames are missing
MAX_IMU_GAP_S = 0.5  # a longer IMU gap cannot be bridged by a straight line: refused
MAX_GT_GAP_S = 0.5  # ground truth with a longer hole is not interpolated across it


@dataclass
class GroundTruth:
    """Poses of one rigid frame (the "GT frame") in a world frame.

    Attributes:
        ns: ``(G,)`` int64 nanoseconds, increasing.
        positions: ``(G, 3)`` metres.
        quat_xyzw: ``(G, 4)`` unit quaternions, scipy/ROS order ``x y z w``.
    """

    ns: np.ndarray
    positions: np.ndarray
    quat_xyzw: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        self.ns = np.asarray(self.ns, dtype=np.int64).reshape(-1)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        quat = np.asarray(self.quat_xyzw, dtype=np.float64)
        if self.positions.shape != (len(self.ns), 3) or quat.shape != (len(self.ns), 4):
            raise DataError(
                f"{self.source}: ground truth needs (G, 3) positions, (G, 4) quaternions"
            )
        if len(self.ns) < 2:
            raise DataError(
                f"{self.source}: needs at least 2 ground-truth poses, has {len(self.ns)}"
            )
        if (np.diff(self.ns) <= 0).any():
            raise DataError(f"{self.source}: ground-truth timestamps do not increase")
        if not np.isfinite(self.positions).all():
            raise DataError(f"{self.source}: non-finite ground-truth position")
        norms = np.linalg.norm(quat, axis=1)
        bad = np.flatnonzero(~(np.abs(norms - 1.0) < 0.1))  # also catches NaN
        if bad.size:
            raise DataError(
                f"{self.source}: ground-truth quaternion {int(bad[0])} is not a rotation"
            )
        self.quat_xyzw = quat / norms[:, None]


@dataclass
class SensorStreams:
    """Camera, IMU and ground-truth streams on one clock, before alignment.

    Attributes:
        frame_ns: ``(N,)`` int64 camera frame times, increasing.
        imu_ns: ``(M,)`` int64 IMU sample times, increasing.
        imu: ``(M, 6)`` float64 ``ax ay az`` (m/s²) then ``wx wy wz`` (rad/s), IMU axes.
        gt: optional ground truth.
        source: names the recording in messages (a folder or a bag).
    """

    frame_ns: np.ndarray
    imu_ns: np.ndarray
    imu: np.ndarray
    gt: GroundTruth | None = None
    source: str = ""

    def __post_init__(self) -> None:
        self.frame_ns = np.asarray(self.frame_ns, dtype=np.int64).reshape(-1)
        self.imu_ns = np.asarray(self.imu_ns, dtype=np.int64).reshape(-1)
        self.imu = np.asarray(self.imu, dtype=np.float64)
        if self.imu.shape != (len(self.imu_ns), 6):
            raise DataError(
                f"{self.source}: IMU values {self.imu.shape} for {len(self.imu_ns)} stamps"
            )
        bad = np.flatnonzero(~np.isfinite(self.imu).all(axis=1))
        if bad.size:
            raise DataError(f"{self.source}: non-finite IMU value in sample {int(bad[0])}")
        for what, ns in (("camera", self.frame_ns), ("IMU", self.imu_ns)):
            if (np.diff(ns) <= 0).any():
                raise DataError(f"{self.source}: {what} timestamps do not increase")

    def select_frames(self, index: np.ndarray) -> SensorStreams:
        """The same streams with only the camera frames ``index``."""
        return SensorStreams(self.frame_ns[index], self.imu_ns, self.imu, self.gt, self.source)


@dataclass
class Gap:
    """A hole in a stream.

    Attributes:
        start_s: time of the last sample before it, seconds after the first used frame.
        duration_s: time between the samples around it.
        missing: samples (or frames) the nominal rate would have had in between.
    """

    start_s: float
    duration_s: float
    missing: int


@dataclass
class AlignReport:
    """What :func:`align` found and did."""

    frames_in: int
    first: int
    last: int
    frame_period_s: float
    imu_period_s: float
    dropped_frames: list[Gap] = field(default_factory=list)
    imu_gaps: list[Gap] = field(default_factory=list)
    gt_dropped: str | None = None  # why ground truth was left out, when it was

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Aligned:
    """Frame-grid arrays of one recording.

    Attributes:
        index: ``(N,)`` positions of the used frames in the input ``frame_ns``.
        frame_ns: ``(N,)`` int64.
        imu: ``(10(N-1)+1, 6)`` float64, IMU axes.
        gt_poses: ``(N, 4, 4)`` poses of the GT frame at the frame times, or ``None``.
        report: the :class:`AlignReport`.
    """

    index: np.ndarray
    frame_ns: np.ndarray
    imu: np.ndarray
    gt_poses: np.ndarray | None
    report: AlignReport


def interpolate_poses(gt: GroundTruth, at_ns: np.ndarray, ref_ns: int) -> np.ndarray:
    """GT poses ``(K, 4, 4)`` at ``at_ns`` (inside the GT span): linear position, slerp rotation."""
    from scipy.spatial.transform import Rotation, Slerp

    from vsvio.geometry import make_pose

    t_gt = (gt.ns - ref_ns) * NS
    t_at = (np.asarray(at_ns) - ref_ns) * NS
    rots = Slerp(t_gt, Rotation.from_quat(gt.quat_xyzw))(t_at).as_matrix()
    pos = np.column_stack([np.interp(t_at, t_gt, gt.positions[:, i]) for i in range(3)])
    return make_pose(rots, pos)


def _gaps(ns: np.ndarray, factor: float, ref_ns: int) -> tuple[list[Gap], float]:
    steps = np.diff(ns)
    nominal = float(np.median(steps))
    gaps = [
        Gap(
            start_s=float((ns[i] - ref_ns) * NS),
            duration_s=float(steps[i] * NS),
            missing=max(int(round(steps[i] / nominal)) - 1, 1),
        )
        for i in np.flatnonzero(steps > factor * nominal)
    ]
    return gaps, nominal * NS


def _span(ns: np.ndarray) -> str:
    return f"{ns[0] * NS:.3f}…{ns[-1] * NS:.3f} s"


def _gt_problem(gt: GroundTruth, frame_ns: np.ndarray, imu_ns: np.ndarray) -> str | None:
    """Why ``gt`` cannot give the frames their poses, or ``None`` when it can."""
    lo, hi = max(imu_ns[0], gt.ns[0]), min(imu_ns[-1], gt.ns[-1])
    inside = frame_ns[(frame_ns >= lo) & (frame_ns <= hi)]
    if inside.size < 2:
        return f"ground truth ({_span(gt.ns)}) does not overlap the camera frames"
    lo_g = max(int(np.searchsorted(gt.ns, inside[0], side="right")) - 1, 0)
    hi_g = min(int(np.searchsorted(gt.ns, inside[-1], side="left")) + 1, len(gt.ns))
    steps = np.diff(gt.ns[lo_g:hi_g])
    holes = np.flatnonzero(steps * NS > MAX_GT_GAP_S)
    if holes.size:
        k = lo_g + int(holes[0])
        return (
            f"ground truth stops for {steps[holes[0]] * NS:.3f} s at "
            f"{(gt.ns[k] - inside[0]) * NS:.3f} s after the first frame (more than "
            f"{MAX_GT_GAP_S} s is not interpolated); use a span without it (--start/--duration)"
        )
    return None


def align(streams: SensorStreams, require_poses: bool = False) -> Aligned:
    """Put the IMU and the ground truth onto the camera frames.

    Args:
        streams: the recording.
        require_poses: missing or broken ground truth is an error (otherwise it is left out
            with a warning, and the frames are not cropped to it).

    Raises:
        DataError: fewer than 2 frames inside the IMU/GT span, an IMU gap over
            :data:`MAX_IMU_GAP_S` inside it, or (with ``require_poses``) ground truth that
            is missing or has a hole over :data:`MAX_GT_GAP_S`.
    """
    where = streams.source
    frame_ns, imu_ns = streams.frame_ns, streams.imu_ns
    if len(imu_ns) < 2:
        raise DataError(f"{where}: needs at least 2 IMU samples, has {len(imu_ns)}")
    gt, gt_dropped = streams.gt, None
    if gt is None and require_poses:
        raise DataError(f"{where}: no ground truth")
    if gt is not None:
        gt_dropped = _gt_problem(gt, frame_ns, imu_ns)
        if gt_dropped is not None:
            if require_poses:
                raise DataError(f"{where}: {gt_dropped}")
            logger.warning("%s: %s; the sequence has no poses", where, gt_dropped)
            gt = None
    lo, hi = imu_ns[0], imu_ns[-1]
    if gt is not None:
        lo, hi = max(lo, gt.ns[0]), min(hi, gt.ns[-1])
    inside = np.flatnonzero((frame_ns >= lo) & (frame_ns <= hi))
    if inside.size < 2:
        spans = f"camera {_span(frame_ns)}, IMU {_span(imu_ns)}"
        if gt is not None:
            spans += f", ground truth {_span(gt.ns)}"
        raise DataError(f"{where}: fewer than 2 camera frames lie inside the IMU/GT span ({spans})")
    first, last = int(inside[0]), int(inside[-1])
    if first > 0 or last < len(frame_ns) - 1:
        logger.info(
            "%s: using frames %d…%d of %d (inside the IMU/GT time span)",
            where,
            first,
            last,
            len(frame_ns),
        )
    used = frame_ns[first : last + 1]
    ref = int(used[0])

    # Only the part of the IMU stream that the frames use matters for gaps.
    lo_i = max(int(np.searchsorted(imu_ns, used[0], side="right")) - 1, 0)
    hi_i = min(int(np.searchsorted(imu_ns, used[-1], side="left")) + 1, len(imu_ns))
    imu_gaps, imu_period = _gaps(imu_ns[lo_i:hi_i], IMU_GAP_FACTOR, ref)
    too_long = [g for g in imu_gaps if g.duration_s > MAX_IMU_GAP_S]
    if too_long:
        g = too_long[0]
        raise DataError(
            f"{where}: the IMU stops for {g.duration_s:.3f} s at {g.start_s:.3f} s after the "
            f"first frame (more than {MAX_IMU_GAP_S} s cannot be bridged); import a span "
            "without it (--start/--duration)"
        )
    if imu_gaps:
        worst = max(imu_gaps, key=lambda g: g.duration_s)
        logger.warning(
            "%s: %d IMU gap(s) bridged linearly, longest %.3f s at t=%.3f s",
            where,
            len(imu_gaps),
            worst.duration_s,
            worst.start_s,
        )
    grid = (frame_grid(used) - ref) * NS
    t_imu = (imu_ns - ref) * NS
    imu = np.column_stack([np.interp(grid, t_imu, streams.imu[:, i]) for i in range(6)])

    gt_poses = None if gt is None else interpolate_poses(gt, used, ref)

    dropped, frame_period = _gaps(used, FRAME_GAP_FACTOR, ref)
    if dropped:
        logger.warning(
            "%s: %d camera frame(s) missing in %d gap(s)",
            where,
            sum(g.missing for g in dropped),
            len(dropped),
        )
    report = AlignReport(
        frames_in=len(frame_ns),
        first=first,
        last=last,
        frame_period_s=frame_period,
        imu_period_s=imu_period,
        dropped_frames=dropped,
        imu_gaps=imu_gaps,
        gt_dropped=gt_dropped,
    )
    return Aligned(np.arange(first, last + 1), used, imu, gt_poses, report)


def select_frames(
    frame_ns: np.ndarray,
    start_s: float | None = None,
    duration_s: float | None = None,
    rate_hz: float | None = None,
) -> np.ndarray:
    """Which camera frames an import keeps: a time window, then an optional lower rate.

    Args:
        frame_ns: ``(N,)`` int64 frame times.
        start_s: skip the frames earlier than this many seconds after the first one.
        duration_s: keep this many seconds from there.
        rate_hz: subsample to this rate: for each time ``t0 + j/rate`` the nearest frame,
            when one lies within half a source period (so 20 Hz → 10 Hz keeps every other
            frame, and a dropped frame stays a gap instead of shifting the grid).

    Returns:
        ``(K,)`` indices into ``frame_ns``, increasing.

    Raises:
        DataError: a negative window, a window with fewer than 2 frames, or a rate above the
            camera's.
    """
    frame_ns = np.asarray(frame_ns, dtype=np.int64)
    t = (frame_ns - frame_ns[0]) * NS
    start = 0.0 if start_s is None else float(start_s)
    if start < 0 or (duration_s is not None and duration_s <= 0):
        raise DataError(f"--start {start_s} / --duration {duration_s}: must be ≥ 0 and > 0")
    stop = np.inf if duration_s is None else start + float(duration_s)
    index = np.flatnonzero((t >= start - 1e-9) & (t <= stop + 1e-9))
    if index.size < 2:
        raise DataError(
            f"the window {start:g}…{stop:g} s holds {index.size} frame(s) of a "
            f"{t[-1]:.3f} s recording; need at least 2"
        )
    if rate_hz is None:
        return index
    period = float(np.median(np.diff(t[index])))
    if rate_hz <= 0 or 1.0 / rate_hz < 0.99 * period:
        raise DataError(
            f"--frame-rate {rate_hz:g}: must be > 0 and at most the camera's {1.0 / period:.4g} Hz"
        )
    kept = t[index]
    # Targets up to half a source period past the last frame: camera clocks jitter (EuRoC's
    # 20 Hz frames are 50.000128 ms apart), and a last frame a few ns early must still
    # fill the last target. A target with no frame near it is dropped below.
    count = int(np.floor((kept[-1] - kept[0] + period / 2) * rate_hz)) + 1
    targets = kept[0] + np.arange(count) / rate_hz
    nearest = np.clip(np.searchsorted(kept, targets), 1, len(kept) - 1)
    left_closer = (targets - kept[nearest - 1]) <= (kept[nearest] - targets)
    nearest = np.where(left_closer, nearest - 1, nearest)
    ok = np.abs(kept[nearest] - targets) <= period / 2
    chosen = np.unique(index[nearest[ok]])
    if chosen.size < 2:
        raise DataError(f"--frame-rate {rate_hz:g}: keeps fewer than 2 frames")
    return chosen
