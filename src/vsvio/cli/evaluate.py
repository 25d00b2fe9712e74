"""``vsvio run`` (one streaming run) and ``vsvio evaluate`` (methods × sequences × seeds)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from vsvio.cli._app import (
    CALIBRATION_HELP,
    DTYPE_HELP,
    ENGINE_HELP,
    app,
    console,
    err_console,
    parse_list,
)

_SELECTION_HELP = (
    "learned | learned:fire[:GAIN] | learned:THRESH | full | imu-only | random:P | "
    "regular:N[:K|:any]; "
    "default: the checkpoint's own (learned:fire for the taught policy, else learned)"
)
_METHOD_HELP = (
    "NAME=CKPT[:SELECTION], repeatable; selection defaults to the checkpoint's own. "
    "Besides those of vsvio run: oracle:U, privileged (reads the ground truth) greedy "
    "timing at usage U."
)
_DATASET_HELP = "Dataset format: kitti, euroc or tumvi."
_IMU_FRAME_HELP = "imu: as stored; vehicle: rotate into KITTI's x-forward/z-up axes (T_cam_imu)."


def check_inputs(checkpoint: Path, selection: str | None, engine: str = "reference") -> Path:
    """``--checkpoint`` and ``--selection`` of ``vsvio run``, errors named by option; the
    checkpoint's file (a shipped name resolved) or, for the onnx engine, an export folder.
    ``None``: the checkpoint's own selection, read once it is loaded."""
    from vsvio.engine.source import resolve_source
    from vsvio.errors import CheckpointError, EvaluationError, ModelError
    from vsvio.model.selection import parse_selection, privileged_refusal

    try:
        privileged = selection is not None and parse_selection(selection).privileged
    except ModelError as exc:
        raise EvaluationError(f"--selection {selection!r}: {exc}") from None
    if privileged:  # an oracle reads the ground truth: a deployed run has none
        raise EvaluationError(f"--selection: {privileged_refusal(selection)}")
    try:
        return resolve_source(checkpoint, engine)
    except CheckpointError as exc:
        raise EvaluationError(f"--checkpoint {exc}") from None  # exc starts with the path


#: ``--threads`` of ``run`` and ``evaluate``.
_THREADS_HELP = (
    "torch CPU threads (default 0: chosen from the model's size and the machine, and said: "
    "1 for small models, whose operations do not split across cores)."
)


def set_threads(threads: int, checkpoints=()) -> None:
    """``--threads``: a count, or 0 to choose from the checkpoints' size and the machine
    (:func:`vsvio.threads.auto_threads`) and say so; a negative count is refused."""
    from vsvio.errors import EvaluationError

    if threads < 0:
        raise EvaluationError(f"--threads {threads}: give 1 or more (0: chosen here)")
    import torch

    if threads == 0 and checkpoints:
        import os

        from vsvio.threads import auto_threads, estimated_parameters, machine_cpus

        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
        threads, reason = auto_threads(estimated_parameters(checkpoints), machine_cpus(), load)
        err_console.print(
            f"threads: {threads} ({reason}; --threads N to choose)", highlight=False,
            soft_wrap=True,
        )  # fmt: skip
    if threads:
        torch.set_num_threads(threads)


def check_out_dir(out: Path, force: bool, marker: str = "results.json",
                  what: str = "evaluation") -> None:  # fmt: skip
    """Refuse an ``--out`` that holds anything, unless ``--force`` and it is vsvio's own.

    ``--force`` replaces the whole folder at the end, so it must be one that this command
    wrote earlier (its ``marker`` file, ``results.json`` for ``evaluate``, ``run.json`` for
    ``run``), never a folder of the user's own.
    """
    from vsvio.atomic import unwritable_reason
    from vsvio.errors import EvaluationError

    problem = unwritable_reason(out)
    if problem:
        raise EvaluationError(f"--out {out}: cannot write the {what} here: {problem}")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not force:
        raise EvaluationError(
            f"--out {out}: folder exists and is not empty; add --force to replace an "
            f"earlier {what}, or choose a new folder"
        )
    if not (out / marker).is_file():
        raise EvaluationError(
            f"--out {out}: not a vsvio {what} folder (no {marker}); refusing to replace it"
        )


def engine_choice(engine: str, dtype: str, device: str, calibration: str | None):
    """``--engine``, ``--dtype`` and ``--calibration`` checked
    (:func:`vsvio.engine.choice.choose_engine`), with its one line said on stderr."""
    from vsvio.engine.choice import choose_engine

    choice = choose_engine(engine, dtype, device, calibration)
    if choice.why:
        err_console.print(choice.why, highlight=False, soft_wrap=True)
    return choice


