"""The four trained variants of the comparison, as the demo and the shipped-model recipe make them.

Adaptive (one run per λ, sharing a warm-up; the one whose validation usage lands in
:data:`USAGE_BAND` is kept), full modality, and random and regular skipping at the adaptive
run's usage (:func:`vsvio.model.selection.matched_selections`), sharing its warm-up. Every
run is a plain :func:`vsvio.train.train` of the tiny preset on a :class:`DemoScale`'s drives.

A scale with ``after_warmup`` overrides (the shipped models': burn-in windows) trains the
warm-up once as its own run, and every variant, full modality included, continues from it
with those overrides: the four are then trained alike after the warm-up. Under the taught
policy (``train.loss.policy_target=gain``) the adaptive variant is one run at
``train.loss.target_usage``, the usage the baselines are trained at; λ plays no part.

Two fields let a scale give full modality and the reduced-usage variants the fusion each does
best with (docs/generalization.md E33/E34): ``full_overrides`` train the full-modality run
(and, under a shared warm-up, a warm-up of its own) differently, and ``reconfigure_reduced``
sets weightless model options on adaptive, random and regular after training
(:mod:`vsvio.model.reconfigure`), so that those three stay trained alike.
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Collection
from dataclasses import dataclass, field, replace
from pathlib import Path

from vsvio.errors import DemoError

logger = logging.getLogger(__name__)

#: The trained variants, in the order :func:`train_variants` trains them.
VARIANTS = ("adaptive", "full", "random", "regular")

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
        after_warmup: overrides of every run after the shared warm-up run (see the module
            docstring); empty: the warm-up is the first adaptive run's own first stage.
        full_overrides: overrides of the full-modality run only. With ``after_warmup`` it
            continues from a warm-up trained with them too (``warmup-full``), so that they
            hold from its first step.
        reconfigure_reduced: model options (``model.X=Y``, options without weights) set on
            every reduced-usage variant after its training; its checkpoint is then
            ``<run>/reconfigured.pt`` beside ``last.pt``.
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
    after_warmup: tuple[str, ...] = field(default_factory=tuple)
    full_overrides: tuple[str, ...] = field(default_factory=tuple)
    reconfigure_reduced: tuple[str, ...] = field(default_factory=tuple)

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
    only: Collection[str] | None = None,
) -> dict[str, Variant]:
    """Train adaptive (one run per λ, or one taught run), full, random and regular.

    Args:
        flownet: encoder initialisation for every run (``train.flownet``), or ``None`` for
            random weights.
        only: train just these of :data:`VARIANTS` (and the warm-ups they continue from),
            so that the runs of a long recipe can be spread over processes; a later call
            without it finds them complete. Under λ the baselines need the adaptive runs'
            usage, and without a shared warm-up they continue from the first adaptive
            run's: there ``random`` and ``regular`` need ``adaptive`` in the same call.

    Returns:
        ``{"adaptive": …, "full": …, "random": …, "regular": …}`` plus ``adaptive-<λ>``
        (``adaptive-u<target usage>`` under the teacher) for every adaptive run; the
        ``adaptive`` entry is the one :func:`pick_adaptive` chose. With ``only``, just the
        variants trained.
    """
    from vsvio.train.stages import inference_selection

    wanted = set(VARIANTS if only is None else only)
    if unknown := wanted - set(VARIANTS):
        raise DemoError(f"no variant {sorted(unknown)}: choose from {', '.join(VARIANTS)}")
    timings = {} if timings is None else timings
    init = [f"train.flownet={flownet or 'null'}"]  # null: from scratch, whatever the preset

    def timed(name: str, cfg, init_from: Path | None = None):
        logger.info("training %s", name)
        t0 = time.perf_counter()
        result = train_or_resume(cfg, runs / name, init_from=init_from, progress=progress)
        timings[f"train {name}"] = time.perf_counter() - t0
        return result

    def config(*extra):
        return run_config(scale, data_root, cache, device, [*init, *extra])

    base = config()
    warmup_name = base.train.stages[0].name
    taught = base.train.loss.policy_target is not None
    shared = bool(scale.after_warmup)
    warmup_only = [f"train.stages.{s.name}.epochs=0" for s in base.train.stages[1:]]
    warmup: Path | None = None
    # Under λ the baselines are trained at the adaptive runs' usage, and without a shared
    # warm-up they continue from the first adaptive run's: either way they need it.
    if wanted & {"random", "regular"} and "adaptive" not in wanted and not (taught and shared):
        raise DemoError("random and regular need the adaptive run here: train adaptive too")
    if shared and (wanted & {"adaptive", "random", "regular"} or not scale.full_overrides):
        timed("warmup", config(*warmup_only))  # the warm-up alone, as its own run
        warmup = runs / "warmup" / f"{warmup_name}.pt"
    later = scale.after_warmup
    if "adaptive" not in wanted:
        runs_to_try = {}
    elif taught:
        runs_to_try = {f"adaptive-u{base.train.loss.target_usage:g}": ()}
    else:
        lambdas = scale.lambdas or (float(base.train.loss.usage_weight),)
        runs_to_try = {f"adaptive-{lam:g}": (f"train.loss.usage_weight={lam}",) for lam in lambdas}
    adaptive: dict[str, Variant] = {}
    for name, extra in runs_to_try.items():
        cfg = config(*later, *extra)
        result = timed(name, cfg, init_from=warmup)
        lam = None if taught else float(cfg.train.loss.usage_weight)
        adaptive[name] = Variant(
            runs / name / "last.pt", inference_selection(cfg.train), lam, _last_val_usage(result)
        )
        if warmup is None:  # the later λ runs share the first one's warm-up
            warmup = runs / name / f"{warmup_name}.pt"
    variants: dict[str, Variant] = {}
    if adaptive:
        chosen = pick_adaptive(adaptive, scale.usage_band)
        variants = {"adaptive": adaptive[chosen], **adaptive}
    # The taught run is trained for its target share, and one validation drive's usage
    # strays from it (29 % at a 20 % target on the shipped models' 250 frames): the
    # baselines are trained at the target; a λ run's usage is only known from validation.
    from vsvio.model.selection import matched_selections

    if taught:
        usage = 100.0 * base.train.loss.target_usage
    else:  # the check above: adaptive was trained whenever a baseline is wanted
        usage = adaptive[chosen].val_usage if adaptive else None
    baselines = matched_selections(usage) if usage is not None else {}
    own = scale.full_overrides
    if "full" in wanted:
        if shared:  # trained alike: from the same warm-up, on the same windows
            full_warmup = warmup
            if own:
                timed("warmup-full", config(*warmup_only, *own))
                full_warmup = runs / "warmup-full" / f"{warmup_name}.pt"
            cfg = config(*later, *fixed_after_warmup(base, "full"), *own)
            timed("full", cfg, init_from=full_warmup)
        else:
            timed("full", config("train.selection_override=full", *own))
        variants["full"] = Variant(runs / "full" / "last.pt", "full")
    for name in ("random", "regular"):
        if name not in wanted:
            continue
        selection = baselines[name]
        timed(name, config(*later, *fixed_after_warmup(base, selection)), init_from=warmup)
        variants[name] = Variant(runs / name / "last.pt", selection, val_usage=usage)
    if scale.reconfigure_reduced:
        variants = reconfigured(variants, list(scale.reconfigure_reduced))
    return variants


def reconfigured(variants: dict[str, Variant], overrides: list[str]) -> dict[str, Variant]:
    """``variants`` with every one but full modality switched to ``overrides`` (model
    options without weights) in ``<run>/reconfigured.pt``, rewritten when ``last.pt`` is
    newer (a run trained further)."""
    from vsvio.model.reconfigure import reconfigure_checkpoint

    out = {}
    for name, variant in variants.items():
        if name == "full":
            out[name] = variant
            continue
        target = variant.checkpoint.with_name("reconfigured.pt")
        # "adaptive" is also an "adaptive-…" entry: the second finds the file up to date
        if not target.is_file() or target.stat().st_mtime < variant.checkpoint.stat().st_mtime:
            target.unlink(missing_ok=True)
            reconfigure_checkpoint(variant.checkpoint, target, overrides)
        out[name] = replace(variant, checkpoint=target)
    return out
