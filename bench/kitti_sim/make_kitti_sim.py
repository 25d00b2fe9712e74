"""The accuracy benchmark on real KITTI motion: render, train, evaluate, commit.

A camera is rendered along the real KITTI ground-truth routes of 00 01 02 04 06 08 09 at
64×208, keeping each drive's real 100 Hz IMU (``vsvio simulate --trajectory … --imu …``).
The tiny preset trains on 00 01 02 04 08 from the shipped flow-pretrained encoder
(``sim-tiny-flownet``) with :func:`vsvio.recipes.variants.train_variants` (the code of the shipped
models' recipe, bench/sim_models/make_models.py): one warm-up, then the taught adaptive policy
at 20 % usage, full modality, and random and regular skipping at that usage, trained alike at
the budget the learning curves converged at, with 00 and 08 driven 1.5 times as fast as two
more training drives (:data:`FAST`; docs/generalization.md E41, E42). Everything
is evaluated on 06 and 09 with 10 seeds through ``vsvio evaluate``'s pipeline, and again on
06 and 09 rendered in new worlds (same motion, new world).

Run from the repository root (bench/kitti_sim/README.md says how long it takes)::

    python bench/kitti_sim/make_kitti_sim.py --work kitti_sim_work

Every step writes into ``--work`` and is skipped when its output is complete; a training run
resumes where it stopped, so an interrupted recipe is continued by running the same command
again. ``--commit`` (the default) then copies the weights (model only) into
``bench/kitti_sim/checkpoints/`` with ``manifest.json``, each run's ``config.yaml`` and
``train.log`` into ``bench/kitti_sim/runs/`` and the reports into ``bench/kitti_sim/results/``.
"""

from __future__ import annotations

import json
import logging
import re
import shutil
import time
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import typer

from vsvio.recipes.demo import PRETRAINED_ENCODER, method_list
from vsvio.recipes.schedules import schedule_overrides
from vsvio.recipes.variants import DemoScale, Variant, train_variants

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
KITTI = REPO.parent / "shared" / "data" / "kitti"  # ../shared/data/kitti from the repo root

TRAIN = ("00", "01", "02", "04", "08")
#: Training drives after the warm-up only: the town routes 00 and 08 driven 1.5 times as fast
#: (about 12 m/s on average, 17 at the 90th percentile), each in a world of its own, with a
#: synthesised IMU: (name, route, speed). They fill the 12-17 m/s that training lacked
#: (docs/generalization.md E39, E41).
FAST = (("20", "00", 1.5), ("28", "08", 1.5))
TEST = ("06", "09")
VAL = "90"  # the first 600 frames of 00's route in a world of its own (no test drive used)
SEED_BASE = 1200  # sequence NN renders its world from seed SEED_BASE + NN
NEW_WORLD_SEED_BASE = 1300  # the same test routes in new worlds
WORKERS = 2  # rendering processes; the files do not depend on it

SCALE = DemoScale(
    train=TRAIN,
    val=(VAL,),
    test=TEST,
    frames=0,  # every pose of each route
    test_frames=0,
    seeds=10,
    # The shipped models' schedule with the tiny preset's own warm-up of 4 epochs; after it
    # the converged budget (kitti-sim-converged.yaml) replaces the joint and fine-tune epochs.
    # Issue 21's taught policy, as the shipped models: one shared warm-up, then every variant
    # on burn-in windows (trained alike); the adaptive run aims at 20 % usage, the paper's
    # operating point, and random and regular are trained at that share. (Until 2026-12-17
    # the recipe swept λ from 3e-4 to 8e-3 and kept the one nearest 20 %; README, History.)
    train_overrides=(*schedule_overrides("kitti-sim"), *schedule_overrides("taught-policy")),
    after_warmup=(
        *schedule_overrides("burn-in"),
        *schedule_overrides("kitti-sim-converged"),
        f"data.train_sequences=[{','.join((*TRAIN, *(name for name, _, _ in FAST)))}]",
    ),
    # Full modality trained with the inertial feature on blind gaps only; the three
    # reduced-usage variants trained with the paper's fusion and switched after (E33/E34).
    full_overrides=schedule_overrides("inertial-on-blind-gaps"),
    reconfigure_reduced=schedule_overrides("inertial-on-blind-gaps"),
)
RESOLUTION = SCALE.resolution  # the shipped (tiny) encoder's size; costs in the README
NEW_WORLD_SEEDS = 5  # an extra check: fewer seeds keep its evaluation short