def anatomy_line(name: str, anatomy: dict) -> str:
    """One console line of a learned method's policy anatomy (means over its runs)."""
    from vsvio.report.tables import fmt

    mean = anatomy["mean"]
    return (
        f"policy anatomy · {name}: p after a used gap {fmt(mean['p_after_used'])}, after a "
        f"skipped one {fmt(mean['p_after_skipped'])} (ratio {fmt(mean['p_ratio'])}) · std "
        f"of p {fmt(mean['p_std'], metric='p_std')} · ρ(p, speed) "
        f"{fmt(mean['spearman_speed'])} · ρ(p, angular speed) "
        f"{fmt(mean['spearman_angular_speed'])}"
    )


@app.command()
def run(
    checkpoint: Path = typer.Option(
        ...,
        "--checkpoint",
        help="Checkpoint (.pt), shipped model, or (onnx) a vsvio export folder.",
    ),
    data: Path = typer.Option(..., "--data", help="Dataset root."),
    dataset: str = typer.Option("kitti", "--dataset", help=_DATASET_HELP),
    imu_frame: str = typer.Option("imu", "--imu-frame", help=_IMU_FRAME_HELP),
    sequence: str = typer.Option(..., "--sequence", help="Sequence name, e.g. 05."),
    selection: str | None = typer.Option(None, "--selection", help=_SELECTION_HELP),
    seed: int = typer.Option(0, "--seed", help="Seed of the selection's random source."),
    out: Path = typer.Option(..., "--out", help="Output folder (new, or replaced with --force)."),
    force: bool = typer.Option(
        False, "--force", help="Replace an earlier run in --out (run.json there)."
    ),
    device: str = typer.Option("cpu", "--device", help="torch device, e.g. cpu or cuda:0."),
    engine: str = typer.Option("reference", "--engine", help=ENGINE_HELP),
    dtype: str = typer.Option("auto", "--dtype", help=DTYPE_HELP),
    calibration: str = typer.Option(None, "--calibration", help=CALIBRATION_HELP),
    threads: int = typer.Option(0, "--threads", help=_THREADS_HELP),
    plots: bool = typer.Option(
        True, "--plots/--no-plots", help="Draw the top view, errors, decisions and usage."
    ),
    rerun: Path | None = typer.Option(
        None,
        "--rerun",
        help="Also write a Rerun recording (FILE.rrd): frames, decisions, p and both paths; "
        'needs pip install -e ".[rerun]".',
    ),
) -> None:
    """Stream one sequence through the model; write NN_pred.txt/.tum, NN_decisions.csv,
    run.json, the plots and, with ground truth, NN_metrics.json."""
    from vsvio.atomic import atomic_directory, atomic_write_text
    from vsvio.cli.metrics import metrics_table
    from vsvio.engine.source import load_source
    from vsvio.errors import EvaluationError
    from vsvio.evaluate import load_dataset, run_gflops, run_sequence, write_run_files
    from vsvio.evaluate.sensor_check import checkpoint_setup, fit_sequence

    choice = engine_choice(engine, dtype, device, calibration)  # before any loading
    resolved = check_inputs(checkpoint, selection, choice.engine)
    if rerun is not None:
        from vsvio.evaluate.rerun_log import require_rerun

        require_rerun()
    if threads < 0:
        set_threads(threads)  # refused before any work
    check_out_dir(out, force, marker="run.json", what="run")
    data_set = load_dataset(dataset, data, [sequence], imu_frame=imu_frame)
    seq = data_set.sequences[sequence]
    if not seq.has_images:
        raise EvaluationError(f"sequence {sequence} at {data} has no images to stream")
    model, meta = load_source(resolved, choice.engine, device=device)
    if selection is None:
        from vsvio.model.selection import own_selection

        selection = own_selection(meta)
    seq, note = fit_sequence(seq, checkpoint_setup(meta), imu_frame)
    if note:
        err_console.print(note, highlight=False, soft_wrap=True)
    set_threads(threads, [resolved])  # said once the inputs are known to be good
    result = run_sequence(model, seq, selection, seed=seed, device=device, progress=True,
                          engine=choice)  # fmt: skip
    settings = {"checkpoint": str(checkpoint), "data": str(data), "dataset": dataset,
                "imu_frame": imu_frame, "sequence": sequence, "selection": selection,
                "seed": seed, "engine": choice.engine, "dtype": choice.dtype,
                "calibration": calibration}  # fmt: skip
    with atomic_directory(out, overwrite=True) as tmp:  # a folder check_out_dir allowed
        written = write_run_files(result, tmp)
        if plots:
            from vsvio.evaluate.run_figures import plot_run

            written.update(plot_run(result, seq, tmp, dataset))
        atomic_write_text(tmp / "run.json", json.dumps(settings, indent=2) + "\n")
    paths = {kind: out / path.name for kind, path in written.items()}
    if rerun is not None:
        from vsvio.evaluate.rerun_log import write_recording

        paths["rerun"] = write_recording(rerun, result, seq)
    gflops = run_gflops(result, model)
    if result.metrics is not None:
        console.print(metrics_table(result.metrics, title=f"sequence {sequence} · {selection}"))
    console.print(
        f"usage {result.usage:.1f} % · {gflops:.3f} GFLOPs/frame · "
        f"{result.ms_per_frame:.2f} ms/frame",
        highlight=False,
    )
    if result.camera_faults:
        err_console.print(f"the camera check took {result.camera_faults} of "
                          f"{len(result.decisions)} gaps blind (blank or frozen frames, and "
                          "the gap after them)", highlight=False)  # fmt: skip
    for path in paths.values():
        err_console.print(f"wrote {path}", highlight=False)


