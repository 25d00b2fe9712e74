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
pretraining). The recipe that makes the shipped models (``bench/sim_models/``) runs the same
:func:`train_variants` at a larger scale.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from vsvio.atomic import atomic_write_text
from vsvio.errors import DemoError

logger = logging.getLogger(__name__)

MARKER = "demo.json"  # written last; marks a folder as a finished (or started) demo
PRETRAINED_ENCODER = "sim-tiny-flownet"  # the shipped flow-pretrained tiny encoder
#: The visual usage the adaptive variant aims for (the paper's ~20 %; issue band 15–35 %).
USAGE_BAND = (15.0, 35.0)


@dataclass(frozen=True)
class DemoScale:
    """How big a run of the recipe is. ``standard`` fits 15 minutes on 2 CPU cores.

    Attributes:
        lambdas: usage penalties to try for the adaptive variant; they share one warm-up,
            and the one whose validation usage lands in :data:`USAGE_BAND` (or nearest to its
            middle) is kept. Empty: the preset's λ only.
    """

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]
    frames: int  # per training and validation drive, 10 Hz
    test_frames: int  # per test drive: long enough for KITTI's 100 m segments
    resolution: tuple[int, int]
    seeds: int
    train_overrides: tuple[str, ...] = field(default_factory=tuple)
    lambdas: tuple[float, ...] = field(default_factory=tuple)
    train_seed: int = 0  # simulator seed of the training and validation drives
    test_seed: int = 1  # simulator seed of the test drives: worlds of their own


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
        resolution=(64, 208),
        seeds=3,
        train_overrides=(
            "data.augment=true",
            "train.stages.warmup.epochs=8",
            "train.stages.joint.epochs=6",
            "train.stages.finetune.epochs=2",
        ),
    ),
    "quick": DemoScale(
        train=("00", "01"),
        val=("06",),
        test=("05",),
        frames=130,
        test_frames=130,
        resolution=(64, 208),
        seeds=2,
        train_overrides=(
            "data.augment=true",
            "train.stages.warmup.epochs=1",
            "train.stages.joint.epochs=1",
            "train.stages.finetune.epochs=1",
            "train.max_steps_per_epoch=6",
        ),
    ),
}


@dataclass
class Variant:
    """One trained variant: what to evaluate and how it was made."""

    checkpoint: Path
    selection: str
    usage_weight: float | None = None  # λ, for the adaptive variants
    val_usage: float | None = None  # % on the validation drives at the end of training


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
    from vsvio.data.sim import simulate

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


def run_config(scale: DemoScale, data_root: Path, cache: Path, device: str, extra=()):
    """The tiny preset on ``scale``'s drives, with ``extra`` overrides last."""
    from vsvio.config import load_config

    overrides = [
        f"data.root={data_root}",
        f"data.train_sequences=[{','.join(scale.train)}]",
        f"data.val_sequences=[{','.join(scale.val)}]",
        f"data.cache_dir={cache}",
        f"train.device={device}",
        *scale.train_overrides,
        *extra,
    ]
    return load_config("tiny", overrides)


def _fixed_after_warmup(cfg, selection: str) -> list[str]:
    """Overrides that keep the warm-up stage and give every later stage ``selection``."""
    out = []
    for stage in list(cfg.train.stages)[1:]:
        out += [
            f"train.stages.{stage.name}.selection={selection}",
            f"train.stages.{stage.name}.policy_trainable=false",
        ]
    return out


def _last_val_usage(result) -> float:
    for summary in reversed(result.state.history):
        if summary.get("val_usage") is not None:
            return float(summary["val_usage"])
    raise DemoError("the adaptive run reported no validation usage")


def pick_adaptive(candidates: dict[str, Variant], band=USAGE_BAND) -> str:
    """The adaptive run whose validation usage lies in ``band`` (nearest its middle)."""
    middle = sum(band) / 2.0
    inside = {k: v for k, v in candidates.items() if band[0] <= v.val_usage <= band[1]}
    pool = inside or candidates
    return min(pool, key=lambda k: abs(pool[k].val_usage - middle))


def train_or_resume(cfg, run_dir: Path, init_from: Path | None = None, progress: bool = False):
    """:func:`vsvio.train.train`, continuing ``run_dir`` if an earlier call was cut short."""
    from vsvio.errors import TrainingError
    from vsvio.train import train

    if (run_dir / "last.pt").is_file():
        result = train(cfg, run_dir, resume=True, progress=progress)
    else:
        if run_dir.exists():
            shutil.rmtree(run_dir)  # started but killed before its first checkpoint
        result = train(cfg, run_dir, init_from=init_from, progress=progress)
    if result.interrupted:  # SIGINT/SIGTERM: stop the recipe, do not train the next run
        raise TrainingError(f"{run_dir}: interrupted; run the same command again to continue")
    return result


