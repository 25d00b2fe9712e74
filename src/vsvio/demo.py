"""``vsvio demo``: the whole method on the built-in simulator, end to end, on a laptop CPU.

The recipe reads like the paper's experiment section:

1. simulate a small KITTI-layout dataset (train, validation and test drives);
2. train the tiny preset four ways: the adaptive policy (warm-up, joint, fine-tune), full
   modality, and random and regular skipping at the adaptive run's visual usage. The
   baselines that skip share the adaptive run's warm-up (random 50 %, policy frozen), the
   only part of the recipe they have in common, then train the joint and fine-tune epochs
   with their own fixed selection. Full modality trains with vision in every epoch;
3. evaluate every method, plus IMU only, on the test drives over several seeds;
4. write ``report.md`` with the paper's tables and plots.

Every step is plain library calls (simulate, train, evaluate); this module only chooses the
sizes and wires the runs together.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from vsvio.atomic import atomic_write_text
from vsvio.errors import VSVIOError

logger = logging.getLogger(__name__)

MARKER = "demo.json"  # written last; marks a folder as a finished (or started) demo


@dataclass(frozen=True)
class DemoScale:
    """How big the demo is. ``standard`` fits 15 minutes on 2 CPU cores, ``quick`` 3."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]
    frames: int  # per training and validation drive, 10 Hz
    test_frames: int  # per test drive: long enough for KITTI's 100 m segments
    resolution: tuple[int, int]
    seeds: int
    train_overrides: tuple[str, ...] = field(default_factory=tuple)