@app.command()
def evaluate(
    data: Path = typer.Option(..., "--data", help="Dataset root."),
    dataset: str = typer.Option("kitti", "--dataset", help=_DATASET_HELP),
    imu_frame: str = typer.Option("imu", "--imu-frame", help=_IMU_FRAME_HELP),
    sequences: str = typer.Option(..., "--sequences", help="Comma-separated, e.g. 05,07,10."),
    method: list[str] = typer.Option(
        ...,
        "--method",
        help=_METHOD_HELP,
    ),
    seeds: int = typer.Option(10, "--seeds", help="Number of seeds (0 … N-1)."),
    out: Path = typer.Option(..., "--out", help="Output folder (new, or replaced with --force)."),
    force: bool = typer.Option(
        False, "--force", help="Replace an earlier evaluation in --out (results.json there)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON on stdout."),
    matched: bool = typer.Option(
        True, "--matched/--no-matched", help="Add random/regular at each learned usage."
    ),
    matched_oracle: bool = typer.Option(
        False,
        "--matched-oracle",
        help="Also run the privileged oracle:U at each learned usage (up to 12 passes a drive).",
    ),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Draw the figures."),
    degrade: list[str] = typer.Option(
        [],
        "--degrade",
        help="Also run every method under a sensor fault MODE[:LEVEL][@FRAMES], repeatable: "
        "blackout, occlusion, blur, noise, brightness, freeze, imu-noise, imu-bias, imu-drop, "
        "imu-shift (e.g. blur:9@200-260).",
    ),
    device: str = typer.Option("cpu", "--device", help="torch device, e.g. cpu or cuda:0."),
    engine: str = typer.Option("reference", "--engine", help=ENGINE_HELP),
    dtype: str = typer.Option("auto", "--dtype", help=DTYPE_HELP),
    calibration: str = typer.Option(None, "--calibration", help=CALIBRATION_HELP),
    threads: int = typer.Option(0, "--threads", help=_THREADS_HELP),
) -> None:
    """Evaluate methods over sequences and seeds: results.json/.csv, report.md and plots."""
    from vsvio.atomic import atomic_directory
    from vsvio.errors import EvaluationError, Interrupted
    from vsvio.evaluate import evaluate_methods, load_dataset, normalize_methods
    from vsvio.evaluate.degrade import parse_faults
    from vsvio.evaluate.pipeline import check_engine
    from vsvio.report.summary import fmt, summary

    if seeds < 1:
        raise EvaluationError(f"--seeds {seeds}: need at least one seed")
    names = parse_list(sequences) or []
    if not names:
        raise EvaluationError("--sequences: give at least one sequence name")
    spec = normalize_methods(method)
    choice = engine_choice(engine, dtype, device, calibration)
    check_engine(spec, choice.engine, matched_oracle)
    if threads < 0:
        set_threads(threads)  # refused before any work
    faults = parse_faults(degrade)
    check_out_dir(out, force)
    data_set = load_dataset(dataset, data, names, imu_frame=imu_frame)
    _fit_sequences(data_set, [checkpoint for checkpoint, _, _ in spec.values()], imu_frame)
    set_threads(threads, [checkpoint for checkpoint, _, _ in spec.values()])
    try:
        # Built beside --out and renamed onto it at the end: an interrupted evaluation
        # leaves nothing that looks complete, and never a mix of old and new runs.
        with atomic_directory(out, overwrite=True) as tmp:
            results = evaluate_methods(
                spec, data_set, names, seeds, tmp, device=device, progress=not as_json,
                matched=matched, matched_oracle=matched_oracle, plots=plots, degrade=faults,
                engine=choice,
            )  # fmt: skip
    except KeyboardInterrupt:
        raise Interrupted(
            f"nothing was written to {out}; run the same command again to evaluate"
        ) from None
    if as_json:
        typer.echo(json.dumps(summary(results), indent=2))
        return
    from rich import box
    from rich.table import Table

    # The terminal table is a compact digest (report.md has every column with its std).
    table = Table(title=f"{dataset} {', '.join(names)} · {seeds} seed(s)", box=box.SIMPLE)
    table.add_column("method", no_wrap=True)
    columns = {
        "t_rel": "t_rel\n%",
        "r_rel": "r_rel\n°/100m",
        "t_rmse": "t_rmse\nm",
        "usage": "usage\n%",
        "gflops": "GFLOPs\n/frame",
        "ms_per_frame": "ms\n/frame",
    }
    for title in columns.values():
        table.add_column(title, justify="right", no_wrap=True)
    for name, m in results["methods"].items():
        cells = []
        for key in columns:
            std = m["std"][key] if key == "usage" else None
            cells.append(fmt(m["mean"][key], std, key).replace(" ± ", "±"))
        tag = " [bold]privileged[/]" if m.get("privileged") else ""
        table.add_row(f"{name}\n[dim]{m['selection']}[/]{tag}", *cells)
    table.caption = "mean over seeds (usage ± std); report.md has every metric with its std"
    if any(m.get("privileged") for m in results["methods"].values()):
        table.caption += (
            "; privileged: the oracle reads the ground truth (greedy, evaluation only), "
            "a bound on timing, not a method"
        )
    console.print(table)
    for name, m in results["methods"].items():
        if m.get("anatomy"):
            console.print(anatomy_line(name, m["anatomy"]), highlight=False)
    if faults:
        console.print(_robustness_table(results["robustness"], len(faults)))
    err_console.print(f"wrote {Path(out) / 'report.md'}", highlight=False)