def train_variants(
    scale: DemoScale,
    data_root: Path,
    cache: Path,
    runs: Path,
    device: str = "cpu",
    flownet: str | None = None,
    progress: bool = False,
    timings: dict[str, float] | None = None,
) -> dict[str, Variant]:
    """Train adaptive (one run per λ, sharing a warm-up), full, random and regular.

    Args:
        flownet: encoder initialisation for every run (``train.flownet``), or ``None``.

    Returns:
        ``{"adaptive": …, "full": …, "random": …, "regular": …}`` plus ``adaptive-<λ>`` for
        every λ tried; the ``adaptive`` entry is the one :func:`pick_adaptive` chose.
    """
    timings = {} if timings is None else timings
    init = [f"train.flownet={flownet}"] if flownet else []

    def timed(name: str, cfg, init_from: Path | None = None):
        logger.info("training %s", name)
        t0 = time.perf_counter()
        result = train_or_resume(cfg, runs / name, init_from=init_from, progress=progress)
        timings[f"train {name}"] = time.perf_counter() - t0
        return result

    base = run_config(scale, data_root, cache, device, init)
    warmup_name = base.train.stages[0].name
    lambdas = scale.lambdas or (float(base.train.loss.usage_weight),)
    adaptive: dict[str, Variant] = {}
    first = None
    for lam in lambdas:
        name = f"adaptive-{lam:g}"
        cfg = run_config(scale, data_root, cache, device, [*init, f"train.loss.usage_weight={lam}"])
        warmup = None if first is None else runs / first / f"{warmup_name}.pt"
        result = timed(name, cfg, init_from=warmup)
        adaptive[name] = Variant(runs / name / "last.pt", "learned", lam, _last_val_usage(result))
        first = first or name
    chosen = pick_adaptive(adaptive)
    usage = adaptive[chosen].val_usage
    from vsvio.model.selection import matched_selections

    baselines = matched_selections(usage)
    random_sel, regular_sel = baselines["random"], baselines["regular"]
    warmup = runs / first / f"{warmup_name}.pt"
    variants = {"adaptive": adaptive[chosen], **adaptive}
    timed(
        "full",
        run_config(scale, data_root, cache, device, [*init, "train.selection_override=full"]),
    )
    variants["full"] = Variant(runs / "full" / "last.pt", "full")
    for name, selection in (("random", random_sel), ("regular", regular_sel)):
        cfg = run_config(
            scale, data_root, cache, device, [*init, *_fixed_after_warmup(base, selection)]
        )
        timed(name, cfg, init_from=warmup)
        variants[name] = Variant(runs / name / "last.pt", selection, val_usage=usage)
    return variants


def method_list(variants: dict[str, Variant], shipped: bool = False) -> list[tuple]:
    """The methods to evaluate: the four variants, IMU only and (optionally) the shipped
    models, with the baselines matched to the adaptive run's usage for Table 3."""
    usage = variants["adaptive"].val_usage
    target = {"method": "adaptive", "usage": usage}
    methods = [
        ("full", variants["full"].checkpoint, "full", None),
        ("adaptive", variants["adaptive"].checkpoint, "learned", None),
        ("random", variants["random"].checkpoint, variants["random"].selection, target),
        ("regular", variants["regular"].checkpoint, variants["regular"].selection, target),
        ("imu-only", variants["adaptive"].checkpoint, "imu-only", None),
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

    Returns:
        :class:`DemoResult`.
    """
    from vsvio.data.registry import build_dataset
    from vsvio.evaluate import evaluate_methods
    from vsvio.model.zoo import shipped_models

    scale_name = "quick" if quick else "standard"
    scale = SCALES[scale_name]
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
    marker = {"scale": scale_name, "config": asdict(scale), "from_scratch": from_scratch,
              "done": False}  # fmt: skip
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
    usage = variants["adaptive"].val_usage
    marker.update(done=True, timings=timings, usage_target=usage)
    atomic_write_text(out_dir / MARKER, json.dumps(marker, indent=2))
    return DemoResult(out_dir, out_dir / "report.md", results, timings, usage)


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
        f"with the learned policy (λ = {variants['adaptive'].usage_weight:g}). Its validation "
        f"usage was {usage:.1f} %.",
        "- **full**: vision on every frame, in every epoch.",
        f"- **random** (`{variants['random'].selection}`) and **regular** "
        f"(`{variants['regular'].selection}`): set to the adaptive run's validation usage; "
        "they share its warm-up, then train the joint and fine-tune epochs with that fixed "
        "selection.",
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
