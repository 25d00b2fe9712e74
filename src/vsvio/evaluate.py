"""One evaluation pipeline for every dataset and every visual-selection strategy.

The recipe, for each method × sequence × seed: stream the sequence through
:class:`vsvio.inference.StreamingVIO` (:func:`run_sequence`), write the run's pose and
decision files (:func:`write_run_files`), score it (:func:`run_row`), and finally aggregate,
plot and write the report (:func:`evaluate_methods`). Training validation calls
:func:`run_sequence` too, so validation numbers and ``vsvio evaluate`` numbers are the same
code.

Per run the measured quantities are: t_rel (%), r_rel (deg/100m), t_rmse (m), r_rmse (deg),
ATE (m, SE(3)-aligned), usage (% of frame gaps whose visual encoder ran), GFLOPs per frame
(counted from the decisions with the model's own accounting) and ms per frame (timed around
each ``push``).
"""

from __future__ import annotations

import json
import logging
import os
import re
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsvio.atomic import atomic_write_text
from vsvio.errors import CheckpointError, EvaluationError, ModelError, VSVIOError
from vsvio.metrics import json_ready, trajectory_metrics, visual_usage
from vsvio.model.zoo import resolve_checkpoint

logger = logging.getLogger(__name__)

DEFAULT_SELECTION = "learned"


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
) -> SequenceRun:
    """Stream one sequence through the model, frame by frame, as a deployed system would.

    Args:
        model: a :class:`vsvio.model.VIO` (any preset).
        sequence: a :class:`vsvio.data.sequence.Sequence` with images.
        selection: selection string (``learned``, ``full``, ``random:0.3``, …).
        seed: seed of the strategy's random source.
        device: torch device string.
        progress: show a rich progress bar (for interactive use).
        on_frame: called after every pushed frame (used by :func:`evaluate_methods`).

    Returns:
        The :class:`SequenceRun`; ``metrics`` is filled when the sequence has GT.
    """
    was_training = model.training  # StreamingVIO switches to eval; the trainer wants it back
    try:
        return _stream(model, sequence, selection, seed, device, progress, on_frame)
    finally:
        model.train(was_training)


def _stream(model, sequence, selection, seed, device, progress, on_frame) -> SequenceRun:
    """:func:`run_sequence` without the training-mode bookkeeping."""
    from vsvio.inference import StreamingVIO

    vio = StreamingVIO(model, selection=selection, device=device, seed=seed)
    start = None if sequence.poses is None else sequence.poses[0]
    vio.reset(initial_pose=start)
    n = len(sequence)
    rel = np.zeros((n - 1, 6))
    poses = np.zeros((n, 4, 4))
    poses[0] = np.eye(4) if start is None else start
    decisions = np.zeros(n - 1, dtype=np.int64)
    probs = np.full(n - 1, np.nan)
    elapsed = 0.0
    with _ProgressBar(progress, n, f"{sequence.name} · {selection}") as advance:
        for frame in sequence.frames():
            tick = time.perf_counter()
            result = vio.push(frame.image, frame.imu)
            elapsed += time.perf_counter() - tick if frame.index > 0 else 0.0
            if frame.index > 0:
                gap = frame.index - 1
                rel[gap] = result.rel_pose
                poses[frame.index] = result.pose
                decisions[gap] = int(bool(result.used_visual))
                if result.p_visual is not None:
                    probs[gap] = float(result.p_visual)
            advance()
            if on_frame is not None:
                on_frame()
    metrics = None if sequence.poses is None else trajectory_metrics(sequence.poses, poses)
    return SequenceRun(
        sequence=sequence.name,
        selection=selection,
        seed=int(seed),
        rel_poses=rel,
        poses=poses,
        decisions=decisions,
        probs=probs,
        ms_per_frame=1000.0 * elapsed / max(1, n - 1),
        timestamps=np.asarray(sequence.timestamps, dtype=np.float64),
        metrics=metrics,
    )


