"""The policy's anatomy: how its probability of using vision moves along a drive.

Pure maths on one run's per-gap arrays (numpy in, dict out), for the questions behind the
paper's Figures 5 and 6:

- integrate-and-fire: is ``p`` low right after a visual frame and high after skips
  (``p_after_used``, ``p_after_skipped``, their ratio, and ``p`` by frames since the last
  visual frame)?
- does ``p`` move along the drive at all (``p_std``)?
- does it follow the motion (Spearman's rank correlation of ``p`` with the ground-truth
  speed and angular speed of each gap)?

Only gaps with a policy probability count: the forced first gap has none (NaN).
"""

from __future__ import annotations

import numpy as np

from vsvio.conventions import FRAME_PERIOD_S
from vsvio.errors import MetricError
from vsvio.geometry import relative_se3, rotation_angle

#: Frames since the last visual frame, binned: 1 … 9 and everything from 10 on.
SINCE_MAX = 10
SINCE_BINS: tuple[str, ...] = (*(str(k) for k in range(1, SINCE_MAX)), f"{SINCE_MAX}+")

#: The scalar figures of one run, in the order the report shows them.
KEYS: tuple[str, ...] = (
    "p_mean",
    "p_after_used",
    "p_after_skipped",
    "p_ratio",
    "p_std",
    "spearman_speed",
    "spearman_angular_speed",
)


def frames_since_visual(decisions: np.ndarray) -> np.ndarray:
    """For each gap ``t``, how many gaps back the last visual one lies: ``t - s`` with ``s``
    the last gap before ``t`` whose encoder ran (1 right after a visual gap).

    Args:
        decisions: ``(T,)`` 0/1 per frame gap.

    Returns:
        ``(T,)`` int; 0 where no earlier gap used vision (gap 0 always).
    """
    d = np.asarray(decisions).reshape(-1) > 0.5
    t = np.arange(d.size)
    last = np.maximum.accumulate(np.where(d, t, -1))  # last visual gap at or before t
    before = np.concatenate([[-1], last[:-1]])  # … strictly before t
    return np.where(before >= 0, t - before, 0)


def gap_motion(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Speed (m/s) and angular speed (rad/s) of each frame gap from ground-truth poses.

    Args:
        poses: ``(N, 4, 4)`` camera→world poses, one frame every :data:`FRAME_PERIOD_S`.

    Returns:
        ``speed (N-1,)`` = |relative translation| / period and ``angular_speed (N-1,)`` =
        relative rotation angle / period.
    """
    poses = np.asarray(poses, dtype=np.float64)
    rel = relative_se3(poses[:-1], poses[1:])
    speed = np.linalg.norm(rel[:, :3, 3], axis=1) / FRAME_PERIOD_S
    return speed, rotation_angle(rel[:, :3, :3]) / FRAME_PERIOD_S


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two ``(T,)`` series; NaN when either is constant or
    there are fewer than 3 pairs (a correlation is then undefined, not 0)."""
    from scipy.stats import spearmanr

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else float("nan")


def policy_anatomy(
    decisions: np.ndarray, probs: np.ndarray, poses: np.ndarray | None = None
) -> dict:
    """The anatomy of one run.

    Args:
        decisions: ``(T,)`` 0/1 per frame gap (gap 0 is the forced visual one).
        probs: ``(T,)`` the policy's probability of using vision, NaN where it has none.
        poses: ``(T+1, 4, 4)`` ground truth, for the correlations with the motion; ``None``
            leaves them NaN.

    Returns:
        ``{KEY: float (NaN where undefined)}`` for every key of :data:`KEYS`, and
        ``"since_last_visual": {"mean": [10 floats], "n": [10 ints]}`` (mean ``p`` and gap
        count per bin of :data:`SINCE_BINS`).

    Raises:
        MetricError: arrays of different lengths, or poses that do not match them.
    """
    d = np.asarray(decisions, dtype=np.float64).reshape(-1)
    p = np.asarray(probs, dtype=np.float64).reshape(-1)
    if d.shape != p.shape:
        raise MetricError(f"{d.size} decisions but {p.size} probabilities")
    if poses is not None and len(poses) != d.size + 1:
        raise MetricError(f"{d.size} frame gaps need {d.size + 1} poses, got {len(poses)}")
    has_p = np.isfinite(p)
    previous = np.concatenate([[np.nan], d[:-1]])  # the decision of the gap before
    after_used = _mean(p[has_p & (previous == 1)])
    after_skipped = _mean(p[has_p & (previous == 0)])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = after_used / after_skipped if after_skipped > 0 else float("nan")
    out = {
        "p_mean": _mean(p[has_p]),
        "p_after_used": after_used,
        "p_after_skipped": after_skipped,
        "p_ratio": float(ratio),
        "p_std": float(p[has_p].std()) if has_p.any() else float("nan"),
        "spearman_speed": float("nan"),
        "spearman_angular_speed": float("nan"),
    }
    if poses is not None:
        speed, angular = gap_motion(poses)
        out["spearman_speed"] = spearman(p[has_p], speed[has_p])
        out["spearman_angular_speed"] = spearman(p[has_p], angular[has_p])
    since = np.minimum(frames_since_visual(d), SINCE_MAX)
    index = since[has_p & (since > 0)] - 1
    values = p[has_p & (since > 0)]
    n = np.bincount(index, minlength=SINCE_MAX)
    total = np.bincount(index, weights=values, minlength=SINCE_MAX)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
    out["since_last_visual"] = {"mean": mean.tolist(), "n": n.astype(int).tolist()}
    return out


def pool_since(profiles: list[dict]) -> dict:
    """Pool runs' ``since_last_visual`` profiles: the mean ``p`` per bin over all their gaps.

    Args:
        profiles: ``[{"mean": [10], "n": [10]}, …]`` as :func:`policy_anatomy` gives them
            (``None`` stands for NaN, as in a JSON round trip).

    Returns:
        ``{"bins": SINCE_BINS, "mean": [10 floats, NaN for an empty bin], "n": [10 ints]}``.
    """
    n = np.zeros(SINCE_MAX)
    total = np.zeros(SINCE_MAX)
    for profile in profiles:
        counts = np.asarray(profile["n"], dtype=np.float64)
        means = np.array([np.nan if v is None else v for v in profile["mean"]], dtype=float)
        n += counts
        total += np.where(counts > 0, np.nan_to_num(means) * counts, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
    return {"bins": list(SINCE_BINS), "mean": mean.tolist(), "n": n.astype(int).tolist()}
