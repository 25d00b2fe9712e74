"""The four trained variants of the comparison, as the demo and the shipped-model recipe make them.

Adaptive (one run per λ, sharing a warm-up; the one whose validation usage lands in
:data:`USAGE_BAND` is kept), full modality, and random and regular skipping at the adaptive
run's usage (:func:`vsvio.model.selection.matched_selections`), sharing its warm-up. Every
run is a plain :func:`vsvio.train.train` of the tiny preset on a :class:`DemoScale`'s drives.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from vsvio.errors import DemoError

logger = logging.getLogger(__name__)

#: The visual usage the adaptive variant aims for (the paper's ~20 %; issue band 15–35 %).
USAGE_BAND = (15.0, 35.0)


@dataclass(frozen=True)
class DemoScale:
    """How big a run of the recipe is. ``standard`` fits 15 minutes on 2 CPU cores.

    Attributes:
        train_overrides: ``--set`` overrides of every run, the scale's training schedule
            (:func:`vsvio.recipes.schedules.schedule_overrides` of the one the recipe names).
        lambdas: usage penalties to try for the adaptive variant; they share one warm-up,
            and the one whose validation usage lands in :data:`USAGE_BAND` (or nearest to its
            middle) is kept. Empty: the preset's λ only.
        usage_band: the band (and, by its middle, the target) of that choice, in %.
    """

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]
    frames: int  # per training and validation drive, 10 Hz
    test_frames: int  # per test drive: long enough for KITTI's 100 m segments
    seeds: int
    train_overrides: tuple[str, ...] = field(default_factory=tuple)
    lambdas: tuple[float, ...] = field(default_factory=tuple)
    train_seed: int = 0  # simulator seed of the training and validation drives
    test_seed: int = 1  # simulator seed of the test drives: worlds of their own
    usage_band: tuple[float, float] = USAGE_BAND  # the kept λ's validation usage (%)

    @property
    def resolution(self) -> tuple[int, int]:
        """``(H, W)`` of the simulated frames: the tiny preset's input size, which every
        variant trains at, so that the frames reach the model unresized."""
        from vsvio.model.config import preset_config

        return preset_config("tiny").image_size


@dataclass
class Variant:
    """One trained variant: what to evaluate and how it was made."""

    checkpoint: Path
    selection: str
    usage_weight: float | None = None  # λ, for the adaptive variants
    val_usage: float | None = None  # % on the validation drives at the end of training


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


def fixed_after_warmup(cfg, selection: str) -> list[str]:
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
        flownet: encoder initialisation for every run (``train.flownet``), or ``None`` for
            random weights.

    Returns:
        ``{"adaptive": …, "full": …, "random": …, "regular": …}`` plus ``adaptive-<λ>`` for
        every λ tried; the ``adaptive`` entry is the one :func:`pick_adaptive` chose.
    """
    timings = {} if timings is None else timings
    init = [f"train.flownet={flownet or 'null'}"]  # null: from scratch, whatever the preset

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
    chosen = pick_adaptive(adaptive, scale.usage_band)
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
            scale, data_root, cache, device, [*init, *fixed_after_warmup(base, selection)]
        )
        timed(name, cfg, init_from=warmup)
        variants[name] = Variant(runs / name / "last.pt", selection, val_usage=usage)
    return variants
