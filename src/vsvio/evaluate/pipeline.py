"""One evaluation pipeline for every dataset and every visual-selection strategy.

:func:`evaluate_methods` reads like the recipe it is: parse the methods, plan the runs (the
matched random/regular baselines included), stream each method over the sequences and
seeds, score and write every run, then plot and write the report.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

from vsvio.errors import EvaluationError, VSVIOError
from vsvio.evaluate.degrade import Fault, parse_fault
from vsvio.evaluate.faults import check_faults, evaluate_faults
from vsvio.evaluate.methods import (
    MethodSpec,
    is_adaptive,
    is_deterministic,
    is_privileged,
    method_slug,
    normalize_methods,
)
from vsvio.evaluate.oracle import run_selection
from vsvio.evaluate.plan import PlannedMethod, plan_methods, planned_frames, seed_list
from vsvio.evaluate.run_files import write_run_files
from vsvio.evaluate.score import run_row
from vsvio.evaluate.stream import SequenceRun
from vsvio.metrics import json_ready
from vsvio.progress import ProgressBar

logger = logging.getLogger(__name__)


def load_dataset(name: str, root: str | os.PathLike, sequences: list[str], imu_frame: str = "imu"):
    """:func:`vsvio.data.registry.build_dataset`, with problems as :class:`EvaluationError`."""
    from vsvio.data.registry import build_dataset

    try:
        return build_dataset(name, Path(root), list(sequences), imu_frame=imu_frame)
    except VSVIOError as exc:
        raise EvaluationError(f"cannot evaluate {name} data: {exc}") from exc


def evaluate_methods(
    methods,
    dataset,
    sequences: list[str] | None,
    seeds: int | list[int],
    out_dir: str | os.PathLike,
    device: str = "cpu",
    progress: bool = False,
    matched: bool = True,
    matched_oracle: bool = False,
    plots: bool = True,
    title: str | None = None,
    notes: list[str] | None = None,
    degrade: Sequence[str | Fault] = (),
    engine=None,
) -> dict:
    """Evaluate methods on sequences over seeds; write runs, tables, plots and report.

    Args:
        methods: see :func:`vsvio.evaluate.methods.normalize_methods`; several methods may
            share a checkpoint.
        dataset: a dataset object (``.sequences`` dict of :class:`Sequence`).
        sequences: names to evaluate; all of the dataset's when ``None``.
        seeds: a count (seeds ``0 … n-1``) or explicit seeds. Deterministic methods run once
            (with the first seed) and report std 0.
        out_dir: output folder: ``results.json``, ``results.csv``, ``runs.csv``,
            ``report.md``, ``plots/`` and ``runs/METHOD/seedK/NN_*``.
        device: torch device string.
        progress: show a progress bar over all frames.
        matched: for each ``learned`` method also run ``random:P`` and ``regular:N:any``
            (regular skipping, a random phase per seed) at its measured usage (the paper's
            Table 3), named ``NAME@random`` / ``NAME@regular``.
        matched_oracle: also run the privileged ``oracle:U`` at each ``learned`` method's
            usage (``NAME@oracle``; several streaming passes per drive, see
            :mod:`vsvio.evaluate.oracle`).
        plots: draw the figures.
        title: the report's heading (default "vsvio evaluation report").
        notes: Markdown lines placed under the heading (how the methods were made).
        degrade: sensor faults (``MODE[:LEVEL][@FRAMES]`` or :class:`vsvio.evaluate.degrade.Fault`);
            after the clean runs every method runs again under each one (see
            :mod:`vsvio.evaluate.faults`), and the report gets the robustness table.
        engine: how every non-privileged run computes a step, an
            :class:`~vsvio.engine.choice.EngineChoice` (``None``: the reference, fp32).
            A method's checkpoint may be a folder written by ``vsvio export`` when
            the engine is ``onnx``.

    Returns:
        The results dict described in :mod:`vsvio.report.summary`.
    """
    from vsvio.report.summary import write_report

    spec = normalize_methods(methods)
    engine_name = "reference" if engine is None else engine.engine
    check_engine(spec, engine_name, matched_oracle)
    seeds = seed_list(seeds)
    names = _sequence_names(dataset, sequences)
    faults = [f if isinstance(f, Fault) else parse_fault(f) for f in degrade]
    check_faults(faults, dataset, names)
    plan = plan_methods(spec, seeds, matched, matched_oracle)
    out_dir = Path(out_dir)
    results = _header(dataset, names, seeds, device, title, notes)
    if engine is not None:
        results["engine"] = {"engine": engine.engine, "dtype": engine.dtype}
    kept: dict[str, dict[str, SequenceRun]] = {}  # first-seed runs, for the figures
    frames = sum(len(dataset.sequences[s]) for s in names)
    models = _ModelCache(device, engine_name)
    with ProgressBar(progress) as bar:
        total = planned_frames(plan, frames) * (1 + len(faults))
        task = bar.add_task("evaluating", total=total)

        def tick() -> None:
            bar.advance(task)

        for method in plan:
            selection, matched_to = method.resolve(results["methods"])
            if _matched_at_full_usage(method, selection, matched_to, results):
                bar.advance(task, planned_frames([method], frames) * (1 + len(faults)))
                continue
            model = models.get(method.checkpoint)
            runs = _stream_method(method, model, selection, dataset, names, device, tick, engine)
            _write_runs(runs, out_dir / "runs" / method_slug(method.name))
            rows = [run_row(run, model) for run in runs]
            kept[method.name] = {r.sequence: r for r in runs if r.seed == method.seeds[0]}
            results["methods"][method.name] = _method_entry(
                method, selection, matched_to, runs, rows, names
            )
            if is_adaptive(selection):  # the policy runs: its anatomy is worth reading
                results["methods"][method.name]["anatomy"] = _anatomy(runs, dataset, names)
        if faults:
            results["robustness"] = evaluate_faults(
                faults, results, dataset, names, models.get, device, out_dir, tick, engine
            )
    if plots:
        from vsvio.evaluate.figures import make_plots

        results["plots"] = make_plots(results, dataset, kept, out_dir)
    write_report(results, out_dir)
    return results


def _matched_at_full_usage(method, selection: str, matched_to, results: dict) -> bool:
    """Whether ``method`` is a matched baseline whose schedule is full vision.

    At 100 % usage ``random:1`` is full vision, and from 67 % ``regular:1`` is: their rows
    would repeat the full-vision result and say nothing about the policy, so they are
    skipped and the report says why.
    """
    if method.baseline is None or selection not in ("random:1.0000", "regular:1"):
        return False
    note = (
        f"{method.name} is skipped: at {method.target}'s usage of "
        f"{matched_to['usage']:.1f} %, {selection} uses vision on every frame gap, which is "
        "full vision."
    )
    results["notes"].append(note)
    logger.info("%s", note)
    return True


def _sequence_names(dataset, sequences: list[str] | None) -> list[str]:
    """The sequences to evaluate, checked to exist and to have images."""
    names = list(dataset.sequences) if sequences is None else [str(s) for s in sequences]
    missing = [s for s in names if s not in dataset.sequences]
    if missing or not names:
        raise EvaluationError(
            f"unknown sequence(s) {missing or names}; the dataset has {list(dataset.sequences)}"
        )
    for seq in names:
        if not dataset.sequences[seq].has_images:
            raise EvaluationError(f"sequence {seq} has no images; it cannot be streamed")
    return names


def _header(dataset, names, seeds, device, title, notes) -> dict:
    return {
        "dataset": getattr(dataset, "name", "kitti"),
        "data_root": str(getattr(dataset, "root", "")),
        "sequences": names,
        "seeds": seeds,
        "device": str(device),
        "title": title or "vsvio evaluation report",
        "notes": list(notes or []),
        "methods": {},
    }


def check_engine(spec: MethodSpec, engine: str, matched_oracle: bool = False) -> None:
    """Refuse, before anything runs, a method the engine cannot run: an export folder
    (``vsvio export``) for an engine other than onnx, or under the oracle, which steps the
    torch model both ways at every gap.

    Raises:
        EvaluationError: naming the method and what to give instead.
    """
    from vsvio.engine.source import resolve_source
    from vsvio.errors import CheckpointError
    from vsvio.model.zoo import is_export_folder

    for name, (checkpoint, selection, _) in spec.items():
        try:
            resolve_source(checkpoint, engine)
        except CheckpointError as exc:
            raise EvaluationError(f"method {name!r}: {exc}") from None
        oracle = is_privileged(selection) or (matched_oracle and is_adaptive(selection))
        if oracle and is_export_folder(checkpoint):
            raise EvaluationError(
                f"method {name!r}: the oracle steps the torch model both ways at every gap, "
                f"which an ONNX export ({checkpoint}) cannot; give the checkpoint it was "
                "exported from"
            )


class _ModelCache:
    """Each checkpoint (or export folder) loaded once, however many methods share it."""

    def __init__(self, device: str, engine: str = "reference") -> None:
        self.device, self.engine = device, engine
        self.models: dict[Path, object] = {}

    def get(self, path: Path):
        if path not in self.models:
            from vsvio.engine.source import load_source

            self.models[path], _ = load_source(path, self.engine, device=self.device)
        return self.models[path]


def _stream_method(
    method: PlannedMethod, model, selection: str, dataset, names, device, on_frame, engine=None
) -> list[SequenceRun]:
    """Every (sequence, seed) run of one method, sequence by sequence."""
    runs = []
    for seq in names:
        for seed in method.seeds:
            run = run_selection(
                model, dataset.sequences[seq], selection, seed, device, on_frame=on_frame,
                engine=engine,
            )  # fmt: skip
            logger.info("%s %s seed %d: usage %.1f %%", method.name, seq, seed, run.usage)
            runs.append(run)
    return runs


def _write_runs(runs: list[SequenceRun], method_dir: Path) -> None:
    """Each run's files into ``method_dir/seedK/``."""
    for run in runs:
        write_run_files(run, method_dir / f"seed{run.seed}")