@dataclass(frozen=True)
class Render:
    """One ``vsvio simulate`` call: a KITTI route with its real IMU, rendered as ``name``."""

    root: str  # folder under --work
    stage: str  # "train" (training + validation), "test" or "new_world": when it is needed
    name: str
    route: str  # the KITTI sequence whose poses and IMU are used
    seed: int
    frames: int | None = None  # the first poses only; None: all of them
    speed: float = 1.0  # the route driven this many times as fast, with a synthesised IMU

    @property
    def real_imu(self) -> bool:
        """Whether the drive keeps its route's real IMU: a recorded IMU cannot be replayed
        faster, so a retimed drive's is synthesised."""
        return self.speed == 1.0

    def command(self, kitti: str = "KITTI", work: str = "WORK") -> str:
        """The equivalent command line (the README quotes these)."""
        frames = f" --frames {self.frames}" if self.frames else ""
        imu = f"--imu {kitti}/imus/{self.route}.mat" if self.real_imu else f"--speed {self.speed:g}"
        return (
            f"vsvio simulate {work}/{self.root} --trajectory {kitti}/poses/{self.route}.txt "
            f"{imu} --sequence-id {self.name} --seed {self.seed} "
            f"--resolution {RESOLUTION[0]}x{RESOLUTION[1]}{frames} --workers {WORKERS}"
        )


RENDERS = (
    *(Render("data", "train", s, s, SEED_BASE + int(s)) for s in TRAIN),
    *(
        Render("data", "train", name, route, SEED_BASE + int(name), speed=speed)
        for name, route, speed in FAST
    ),  # fmt: skip
    Render("data", "train", VAL, "00", SEED_BASE + int(VAL), frames=600),
    *(Render("data", "test", s, s, SEED_BASE + int(s)) for s in TEST),
    *(Render("data_new_world", "new_world", s, s, NEW_WORLD_SEED_BASE + int(s)) for s in TEST),
)

logger = logging.getLogger("vsvio.speed.kitti_sim")  # under "vsvio": its handler prints it


def render_stage(work: Path, kitti: Path, stage: str) -> None:
    """Every :data:`RENDERS` job of ``stage`` not yet complete (rendered only when needed)."""
    from vsvio.data.kitti import sequence_paths
    from vsvio.sim import simulate

    for job in (j for j in RENDERS if j.stage == stage):
        paths = sequence_paths(work / job.root, job.name)
        if paths["imu"].is_file() and paths["sequence"].is_dir():
            continue  # the IMU file is written last: the sequence is complete
        logger.info("rendering: %s", job.command(str(kitti), str(work)))
        simulate(
            work / job.root, names=[job.name], frames=job.frames, resolution=RESOLUTION,
            seed=job.seed, trajectory=kitti / "poses" / f"{job.route}.txt",
            imu=kitti / "imus" / f"{job.route}.mat" if job.real_imu else None,
            speed=job.speed, workers=WORKERS, force=True,
        )  # fmt: skip


def evaluate_variants(
    out: Path, root: Path, variants: dict[str, Variant], seeds: int, title: str
) -> dict:
    """Score every variant (each λ by name, the baselines, IMU only with both the kept and the
    full model) on the test drives under ``root`` into ``out``; kept when already complete."""
    methods = method_list(variants, sweep=True)
    # IMU only scored with the full model too: the adaptive one has learned to go without.
    methods.append(("imu-only-full", variants["full"].checkpoint, "imu-only", None))
    return evaluate_on_test(out, root, methods, seeds, title)