SCALES: dict[str, DemoScale] = {
    # Many short drives rather than a few long ones: each drive has its own procedural
    # world, and the visual encoder generalises with the number of worlds it has seen
    # (measured: 16 drives of 250 frames gave a validation t_rel of about 30 %, against
    # about 40 % for 8 drives of 400 frames).
    "standard": DemoScale(
        train=tuple(f"{i:02d}" for i in range(16)),
        val=("16",),
        test=("17", "18"),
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
class DemoResult:
    """Where the demo put things, and how long each phase took (seconds)."""

    out_dir: Path
    report: Path
    results: dict
    timings: dict[str, float]
    usage_target: float


def _prepare_out_dir(out_dir: Path, force: bool) -> None:
    if out_dir.exists() and any(out_dir.iterdir()):
        if not force:
            raise VSVIOError(
                f"{out_dir}: folder exists and is not empty; use --force to replace a "
                "previous demo, or choose another --out"
            )
        if not (out_dir / MARKER).exists():
            raise VSVIOError(
                f"{out_dir}: not a vsvio demo folder (no {MARKER}); refusing to delete it"
            )
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)


def _run_config(scale: DemoScale, data_root: Path, cache: Path, device: str, extra=()):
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
    raise VSVIOError("the adaptive run reported no validation usage")


def run_demo(
    out_dir: str | Path = "demo_out",
    quick: bool = False,
    force: bool = False,
    device: str = "cpu",
    progress: bool = False,
) -> DemoResult:
    """Simulate, train, evaluate and report; see the module docstring.

    Args:
        out_dir: the demo folder: ``data/``, ``train/RUN/``, ``runs/``, ``plots/``,
            ``report.md``, ``results.{json,csv}`` and ``demo.json``.
        quick: toy scale (about a minute) that exercises the same path.
        force: replace a previous demo in ``out_dir``.
        device: torch device for training and evaluation.
        progress: rich progress bars.

    Returns:
        :class:`DemoResult`.
    """
    from vsvio.data.registry import build_dataset
    from vsvio.data.sim import simulate
    from vsvio.evaluate import evaluate_methods
    from vsvio.train import train

    scale = SCALES["quick" if quick else "standard"]
    out_dir = Path(out_dir)
    _prepare_out_dir(out_dir, force)
    marker = {"scale": "quick" if quick else "standard", "config": asdict(scale), "done": False}
    atomic_write_text(out_dir / MARKER, json.dumps(marker, indent=2))
    timings: dict[str, float] = {}
    data_root, cache, runs = out_dir / "data", out_dir / "cache", out_dir / "train"

    start = time.perf_counter()
    # Drive i of a simulate() call draws its route and world from (seed, i), so the test
    # drives use another seed: they must not repeat a training world. workers=None renders
    # in one process per core (the files do not depend on it).
    for names, frames, seed in (
        ([*scale.train, *scale.val], scale.frames, 0),
        (list(scale.test), scale.test_frames, 1),
    ):
        simulate(
            data_root, names=names, frames=frames, resolution=scale.resolution, seed=seed,
            progress=progress, workers=None,
        )  # fmt: skip
    timings["simulate"] = time.perf_counter() - start

    def timed_train(name: str, cfg, init_from: Path | None = None):
        logger.info("training %s", name)
        t0 = time.perf_counter()
        result = train(cfg, runs / name, init_from=init_from, progress=progress)
        timings[f"train {name}"] = time.perf_counter() - t0
        return result

    base = _run_config(scale, data_root, cache, device)
    adaptive = timed_train("adaptive", base)
    usage = _last_val_usage(adaptive)
    fraction = min(1.0, max(0.01, usage / 100.0))
    random_sel = f"random:{fraction:.3f}"
    regular_sel = f"regular:{max(1, round(1.0 / fraction))}"
    warmup = runs / "adaptive" / f"{base.train.stages[0].name}.pt"
    full_cfg = _run_config(scale, data_root, cache, device, ["train.selection_override=full"])
    timed_train("full", full_cfg)
    for name, selection in (("random", random_sel), ("regular", regular_sel)):
        cfg = _run_config(scale, data_root, cache, device, _fixed_after_warmup(base, selection))
        timed_train(name, cfg, init_from=warmup)

    t0 = time.perf_counter()
    target = {"method": "adaptive", "usage": usage}
    methods = [
        ("full", runs / "full" / "last.pt", "full", None),
        ("adaptive", runs / "adaptive" / "last.pt", "learned", None),
        ("random", runs / "random" / "last.pt", random_sel, target),
        ("regular", runs / "regular" / "last.pt", regular_sel, target),
        ("imu-only", runs / "adaptive" / "last.pt", "imu-only", None),
    ]
    dataset = build_dataset("kitti", data_root, list(scale.test))
    notes = _notes(scale, usage, random_sel, regular_sel, timings)
    results = evaluate_methods(
        methods, dataset, list(scale.test), scale.seeds, out_dir, device=device,
        progress=progress, matched=False, title="vsvio demo report", notes=notes,
    )  # fmt: skip
    timings["evaluate"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    marker.update(done=True, timings=timings, usage_target=usage)
    atomic_write_text(out_dir / MARKER, json.dumps(marker, indent=2))
    return DemoResult(out_dir, out_dir / "report.md", results, timings, usage)


def _notes(scale, usage, random_sel, regular_sel, timings) -> list[str]:
    train_time = sum(v for k, v in timings.items() if k.startswith("train "))
    return [
        "This report was made by `vsvio demo` on the built-in simulator "
        f"({len(scale.train)} training and {len(scale.val)} validation drives of "
        f"{scale.frames} frames, {len(scale.test)} test drives of {scale.test_frames} frames "
        f"in worlds of their own, at {scale.resolution[0]}×{scale.resolution[1]}),"
        " with the `tiny` preset on this machine's CPU. It shows the method working end to "
        "end; the absolute numbers are those of a 0.5 M-parameter model trained for minutes, "
        "not the paper's.",
        "",
        f"- **adaptive**: warm-up (`random:0.5`, policy frozen), then joint and fine-tune "
        f"with the learned policy. Its validation usage was {usage:.1f} %.",
        "- **full**: vision on every frame, in every epoch.",
        f"- **random** (`{random_sel}`) and **regular** (`{regular_sel}`): set to the "
        "adaptive run's validation usage; they share its warm-up, then train the joint and "
        "fine-tune epochs with that fixed selection.",
        "- **imu-only**: the adaptive checkpoint with vision only on the first frame.",
        "- training: the `tiny` preset"
        + (f" with `{' '.join(scale.train_overrides)}`" if scale.train_overrides else "")
        + "; every run folder under `train/` holds its `config.yaml` and `train.log`.",
        f"- time: simulation {timings.get('simulate', 0):.0f} s, training "
        f"{train_time:.0f} s in all.",
    ]