class _ProgressBar:
    """A rich progress bar when asked for, a no-op otherwise (``with … as advance``)."""

    def __init__(self, enabled: bool, total: int, label: str) -> None:
        self.enabled, self.total, self.label = enabled, total, label

    def __enter__(self) -> Callable[[], None]:
        if not self.enabled:
            return lambda: None
        from rich.progress import Progress

        self.bar = Progress(transient=True)
        self.bar.start()
        task = self.bar.add_task(self.label, total=self.total)
        return lambda: self.bar.advance(task)

    def __exit__(self, *exc) -> None:
        if self.enabled:
            self.bar.stop()


def gflops_per_frame(model, decisions: np.ndarray, selection: str) -> float:
    """Counted GFLOPs per frame gap of a run, with the model's own accounting.

    :func:`vsvio.model.flops.gflops_per_frame` at the run's usage ``u`` (share of gaps whose
    encoder ran): ``u·encoder + rest``; the policy's FLOPs count only for strategies that run
    it (``learned``).
    """
    from vsvio.model.flops import gflops_per_frame as model_gflops
    from vsvio.model.selection import parse_selection

    usage = float(np.mean(np.asarray(decisions, dtype=np.float64)))
    return model_gflops(model.config, usage, policy=parse_selection(selection).uses_policy)


def run_row(run: SequenceRun, model) -> dict:
    """The report's numbers for one run (``None`` where there is no GT or no segment)."""
    m = run.metrics or {}
    return json_ready(
        {
            "sequence": run.sequence,
            "seed": run.seed,
            "t_rel": m.get("t_rel"),
            "r_rel": m.get("r_rel"),
            "t_rmse": m.get("t_rmse"),
            "r_rmse": m.get("r_rmse"),
            "ate": m.get("ate_rmse"),
            "usage": run.usage,
            "gflops": gflops_per_frame(model, run.decisions, run.selection),
            "ms_per_frame": run.ms_per_frame,
        }
    )