def evaluate_on_test(out: Path, root: Path, methods: list[tuple], seeds: int, title: str) -> dict:
    """Score ``methods`` (``(name, checkpoint, selection, matched_to)``) on the test drives
    under ``root`` into ``out``, without matched baselines; kept when already complete."""
    from vsvio.data.registry import build_dataset
    from vsvio.evaluate import evaluate_methods

    if (out / "results.json").is_file():
        return json.loads((out / "results.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    dataset = build_dataset("kitti", root, list(TEST))
    return evaluate_methods(methods, dataset, list(TEST), seeds, out, matched=False, title=title)


def usage_by_motion(eval_dir: Path, root: Path, results: dict) -> dict:
    """Each learned method's usage (%) in the bottom and top quartile of angular velocity
    and of speed, pooled over the test drives and seeds (what paper Fig. 6 shows)."""
    import numpy as np

    from vsvio.data.registry import build_dataset
    from vsvio.evaluate.figures import gap_angular_velocity, gap_speed
    from vsvio.evaluate.methods import is_adaptive, method_slug

    dataset = build_dataset("kitti", root, list(results["sequences"]))
    out = {}
    for name, method in results["methods"].items():
        if not is_adaptive(method["selection"]):
            continue
        used, omega, speed = [], [], []
        for seq in results["sequences"]:
            sequence = dataset.sequences[seq]
            w = gap_angular_velocity(sequence.imu)
            v = gap_speed(sequence.poses, sequence.timestamps)
            for seed in method["seeds"]:
                csv = eval_dir / "runs" / method_slug(name) / f"seed{seed}" / f"{seq}_decisions.csv"
                d = np.loadtxt(csv, delimiter=",", skiprows=1, usecols=1)
                # the first gap always uses vision: leave it out of the statistics
                used.append(d[1:])
                omega.append(w[1:])
                speed.append(v[1:])
        used, omega, speed = (np.concatenate(x) for x in (used, omega, speed))
        row = {}
        for key, q in (("angular_velocity", omega), ("speed", speed)):
            low, high = np.quantile(q, [0.25, 0.75])
            row[key] = {
                "bottom_quartile_usage": float(100 * used[q <= low].mean()),
                "top_quartile_usage": float(100 * used[q >= high].mean()),
                "correlation": float(np.corrcoef(used, q)[0, 1]),
            }
        out[name] = row
    return out


#: The issue's goals: full modality's t_rel on each test drive, and at the kept λ the ratio to
#: full (at most) and the gain over random and regular at matched usage (at least).
FULL_T_REL_MAX = 5.0
KEPT_VS_FULL_MAX = 1.1
GAIN_OVER_BASELINES_MIN = 0.15


def kept_method(results: dict) -> str:
    """The adaptive method the baselines were matched to (the λ nearest 20 %)."""
    return results["methods"]["random"]["matched_to"]["method"]


def goals(results: dict) -> list[dict]:
    """Each goal of the issue judged on ``results``: ``{"goal", "value", "met"}``."""
    methods = results["methods"]
    kept = kept_method(results)
    t_rel = {name: m["mean"]["t_rel"] for name, m in methods.items()}
    out = []
    for seq in results["sequences"]:
        value = methods["full"]["sequences"][seq]["t_rel"]["mean"]
        out.append({"goal": f"full t_rel <= {FULL_T_REL_MAX} % on {seq}",
                    "value": f"{value:.2f} %", "met": value <= FULL_T_REL_MAX})  # fmt: skip
    ratio = t_rel[kept] / t_rel["full"]
    out.append({"goal": f"{kept} t_rel <= {KEPT_VS_FULL_MAX}x full",
                "value": f"{ratio:.2f}x ({t_rel[kept]:.2f} % / {t_rel['full']:.2f} %)",
                "met": ratio <= KEPT_VS_FULL_MAX})  # fmt: skip
    for baseline in ("random", "regular"):
        gain = 1.0 - t_rel[kept] / t_rel[baseline]
        out.append({"goal": f"{kept} t_rel >= {GAIN_OVER_BASELINES_MIN:.0%} better than "
                    f"{baseline} ({methods[baseline]['selection']})",
                    "value": f"{gain:+.1%} ({t_rel[kept]:.2f} % vs {t_rel[baseline]:.2f} %)",
                    "met": gain >= GAIN_OVER_BASELINES_MIN})  # fmt: skip
    sweep = sorted(
        (float(n.removeprefix("adaptive-")), m["mean"]["usage"])
        for n, m in methods.items() if re.fullmatch(r"adaptive-[0-9.e+-]+", n)
    )  # fmt: skip
    if len(sweep) > 1:  # a λ sweep (the recipe before the taught policy)
        usages = [u for _, u in sweep]
        out.append({"goal": "usage strictly decreasing in lambda",
                    "value": ", ".join(f"{lam:g}: {u:.1f} %" for lam, u in sweep),
                    "met": all(a > b for a, b in pairwise(usages))})  # fmt: skip
    anatomy = methods[kept].get("anatomy")
    if anatomy:  # issue 21's goals on the policy's own behaviour (vsvio evaluate's anatomy)
        mean = anatomy["mean"]
        ratio, std_p, rho = mean["p_ratio"], mean["p_std"], mean["spearman_speed"]
        usage = methods[kept]["mean"]["usage"]
        out += [
            {"goal": f"{kept} usage in 15-25 %", "value": f"{usage:.1f} %",
             "met": 15.0 <= usage <= 25.0},
            {"goal": "integrate-and-fire: p after a used gap <= 0.5x p after a skipped one",
             "value": _maybe(ratio, "{:.2f}x"), "met": ratio is not None and ratio <= 0.5},
            {"goal": "std of p along a drive >= 0.05", "value": _maybe(std_p, "{:.3f}"),
             "met": std_p is not None and std_p >= 0.05},
            {"goal": "Spearman(p, speed) >= 0.2", "value": _maybe(rho, "{:+.2f}"),
             "met": rho is not None and rho >= 0.2},
        ]  # fmt: skip
    return out


def _maybe(value, fmt: str) -> str:
    return "n/a" if value is None else fmt.format(value)


def headline_markdown(results: dict, motion: dict) -> str:
    """The headline table (usage, t_rel per drive and mean, r_rel; ± = std over seeds), the
    goals and the usage by motion quartile, as Markdown."""
    seqs = results["sequences"]

    def cell(stats: dict, digits: int = 2) -> str:
        return f"{stats['mean']:.{digits}f} ± {stats['std']:.{digits}f}"

    head = ["method", "selection", "usage %", *[f"t_rel {s} %" for s in seqs], "t_rel mean %",
            "r_rel mean °/100m"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, m in results["methods"].items():
        per = [cell(m["sequences"][s]["t_rel"]) for s in seqs]
        mean = {k: {"mean": m["mean"][k], "std": m["std"][k]} for k in ("usage", "t_rel", "r_rel")}
        lines.append("| " + " | ".join([f"`{name}`", f"`{m['selection']}`",
                     cell(mean["usage"], 1), *per, cell(mean["t_rel"]),
                     cell(mean["r_rel"])]) + " |")  # fmt: skip
    lines += ["", "| goal | measured | met |", "|---|---|---|"]
    for g in goals(results):
        lines.append(f"| {g['goal']} | {g['value']} | {'yes' if g['met'] else '**no**'} |")
    lines += ["", "| method | usage % in the lowest / highest quartile of angular velocity | "
              "of speed |", "|---|---|---|"]  # fmt: skip
    for name, row in motion.items():
        w, v = row["angular_velocity"], row["speed"]
        lines.append(f"| `{name}` | {w['bottom_quartile_usage']:.1f} / "
                     f"{w['top_quartile_usage']:.1f} | {v['bottom_quartile_usage']:.1f} / "
                     f"{v['top_quartile_usage']:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _commit(work: Path, variants: dict[str, Variant], results: dict) -> None:
    """Weights (no optimiser), manifest, runs' config.yaml/train.log and the reports."""
    from vsvio.model import load_checkpoint, save_checkpoint

    ckpt_dir = HERE / "checkpoints"
    ckpt_dir.mkdir(exist_ok=True)
    kept = variants["adaptive"].checkpoint
    names = [n for n in variants if n.startswith("adaptive-")] + ["full", "random", "regular"]
    manifest = {}
    for name in names:
        variant = variants[name]
        model, _ = load_checkpoint(variant.checkpoint)
        save_checkpoint(ckpt_dir / f"{name}.pt", model, meta={
            "recipe": "bench/kitti_sim/make_kitti_sim.py", "trained_on": f"KITTI routes "
            f"{' '.join(TRAIN)} rendered at {RESOLUTION[0]}x{RESOLUTION[1]}, real IMU",
            "usage_weight": variant.usage_weight, "selection": variant.selection})  # fmt: skip
        mean = results["methods"][name]["mean"]
        manifest[name] = {
            "file": f"{name}.pt",
            "selection": variant.selection,
            "lambda": variant.usage_weight,
            "kept": variant.checkpoint == kept,
            "usage": mean["usage"], "t_rel": mean["t_rel"], "r_rel": mean["r_rel"],
        }  # fmt: skip
        target = HERE / "runs" / name
        target.mkdir(parents=True, exist_ok=True)
        for file in ("config.yaml", "train.log"):
            shutil.copy(variant.checkpoint.parent / file, target / file)
    for warmup in ("warmup", "warmup-full"):  # the warm-up(s) the variants continue from
        if (work / "runs" / warmup).is_dir():
            (HERE / "runs" / warmup).mkdir(parents=True, exist_ok=True)
            for file in ("config.yaml", "train.log"):
                shutil.copy(work / "runs" / warmup / file, HERE / "runs" / warmup / file)
    text = json.dumps({"models": manifest}, indent=2) + "\n"
    (ckpt_dir / "manifest.json").write_text(text)
    for src, dst in (("eval", "results"), ("eval_new_world", "results/new_world")):
        if not (work / src / "results.json").is_file():
            continue
        (HERE / dst).mkdir(parents=True, exist_ok=True)
        for file in ("results.json", "results.csv", "report.md", "motion.json", "headline.md"):
            if (work / src / file).is_file():
                shutil.copy(work / src / file, HERE / dst / file)
        if (work / src / "plots").is_dir():  # none left from an earlier run's methods
            shutil.rmtree(HERE / dst / "plots", ignore_errors=True)
            shutil.copytree(work / src / "plots", HERE / dst / "plots")
    shutil.copy(work / "timings.json", HERE / "results" / "timings.json")


def main(
    work: Path = typer.Option(Path("kitti_sim_work"), "--work", help="Working folder."),
    kitti: Path = typer.Option(KITTI, "--kitti", help="KITTI poses/ and imus/ folder."),
    commit: bool = typer.Option(True, "--commit/--no-commit", help="Copy results into bench/."),
    only: str = typer.Option(
        "",
        "--only",
        help="Train just these variants (comma-separated: adaptive, full, random, regular) "
        "and stop, so that two processes can share the runs; the command without it then "
        "finds them complete, and evaluates.",
    ),
) -> None:
    """Render along the real KITTI routes, train the variants, evaluate, commit the results."""
    import torch

    from vsvio.atomic import atomic_write_text
    from vsvio.logs import setup_logging

    # One thread for evaluation too (training sets its own): the machine's two cores are
    # shared, and the small per-frame ops only wait on a second busy core.
    torch.set_num_threads(1)
    setup_logging()
    work.mkdir(parents=True, exist_ok=True)
    timings_path = work / "timings.json"
    timings: dict[str, float] = {}

    def add(name: str, seconds: float) -> None:
        """Wall-clock seconds of a step, summed over interrupted and resumed invocations
        and over the processes of ``--only``: the file is read again before each write."""
        nonlocal timings
        timings = json.loads(timings_path.read_text()) if timings_path.is_file() else {}
        timings[name] = timings.get(name, 0.0) + seconds
        atomic_write_text(timings_path, json.dumps(timings, indent=2) + "\n")

    def step(name: str, t0: float) -> None:
        add(name, time.perf_counter() - t0)

    t0 = time.perf_counter()
    render_stage(work, kitti, "train")
    step("render train", t0)
    t0 = time.perf_counter()
    spent: dict[str, float] = {}
    try:
        variants = train_variants(
            SCALE, work / "data", work / "cache", work / "runs", flownet=PRETRAINED_ENCODER,
            timings=spent, only=[v for v in only.split(",") if v] or None,
        )  # fmt: skip
    finally:
        for name, seconds in spent.items():
            add(name, seconds)
        step("train (all)", t0)
    if only:
        logger.info("trained %s; the command without --only evaluates", ", ".join(variants))
        return
    for stage, root, out, seeds, title in (
        ("test", "data", "eval", SCALE.seeds,
         "KITTI motion, rendered camera: test drives 06 and 09"),
        ("new_world", "data_new_world", "eval_new_world", NEW_WORLD_SEEDS,
         "KITTI motion, rendered camera: 06 and 09 in new worlds"),
    ):  # fmt: skip
        t0 = time.perf_counter()
        render_stage(work, kitti, stage)
        step(f"render {stage}", t0)
        t0 = time.perf_counter()
        results = evaluate_variants(work / out, work / root, variants, seeds, title)
        motion = usage_by_motion(work / out, work / root, results)
        (work / out / "motion.json").write_text(json.dumps(motion, indent=2) + "\n")
        (work / out / "headline.md").write_text(headline_markdown(results, motion))
        step(f"evaluate {out}", t0)
        if commit:  # after each evaluation, so that the main results land first
            _commit(work, variants, json.loads((work / "eval" / "results.json").read_text()))
    logger.info("done: %s", json.dumps(timings))


if __name__ == "__main__":
    typer.run(main)
