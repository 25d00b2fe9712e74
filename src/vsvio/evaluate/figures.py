"""What an evaluation report shows: which figures, of which runs, with which quantities.

:func:`make_plots` turns the runs of :func:`vsvio.evaluate.evaluate_methods` into the paper's
figures and returns their paths for ``report.md``. How a figure is drawn is
:mod:`vsvio.report.draw`'s business (the only module that imports matplotlib); this module only
picks the data: the quantities along a drive (speed, angular velocity per frame gap), the
segments worth a close-up, and the methods whose decisions vary.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from vsvio.conventions import IMU_PER_FRAME
from vsvio.evaluate.methods import method_label, method_slug
from vsvio.evaluate.stream import SequenceRun

SEGMENT_LENGTH = 100  # frame gaps per panel of the decision plot


def gap_angular_velocity(imu: np.ndarray) -> np.ndarray:
    """Mean gyro norm (rad/s) of each frame gap's 11 IMU samples (both ends included):
    ``(10(N-1)+1, 6)`` → ``(N-1,)``."""
    omega = np.linalg.norm(np.asarray(imu, dtype=np.float64)[:, 3:6], axis=1)
    windows = np.lib.stride_tricks.sliding_window_view(omega, IMU_PER_FRAME + 1)
    return windows[::IMU_PER_FRAME].mean(axis=1)


def gap_speed(poses: np.ndarray, timestamps: np.ndarray) -> np.ndarray:
    """Speed (m/s) over each frame gap from ``(N, 4, 4)`` poses and ``(N,)`` seconds."""
    steps = np.linalg.norm(np.diff(np.asarray(poses)[:, :3, 3], axis=0), axis=1)
    dt = np.diff(np.asarray(timestamps, dtype=np.float64))
    return steps / np.where(dt > 0, dt, np.nan)


def choose_segments(
    angular_velocity: np.ndarray, length: int = SEGMENT_LENGTH
) -> list[tuple[tuple[int, int], str]]:
    """The sharpest-turning and the straightest window of ``length`` gaps (Fig. 5 panels).

    Returns ``[((start, stop), caption), …]``; the whole sequence when it is shorter than
    two windows.
    """
    w = np.nan_to_num(np.asarray(angular_velocity, dtype=np.float64))
    if len(w) < 2 * length:
        return [((0, len(w)), "whole sequence")]
    means = np.convolve(w, np.ones(length) / length, mode="valid")
    turn = int(np.argmax(means))
    far = np.abs(np.arange(len(means)) - turn) >= length  # no overlap with the turn window
    straight = int(np.argmin(np.where(far, means, np.inf)))
    segments = [
        ((turn, turn + length), "sharpest turn"),
        ((straight, straight + length), "straightest"),
    ]
    return sorted(segments)


def make_plots(
    results: Mapping, dataset, runs: Mapping[str, Mapping[str, SequenceRun]], out_dir: Path
) -> dict:
    """Draw every figure into ``out_dir/plots``; return kind → paths relative to ``out_dir``.

    Per sequence: the trajectories of all methods and the speed heatmap. Per method whose
    decisions vary (``learned``, ``random``, ``oracle``; not the matched baselines): the
    usage heatmap and the decision plot per sequence, and one usage-by-motion figure pooled
    over sequences.
    Per method that runs the policy: its anatomy (p by frames since the last visual frame).
    """
    import vsvio.report.draw as draw
    import vsvio.report.draw_drive as draw_drive
    from vsvio.model.selection import Oracle, Random, parse_selection

    plot_dir = out_dir / "plots"
    plane = ("x", "y") if results.get("dataset") == "euroc" else ("x", "z")
    out: dict = {"trajectory": {}, "speed": {}, "usage_heatmap": {}, "decisions": {}}

    def varies(method: dict) -> bool:
        """The policy (learned, learned:fire, learned:THRESH), random and the oracle vary;
        Table 3's matched baselines only add clutter here."""
        if method.get("matched_to") is not None:
            return False
        selection = parse_selection(method["selection"])
        return selection.uses_policy or isinstance(selection, (Random, Oracle))

    varying = [n for n, m in results["methods"].items() if varies(m)]
    motion: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {n: [] for n in varying}

    def rel(path: Path) -> str:
        return path.relative_to(out_dir).as_posix()

    for seq in results["sequences"]:
        sequence = dataset.sequences[seq]
        gt = sequence.poses
        estimates = {name: by_seq[seq].poses for name, by_seq in runs.items()}
        reference = gt if gt is not None else next(iter(estimates.values()))
        out["trajectory"][seq] = rel(
            draw.plot_trajectories(
                plot_dir / f"trajectory_{seq}.png", estimates, gt, plane, f"sequence {seq}"
            )
        )
        speed = gap_speed(reference, sequence.timestamps)
        source = "ground truth" if gt is not None else "first method's estimate"
        out["speed"][seq] = rel(
            draw.plot_speed_heatmap(
                plot_dir / f"speed_{seq}.png",
                reference,
                speed,
                plane,
                f"sequence {seq}: speed ({source})",
            )
        )
        omega = gap_angular_velocity(sequence.imu)
        segments = choose_segments(omega)
        for name in varying:
            run = runs[name][seq]
            slug = method_slug(name)
            out["usage_heatmap"].setdefault(name, {})[seq] = rel(
                draw.plot_usage_heatmap(
                    plot_dir / f"usage_{slug}_{seq}.png",
                    reference,
                    run.decisions,
                    plane=plane,
                    title=f"{name} on {seq}: usage {run.usage:.1f} %",
                )
            )
            out["decisions"].setdefault(name, {})[seq] = rel(
                draw_drive.plot_decisions(
                    plot_dir / f"decisions_{slug}_{seq}.png",
                    run.decisions,
                    run.probs,
                    [s for s, _ in segments],
                    [c for _, c in segments],
                    title=f"{method_label(name, run.selection)} on sequence {seq}",
                )
            )
            motion[name].append((run.decisions, omega, speed))
    if varying:
        pooled = {
            n: tuple(np.concatenate(parts) for parts in zip(*motion[n], strict=True))
            for n in varying
        }
        out["usage_by_motion"] = rel(
            draw.plot_usage_by_motion(
                plot_dir / "usage_by_motion.png",
                pooled,
                title="visual usage by motion, pooled over " + ", ".join(results["sequences"]),
            )
        )
    profiles = {n: m["anatomy"]["since_last_visual"] for n, m in results["methods"].items()
                if m.get("anatomy")}  # fmt: skip
    if profiles:
        from vsvio.report.draw_anatomy import plot_since_visual

        out["anatomy"] = rel(
            plot_since_visual(
                plot_dir / "anatomy_since_visual.png",
                profiles,
                title="policy anatomy: p by frames since the last visual frame, pooled over "
                + ", ".join(results["sequences"]),
            )
        )
    return {k: v for k, v in out.items() if v}