def _robustness_table(robustness: dict, count: int):
    """The robustness table of report.md, for the terminal: a title row for each fault,
    then its methods (one column fewer, so that it fits 80 columns)."""
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    from vsvio.report.robustness import robustness_rows

    _, rows = robustness_rows(robustness)
    table = Table(title=f"robustness under {count} fault(s)", box=box.SIMPLE)
    table.add_column("fault\n  method", no_wrap=True)
    for title in ("t_rel\n%", "r_rel\n°/100m", "usage\n%", "Δ t_rel\npoints", "Δ usage\npoints"):
        table.add_column(title, justify="right", no_wrap=True)
    previous = None
    for fault, name, *cells in rows:
        if fault != previous:
            if previous is not None:
                table.add_section()
            table.add_row(f"[bold]{escape(fault)}[/]")
            previous = fault
        table.add_row(f"  {escape(name)}", *(cell.replace(" ± ", "±") for cell in cells))
    table.caption = "mean over seeds; Δ from the clean run; report.md and robustness.csv"
    return table


def _fit_sequences(data_set, checkpoints, imu_frame: str) -> None:
    """Every sequence checked against (or resampled to) the checkpoints' sensor setup."""
    from vsvio.engine.source import source_meta
    from vsvio.errors import EvaluationError
    from vsvio.evaluate.sensor_check import checkpoint_setup, fit_sequence

    setups = {path: checkpoint_setup(source_meta(path)) for path in checkpoints}
    if len(set(setups.values())) > 1:
        raise EvaluationError(
            "the methods' checkpoints were trained with different sensor setups: "
            + "; ".join(f"{p}: {s.frame_rate:g} Hz, gravity {s.gravity}" for p, s in setups.items())
        )
    setup = next(iter(setups.values()))
    for name, sequence in list(data_set.sequences.items()):
        data_set.sequences[name], note = fit_sequence(sequence, setup, imu_frame)
        if note:
            err_console.print(note, highlight=False, soft_wrap=True)