def _anatomy(runs: list[SequenceRun], dataset, names: list[str]) -> dict:
    """The policy's anatomy (:mod:`vsvio.evaluate.anatomy`) of every run, per drive and on
    average, aggregated as the method's metrics are; the correlations need GT poses."""
    from vsvio.evaluate.anatomy import KEYS, policy_anatomy, pool_since
    from vsvio.report.summary import aggregate_runs

    rows = [
        {"sequence": run.sequence, "seed": run.seed,
         **policy_anatomy(run.decisions, run.probs, dataset.sequences[run.sequence].poses)}
        for run in runs
    ]  # fmt: skip
    entry = {"runs": rows, **aggregate_runs(rows, names, KEYS)}
    for seq in names:
        profiles = [r["since_last_visual"] for r in rows if r["sequence"] == seq]
        entry["sequences"][seq]["since_last_visual"] = pool_since(profiles)
    entry["since_last_visual"] = pool_since([r["since_last_visual"] for r in rows])
    return json_ready(entry)


def _method_entry(
    method: PlannedMethod,
    selection: str,
    matched_to: dict | None,
    runs: list[SequenceRun],
    rows: list[dict],
    names,
) -> dict:
    """A method's entry of the results: what it ran, every run's row and the aggregates."""
    from vsvio.report.summary import aggregate_runs

    entry = {
        "checkpoint": str(method.checkpoint),
        "selection": selection,
        "deterministic": is_deterministic(selection),
        "privileged": is_privileged(selection),
        "seeds": list(method.seeds),
        "matched_to": matched_to,
        "runs": rows,
        **aggregate_runs(rows, names),
    }
    if entry["privileged"]:  # how each drive's threshold was fitted
        entry["oracle"] = {run.sequence: run.extra for run in runs}
    return entry