def write_run_files(run: SequenceRun, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``NN_pred.txt`` (KITTI), ``NN_pred.tum``, ``NN_decisions.csv`` and, with GT,
    ``NN_metrics.json`` into ``out_dir``.

    The decisions CSV has one row per frame gap: ``frame`` is the frame that closed the gap
    (1 … N-1), ``used_visual`` 0/1, ``p_visual`` the policy's probability (empty if none).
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


# --- methods ---------------------------------------------------------------------------


def _valid_selection(text: str) -> bool:
    from vsvio.model.selection import parse_selection

    try:
        parse_selection(text)
    except ModelError:
        return False
    return True


def is_deterministic(selection: str) -> bool:
    """Whether every seed gives the same run (``full``, ``imu-only``, ``regular:N``,
    ``learned:THRESH``); ``learned`` and ``random:P`` sample."""
    from vsvio.model.selection import Learned, Random, parse_selection

    parsed = parse_selection(selection)
    if isinstance(parsed, Random):
        return False
    return not (isinstance(parsed, Learned) and parsed.threshold is None)


def parse_method(text: str) -> tuple[str, Path, str]:
    """``"NAME=CKPT[:SELECTION]"`` → ``(name, checkpoint, selection)``.

    The selection is split off at the leftmost ``:`` whose remainder parses as a selection,
    so ``a.pt:learned:0.5`` gives ``learned:0.5`` and a path that itself holds ``:`` keeps
    it. Without one the selection is ``learned``.

    Raises:
        EvaluationError: no ``=``, an empty name or an empty checkpoint.
    """
    name, sep, rest = text.partition("=")
    name, rest = name.strip(), rest.strip()
    if not sep or not name or not rest:
        raise EvaluationError(f"method {text!r}: write NAME=CHECKPOINT[:SELECTION]")
    for match in re.finditer(":", rest):
        candidate = rest[match.end() :]
        if candidate and _valid_selection(candidate):
            checkpoint = rest[: match.start()]
            if not checkpoint:
                raise EvaluationError(f"method {text!r}: the checkpoint path is empty")
            return name, Path(checkpoint), candidate
    return name, Path(rest), DEFAULT_SELECTION


def normalize_methods(methods) -> dict[str, tuple[Path, str, dict | None]]:
    """Accept ``{name: (ckpt, selection)}``, ``{name: ckpt}``, ``["NAME=CKPT[:S]", …]`` or
    ``[(name, ckpt, selection[, matched_to]), …]``; check selections and that checkpoints
    exist.

    ``matched_to`` (``{"method": NAME, "usage": %}``) marks a baseline trained at another
    method's usage, so that it joins that method's row group in Table 3.

    Returns:
        ``{name: (checkpoint, selection, matched_to or None)}`` in the given order.
    """
    out: dict[str, tuple[Path, str, dict | None]] = {}
    items: Iterable
    if isinstance(methods, Mapping):
        items = [
            (name, *(value if isinstance(value, (tuple, list)) else (value, DEFAULT_SELECTION)))
            for name, value in methods.items()
        ]
    else:
        items = [parse_method(m) if isinstance(m, str) else tuple(m) for m in methods]
    for item in items:
        if len(item) not in (3, 4):
            raise EvaluationError(f"method {item!r}: expected (name, checkpoint, selection)")
        name, checkpoint, selection = item[:3]
        matched_to = item[3] if len(item) == 4 else None
        if name in out:
            raise EvaluationError(f"method {name!r} is given twice")
        if not _valid_selection(selection):
            from vsvio.model.selection import SELECTION_CHOICES

            raise EvaluationError(
                f"method {name!r}: unknown selection {selection!r} ({SELECTION_CHOICES})"
            )
        try:
            checkpoint = resolve_checkpoint(checkpoint)
        except CheckpointError as exc:
            raise EvaluationError(f"method {name!r}: {exc}") from None
        out[str(name)] = (checkpoint, str(selection), matched_to)
    if not out:
        raise EvaluationError("no methods to evaluate: give at least one --method")
    return out


def load_dataset(name: str, root: str | os.PathLike, sequences: list[str]):
    """:func:`vsvio.data.registry.build_dataset`, with problems as :class:`EvaluationError`."""
    from vsvio.data.registry import build_dataset

    try:
        return build_dataset(name, Path(root), list(sequences))
    except VSVIOError as exc:
        raise EvaluationError(f"cannot evaluate {name} data at {root}: {exc}") from exc


# --- the pipeline ----------------------------------------------------------------------


def evaluate_methods(
    methods,
    dataset,
    sequences: list[str] | None,
    seeds: int | list[int],
    out_dir: str | os.PathLike,
    device: str = "cpu",
    progress: bool = False,
    matched: bool = True,
    plots: bool = True,
    title: str | None = None,
    notes: list[str] | None = None,
) -> dict:
    """Evaluate methods on sequences over seeds; write runs, tables, plots and report.

    Args:
        methods: see :func:`normalize_methods`; several methods may share a checkpoint.
        dataset: a dataset object (``.sequences`` dict of :class:`Sequence`).
        sequences: names to evaluate; all of the dataset's when ``None``.
        seeds: a count (seeds ``0 … n-1``) or explicit seeds. Deterministic methods run once
            (with the first seed) and report std 0.
        out_dir: output folder: ``results.json``, ``results.csv``, ``runs.csv``,
            ``report.md``, ``plots/`` and ``runs/METHOD/seedK/NN_*``.
        device: torch device string.
        progress: show a rich progress bar over all frames.
        matched: for each ``learned`` method also run ``random:P`` and ``regular:N`` at its
            measured usage (the paper's Table 3), named ``NAME@random`` / ``NAME@regular``.
        plots: draw the figures.
        title: the report's heading (default "vsvio evaluation report").
        notes: Markdown lines placed under the heading (how the methods were made).

    Returns:
        The results dict described in :mod:`vsvio.report`.
    """
    from vsvio.model.checkpoint import load_checkpoint
    from vsvio.report import aggregate_runs, write_report

    spec = normalize_methods(methods)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise EvaluationError("seeds: need at least one seed")
    names = list(dataset.sequences) if sequences is None else [str(s) for s in sequences]
    missing = [s for s in names if s not in dataset.sequences]
    if missing or not names:
        raise EvaluationError(
            f"unknown sequence(s) {missing or names}; the dataset has {list(dataset.sequences)}"
        )
    for seq in names:
        if not dataset.sequences[seq].has_images:
            raise EvaluationError(f"sequence {seq} has no images; it cannot be streamed")
    out_dir = Path(out_dir)
    models: dict[Path, object] = {}

    def model_for(path: Path):
        if path not in models:
            models[path], _ = load_checkpoint(path, device=device)
        return models[path]

    results: dict = {
        "dataset": getattr(dataset, "name", "kitti"),
        "data_root": str(getattr(dataset, "root", "")),
        "sequences": names,
        "seeds": seed_list,
        "device": str(device),
        "title": title or "vsvio evaluation report",
        "notes": list(notes or []),
        "methods": {},
    }
    kept: dict[str, dict[str, SequenceRun]] = {}  # first-seed runs, for the plots
    frames = sum(len(dataset.sequences[s]) for s in names)
    queue = [(name, ckpt, sel, target) for name, (ckpt, sel, target) in spec.items()]
    with _ProgressBar(
        progress, _planned_frames(queue, seed_list, frames, matched), "evaluating"
    ) as tick:
        while queue:
            name, ckpt, selection, matched_to = queue.pop(0)
            model = model_for(ckpt)
            deterministic = is_deterministic(selection)
            run_seeds = seed_list[:1] if deterministic else seed_list
            rows = []
            for seq in names:
                for seed in run_seeds:
                    run = run_sequence(
                        model, dataset.sequences[seq], selection, seed, device, on_frame=tick
                    )
                    write_run_files(run, out_dir / "runs" / method_slug(name) / f"seed{seed}")
                    rows.append(run_row(run, model))
                    if seed == run_seeds[0]:
                        kept.setdefault(name, {})[seq] = run
                    logger.info("%s %s seed %d: usage %.1f %%", name, seq, seed, run.usage)
            entry = {
                "checkpoint": str(ckpt),
                "selection": selection,
                "deterministic": deterministic,
                "seeds": run_seeds,
                "matched_to": matched_to,
                "runs": rows,
                **aggregate_runs(rows, names),
            }
            results["methods"][name] = entry
            if matched and matched_to is None and _is_adaptive(selection):
                queue += _matched_methods(name, ckpt, entry["mean"]["usage"])
    if plots:
        from vsvio.figures import make_plots

        results["plots"] = make_plots(results, dataset, kept, out_dir)
    write_report(results, out_dir)
    return results


def _planned_frames(queue, seeds: list[int], frames: int, matched: bool) -> int:
    """Frames the whole evaluation will push, matched runs included (for the progress bar)."""
    total = 0
    for _, _, selection, _ in queue:
        runs = 1 if is_deterministic(selection) else len(seeds)
        if matched and _is_adaptive(selection):
            runs += len(seeds) + 1  # random:P over every seed, regular:N once
        total += runs * frames
    return total


def _is_adaptive(selection: str) -> bool:
    from vsvio.model.selection import Learned, parse_selection

    return isinstance(parse_selection(selection), Learned)


def _matched_methods(name: str, ckpt: Path, usage: float | None) -> list[tuple]:
    """``random:P`` and ``regular:N`` at the adaptive method's mean usage (%)."""
    if usage is None:
        return []
    p = min(1.0, max(0.0, usage / 100.0))
    every = max(1, round(1.0 / p)) if p > 0 else 10**9
    target = {"method": name, "usage": usage}
    return [
        (f"{name}@random", ckpt, f"random:{p:.4f}", target),
        (f"{name}@regular", ckpt, f"regular:{every}", target),
    ]


def method_label(name: str, selection: str) -> str:
    """``"fast (learned:0.5)"``, or just the name when it is the selection."""
    return name if name == selection else f"{name} ({selection})"


def method_slug(name: str) -> str:
    """A file-name-safe version of a method name."""
    return re.sub(r"[^A-Za-z0-9_.@-]+", "_", name).strip("_") or "method"
