"""``vsvio demo``: the whole method on the built-in simulator, end to end, on a laptop CPU.

The recipe reads like the paper's experiment section:

1. simulate a small KITTI-layout dataset (train, validation and test drives);
2. train the tiny preset four ways, every run starting from the flow-pretrained encoder that
   vsvio ships (``sim-tiny-flownet``), as the paper starts from FlowNet-S: the adaptive
   policy (warm-up, joint, fine-tune), full modality, and random and regular skipping at the
   adaptive run's visual usage. The baselines that skip share the adaptive run's warm-up
   (random 50 %, policy frozen), the only part of the recipe they have in common, then train
   the joint and fine-tune epochs with their own fixed selection. Full modality trains with
   vision in every epoch;
3. evaluate every method, plus IMU only and the shipped ``sim-tiny-*`` models, on the test
   drives over several seeds;
4. write ``report.md`` with the paper's tables and plots.

``--from-scratch`` trains the encoder from random weights instead (the path before flow
pretraining). How the four variants are trained is :mod:`vsvio.recipes.variants`; the recipe that
makes the shipped models (``bench/sim_models/``) runs the same
:func:`~vsvio.recipes.variants.train_variants` at a larger scale.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from vsvio.atomic import atomic_write_text
from vsvio.errors import DemoError
from vsvio.recipes.schedules import schedule_overrides
from vsvio.recipes.variants import DemoScale, Variant, train_variants

logger = logging.getLogger(__name__)

# The demo's goals (issue 11): what `make demo` must show on a fresh clone, within 15 min.
TIME_LIMIT_S = 15 * 60
FULL_VS_IMU_MAX = 0.6  # full modality's t_rel at most this times IMU only's
ADAPTIVE_VS_FULL_MAX = 1.2  # the adaptive policy's t_rel at most this times full's

MARKER = "demo.json"  # written last; marks a folder as a finished (or started) demo
PRETRAINED_ENCODER = "sim-tiny-flownet"  # the shipped flow-pretrained tiny encoder


TAUGHT = schedule_overrides("taught-policy")  # issue 21's policy, as the shipped models'
# The demo trains the gyro correction unscaled. Over its 3 training seeds that beat the
# `tiny` preset's 0.01 for every model that uses vision (full 4.22 against 6.31 % t_rel; full
# modality's paths 0.96-1.01 of the true length against 0.87-0.99), while on the recipes'
# 40 worlds 0.01 wins (docs/generalization.md, E24 and E26).
UNSCALED_CORRECTION = "model.rotation_residual_scale=1.0"

SCALES: dict[str, DemoScale] = {
    # Many short drives rather than a few long ones: each drive has its own procedural
    # world, and the visual encoder generalises with the number of worlds it has seen
    # (docs/generalization.md).
    "standard": DemoScale(
        train=tuple(f"{i:02d}" for i in range(16)),
        val=("16",),
        test=("17", "18", "19"),
        frames=250,
        test_frames=500,
        seeds=3,
        # the shipped models' taught policy: one warm-up, then the four trained alike on
        # burn-in windows (docs/policy.md P7: 14.0 minutes on this project's 2-core EPYC)
        train_overrides=(*schedule_overrides("demo-standard"), *TAUGHT, UNSCALED_CORRECTION),
        after_warmup=schedule_overrides("burn-in"),
    ),
    "quick": DemoScale(
        train=("00", "01"),
        val=("06",),
        test=("05",),
        frames=130,
        test_frames=130,
        seeds=2,
        train_overrides=(*schedule_overrides("demo-quick"), *TAUGHT, UNSCALED_CORRECTION),
        after_warmup=schedule_overrides("burn-in"),
    ),
}


def demo_scale(name: str, seed: int = 0, overrides: tuple[str, ...] = ()) -> DemoScale:
    """The scale ``name`` of :data:`SCALES`, trained with training seed ``seed`` and the
    config ``overrides`` (``a.b=c``, applied last to every training run).

    The seed moves the training only (initialisation, window order, augmentation, the
    policy's draws); the simulated drives stay the same, so that demos of different seeds
    are paired on their data. Seed 0 is the trainer's default: the scale unchanged.
    """
    scale = SCALES[name]
    extra = (*([f"train.seed={seed}"] if seed else []), *overrides)
    if not extra:
        return scale
    return replace(scale, train_overrides=(*scale.train_overrides, *extra))


@dataclass
class DemoResult:
    """Where the demo put things, and how long each phase took (seconds)."""

    out_dir: Path
    report: Path
    results: dict
    timings: dict[str, float]
    usage_target: float


def _check_out_dir(out_dir: Path, force: bool) -> bool:
    """Whether ``out_dir`` holds a previous demo to replace; raises if it may not be used."""
    if not (out_dir.exists() and any(out_dir.iterdir())):
        return False
    if not force:
        raise DemoError(
            f"{out_dir}: folder exists and is not empty; use --force to replace a "
            "previous demo, or choose another --out"
        )
    if not (out_dir / MARKER).exists():
        raise DemoError(f"{out_dir}: not a vsvio demo folder (no {MARKER}); refusing to delete it")
    return True


def simulate_drives(scale: DemoScale, root: Path, flow: bool = False, progress: bool = False):
    """Training + validation drives from ``scale.train_seed``, test drives from
    ``scale.test_seed``, so that no test world repeats a training one."""
    from vsvio.sim import simulate

    # Drive i of a simulate() call draws its route and world from (seed, i). workers=None
    # renders in one process per core (the files do not depend on it).
    for names, frames, seed, with_flow in (
        ([*scale.train, *scale.val], scale.frames, scale.train_seed, flow),
        (list(scale.test), scale.test_frames, scale.test_seed, False),
    ):
        simulate(
            root, names=names, frames=frames, resolution=scale.resolution, seed=seed,
            progress=progress, workers=None, flow=with_flow,
        )  # fmt: skip


def method_list(
    variants: dict[str, Variant], shipped: bool = False, sweep: bool = False
) -> list[tuple]:
    """The methods to evaluate: the four variants, IMU only and (optionally) the shipped
    models, with the baselines matched to the adaptive run's usage for Table 3.

    With ``sweep``, every λ run is scored under its own name (``adaptive-<λ>``) instead of
    the kept one alone as ``adaptive``, and the baselines name the kept run as their match.
    """
    kept = variants["adaptive"]
    adaptive = [("adaptive", kept)]
    if sweep:
        adaptive = [(n, v) for n, v in variants.items() if n.startswith("adaptive-")]
    kept_name = next(n for n, v in adaptive if v.checkpoint == kept.checkpoint)
    # the usage the baselines were trained at (the kept run's validation usage, or the
    # taught run's target)
    target = {"method": kept_name, "usage": variants["random"].val_usage}
    methods = [
        ("full", variants["full"].checkpoint, "full", None),
        *[(name, v.checkpoint, v.selection, None) for name, v in adaptive],
        ("random", variants["random"].checkpoint, variants["random"].selection, target),
        ("regular", variants["regular"].checkpoint, variants["regular"].selection, target),
        ("imu-only", kept.checkpoint, "imu-only", None),
    ]
    if shipped:
        methods += shipped_methods()
    return methods


def shipped_methods() -> list[tuple]:
    """The shipped ``sim-tiny-*`` VIO models with the selections their manifest states."""
    from vsvio.model.zoo import shipped_models

    models = shipped_models()
    out = []
    target = None
    if "sim-tiny-adaptive" in models:
        target = {"method": "shipped-adaptive", "usage": models["sim-tiny-adaptive"].info["usage"]}
    for short in ("full", "adaptive", "random", "regular"):
        name = f"sim-tiny-{short}"
        if name in models:
            matched = target if short in ("random", "regular") else None
            out.append((f"shipped-{short}", name, models[name].info["selection"], matched))
    return out


def run_demo(
    out_dir: str | Path = "demo_out",
    quick: bool = False,
    force: bool = False,
    device: str = "cpu",
    progress: bool = False,
    from_scratch: bool = False,
    seed: int = 0,
    overrides: tuple[str, ...] = (),
) -> DemoResult:
    """Simulate, train, evaluate and report; see the module docstring.

    Args:
        out_dir: the demo folder: ``data/``, ``train/RUN/``, ``runs/``, ``plots/``,
            ``report.md``, ``results.{json,csv}`` and ``demo.json``.
        quick: toy scale (about a minute) that exercises the same path.
        force: replace a previous demo in ``out_dir``.
        device: torch device for training and evaluation.
        progress: rich progress bars.
        from_scratch: train the encoder from random weights, not the shipped flow-pretrained
            one (and do not evaluate the shipped models).
        seed: training seed of every variant (:func:`demo_scale`); the drives do not change.
        overrides: config overrides (``a.b=c``) for every training run, checked before
            anything is written.

    Returns:
        :class:`DemoResult`.
    """
    from vsvio.data.registry import build_dataset
    from vsvio.evaluate import evaluate_methods
    from vsvio.model.zoo import shipped_models
    from vsvio.report.summary import write_report

    scale_name = "quick" if quick else "standard"
    if seed < 0:
        raise DemoError(f"--seed must be 0 or more, got {seed}")
    scale = demo_scale(scale_name, seed, tuple(overrides))
    if overrides:  # a bad key or value fails here, not after the drives are simulated
        from vsvio.recipes.variants import run_config

        run_config(scale, Path("data"), Path("cache"), device)
    out_dir = Path(out_dir)
    replace = _check_out_dir(out_dir, force)  # every check before anything is deleted
    flownet = None
    if not from_scratch:
        if PRETRAINED_ENCODER not in shipped_models():
            raise DemoError(
                f"this install ships no {PRETRAINED_ENCODER!r} encoder; run the demo with "
                "--from-scratch, or regenerate the shipped models (bench/sim_models/README.md)"
            )
        flownet = PRETRAINED_ENCODER
    if replace:
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = asdict(scale) | {"resolution": list(scale.resolution)}
    marker = {"scale": scale_name, "config": config, "from_scratch": from_scratch,
              "seed": seed, "done": False}  # fmt: skip
    atomic_write_text(out_dir / MARKER, json.dumps(marker, indent=2))
    timings: dict[str, float] = {}
    data_root, cache, runs = out_dir / "data", out_dir / "cache", out_dir / "train"

    start = time.perf_counter()
    simulate_drives(scale, data_root, progress=progress)
    timings["simulate"] = time.perf_counter() - start
    variants = train_variants(
        scale, data_root, cache, runs, device=device, flownet=flownet, progress=progress,
        timings=timings,
    )  # fmt: skip

    t0 = time.perf_counter()
    methods = method_list(variants, shipped=not from_scratch and not quick)
    dataset = build_dataset("kitti", data_root, list(scale.test))
    notes = _notes(scale, variants, timings, flownet, methods)
    results = evaluate_methods(
        methods, dataset, list(scale.test), scale.seeds, out_dir, device=device,
        progress=progress, matched=False, title="vsvio demo report", notes=notes,
    )  # fmt: skip
    timings["evaluate"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    # The goals are judged on the finished figures, so the report is written again with them
    # (the same tables, one more section of notes, "goals" in results.json).
    results["goals"] = demo_goals(results, timings["total"])
    results["notes"] += ["", *goal_lines(results["goals"])]
    write_report(results, out_dir)
    usage = variants["adaptive"].val_usage
    marker.update(done=True, timings=timings, usage_target=usage)
    atomic_write_text(out_dir / MARKER, json.dumps(marker, indent=2))
    return DemoResult(out_dir, out_dir / "report.md", results, timings, usage)


def _policy_words(variant) -> str:
    """How the adaptive variant's policy was trained, for the report."""
    if variant.usage_weight is not None:
        return f"λ = {variant.usage_weight:g}"
    return f"taught by each gap's measured gain of vision, deciding by `{variant.selection}`"


def _notes(scale, variants, timings, flownet, methods) -> list[str]:
    train_time = sum(v for k, v in timings.items() if k.startswith("train "))
    usage = variants["adaptive"].val_usage
    start = (
        f"the flow-pretrained encoder `{flownet}` (FlowNet-S pretraining on the simulator's "
        "exact optical flow, as the paper starts from FlowNet-S on FlyingChairs)"
        if flownet
        else "a randomly initialised encoder (`--from-scratch`)"
    )
    lines = [
        "This report was made by `vsvio demo` on the built-in simulator "
        f"({len(scale.train)} training and {len(scale.val)} validation drives of "
        f"{scale.frames} frames, {len(scale.test)} test drives of {scale.test_frames} frames "
        f"in worlds of their own, at {scale.resolution[0]}×{scale.resolution[1]}),"
        " with the `tiny` preset on this machine's CPU. The absolute numbers are those of a "
        "0.5 M-parameter model trained for minutes, not the paper's.",
        "",
        f"- every run starts from {start}.",
        f"- **adaptive**: warm-up (`random:0.5`, policy frozen), then joint and fine-tune "
        f"with the learned policy ({_policy_words(variants['adaptive'])}). Its validation "
        f"usage was {usage:.1f} %.",
        "- **full**: vision on every frame"
        + (", after the shared warm-up." if scale.after_warmup else ", in every epoch."),
        f"- **random** (`{variants['random'].selection}`) and **regular** "
        f"(`{variants['regular'].selection}`): set to "
        + (
            "the adaptive run's validation usage"
            if variants["adaptive"].usage_weight is not None
            else "the teacher's target usage"
        )
        + "; they share its warm-up, then train the joint and fine-tune epochs with that "
        "fixed selection.",
        "- **imu-only**: the adaptive checkpoint with vision only on the first frame.",
    ]
    if any(str(m[0]).startswith("shipped-") for m in methods):
        lines.append(
            "- **shipped-\\***: the pretrained `sim-tiny-*` models that vsvio ships (`vsvio "
            "models`), trained on many more simulated worlds by `bench/sim_models/`."
        )
    lines += [
        "- training: the `tiny` preset"
        + (f" with `{' '.join(scale.train_overrides)}`" if scale.train_overrides else "")
        + "; every run folder under `train/` holds its `config.yaml` and `train.log`.",
        f"- time: simulation {timings.get('simulate', 0):.0f} s, training "
        f"{train_time:.0f} s in all.",
    ]
    return lines


def demo_goals(results: dict, total_s: float) -> list[dict]:
    """The demo's goals judged on its results: one ``{"goal", "value", "met"}`` per goal.

    Args:
        results: :func:`vsvio.evaluate.evaluate_methods`'s results, with the methods
            ``full``, ``adaptive``, ``random``, ``regular`` and ``imu-only``.
        total_s: the demo's wall-clock time in seconds.

    Returns:
        A list of goals; ``value`` is the measured figure as text, ``met`` a bool, or None
        when a t_rel is missing (a run that produced no score).
    """
    t_rel = {name: entry["mean"].get("t_rel") for name, entry in results["methods"].items()}

    def ratio(a: str, b: str, limit: float, text: str) -> dict:
        if t_rel.get(a) is None or not t_rel.get(b):
            return {"goal": text, "value": "not measured", "met": None}
        r = t_rel[a] / t_rel[b]
        return {"goal": text, "value": f"{r:.2f}× ({t_rel[a]:.2f} % / {t_rel[b]:.2f} %)",
                "met": r <= limit}  # fmt: skip

    def better(b: str) -> dict:
        text = f"adaptive better than {b} at matched usage"
        if t_rel.get("adaptive") is None or t_rel.get(b) is None:
            return {"goal": text, "value": "not measured", "met": None}
        return {"goal": text, "value": f"{t_rel['adaptive']:.2f} % vs {t_rel[b]:.2f} %",
                "met": t_rel["adaptive"] < t_rel[b]}  # fmt: skip

    return [
        ratio("full", "imu-only", FULL_VS_IMU_MAX, f"full ≤ {FULL_VS_IMU_MAX}× imu-only"),
        ratio("adaptive", "full", ADAPTIVE_VS_FULL_MAX, f"adaptive ≤ {ADAPTIVE_VS_FULL_MAX}× full"),
        better("random"),
        better("regular"),
        {
            "goal": f"within {TIME_LIMIT_S // 60} minutes",
            "value": f"{total_s / 60:.1f} min",
            "met": total_s <= TIME_LIMIT_S,
        },  # fmt: skip
    ]


def goal_lines(goals: list[dict]) -> list[str]:
    """Markdown lines for the report: each goal with its figure, met or missed."""
    verdict = {True: "**met**", False: "**missed**", None: "not measured"}
    lines = ["### The demo's goals (t_rel, mean over the test drives and seeds)", ""]
    lines += [f"- {g['goal']}: {verdict[g['met']]}, {g['value']}" for g in goals]
    if any(g["met"] is False for g in goals):
        lines += [
            "",
            "A goal missed is reported, not hidden. Why the adaptive policy at this scale "
            "stays far from full modality and close to random and regular skipping (long test "
            "drives, translation drift between visual frames, a policy whose probability "
            "barely follows the motion) is measured in `docs/generalization.md`.",
        ]
    return lines
