"""Tests for vsvio.evaluate and the ``vsvio run`` / ``vsvio evaluate`` commands.

The fixtures write a small KITTI-layout dataset (moving random texture, a curved drive with
matching gyro) and train a tiny model for a few optimiser steps, so every number in the
report comes from a real streaming run.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from helpers.flops import TINY_ENCODER_FLOPS
from vsvio.cli import main
from vsvio.errors import EvaluationError
from vsvio.evaluate import (
    evaluate_methods,
    is_deterministic,
    load_dataset,
    normalize_methods,
    parse_method,
    run_gflops,
    run_sequence,
)
from vsvio.evaluate.figures import choose_segments, gap_angular_velocity, gap_speed
from vsvio.geometry import accumulate

FRAMES = {"00": 80, "01": 30}
SIZE = (64, 208)  # the tiny preset's input size, so resizing is the identity


def _drive(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera poses (x right, y down, z forward), IMU and times of a curving 10 Hz drive."""
    dt = 0.1
    speed = 14.5 + 1.0 * np.sin(np.arange(n) / 15.0)  # m/s, inside the paper's speed bins
    yaw_rate = 0.35 * np.sin(np.arange(n) / 9.0)  # rad/s, spans the angular bins
    yaw = np.concatenate([[0.0], np.cumsum(yaw_rate[:-1] * dt)])
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    for k in range(n):
        c, s = np.cos(yaw[k]), np.sin(yaw[k])
        poses[k, :3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]  # about the camera's y axis
    step = (speed[:-1] * dt)[:, None] * np.stack([np.sin(yaw[:-1]), 0 * yaw[:-1],
                                                  np.cos(yaw[:-1])], 1)  # fmt: skip
    poses[1:, :3, 3] = np.cumsum(step, axis=0)
    samples = 10 * (n - 1) + 1
    imu = np.zeros((samples, 6))
    imu[:, 2] = 9.81
    imu[:, 0] = rng.normal(0, 0.1, samples)
    imu[:, 5] = np.interp(np.arange(samples) / 10.0, np.arange(n), yaw_rate)
    return poses, imu, np.arange(n) * dt


def _images(n: int, rng: np.random.Generator) -> list[np.ndarray]:
    texture = rng.integers(0, 256, (SIZE[0], SIZE[1] + 3 * n, 3), dtype=np.uint8)
    return [texture[:, 3 * k : 3 * k + SIZE[1]].copy() for k in range(n)]


@pytest.fixture(scope="module")
def kitti_root(tmp_path_factory) -> Path:
    from vsvio.sim.writer import write_sequence

    root = tmp_path_factory.mktemp("kitti")
    rng = np.random.default_rng(0)
    calib = {f"P{i}": np.hstack([np.eye(3), np.zeros((3, 1))]) for i in range(4)}
    calib["Tr"] = np.hstack([np.eye(3), np.zeros((3, 1))])
    for name, n in FRAMES.items():
        poses, imu, times = _drive(n, rng)
        write_sequence(root, name, _images(n, rng), poses, imu, times, calib)
    return root


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, kitti_root) -> Path:
    """A tiny model trained for a few steps on sequence 00 with a plain Adam loop."""
    from vsvio.data.preprocess import normalize, resize_uint8
    from vsvio.model import build_model, save_checkpoint

    torch.manual_seed(0)
    model = build_model("tiny")
    sequence = load_dataset("kitti", kitti_root, ["00"]).sequences["00"]
    frames = torch.stack([normalize(resize_uint8(sequence.load_image(i), SIZE)) for i in range(11)])
    images = frames[None]
    imu = torch.as_tensor(sequence.imu[:101], dtype=torch.float32)[None]
    target = torch.as_tensor(sequence.relative_poses()[:10], dtype=torch.float32)[None]
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    model.train()
    losses = []
    for _ in range(4):
        out = model(images, imu, selection="learned")
        loss = 100 * torch.mean((out.poses[..., :3] - target[..., :3]) ** 2) + torch.mean(
            (out.poses[..., 3:] - target[..., 3:]) ** 2
        )
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0]
    with torch.no_grad():  # an undecided policy (p near 0.5): usage well below the 67 % from
        model.policy.net[-1].weight.mul_(0.1)  # which regular:1 is full vision and the matched
        model.policy.net[-1].bias.zero_()  # regular baseline is skipped
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, model.eval(), meta={"steps": 4})
    return path


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory, kitti_root, checkpoint):
    """``vsvio evaluate --json`` with the four methods of the issue, two seeds."""
    out = tmp_path_factory.mktemp("eval")
    argv = ["evaluate", "--data", str(kitti_root), "--sequences", "00,01", "--seeds", "2",
            "--out", str(out), "--json"]  # fmt: skip
    for name, sel in (("learned", "learned"), ("full", "full"), ("random", "random:0.3"),
                      ("imu", "imu-only")):  # fmt: skip
        argv += ["--method", f"{name}={checkpoint}:{sel}"]
    return out, argv


def _run_cli(argv, capsys) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def evaluated(evaluation):
    out, argv = evaluation
    from contextlib import redirect_stdout
    from io import StringIO

    buf = StringIO()
    with redirect_stdout(buf):
        code = main(argv)
    assert code == 0
    return out, json.loads(buf.getvalue())


# --- methods -------------------------------------------------------------------------


def test_parse_method_splits_the_selection_off_where_it_parses():
    assert parse_method("a=x.pt") == ("a", Path("x.pt"), None)  # None: the checkpoint's own
    assert parse_method("a=x.pt:full") == ("a", Path("x.pt"), "full")
    assert parse_method("a = x.pt:learned:0.5") == ("a", Path("x.pt"), "learned:0.5")
    assert parse_method("a=x.pt:learned:fire:1.1") == ("a", Path("x.pt"), "learned:fire:1.1")
    assert parse_method("b=C:/runs/x.pt:regular:5") == ("b", Path("C:/runs/x.pt"), "regular:5")
    assert parse_method("c=weird:name.pt") == ("c", Path("weird:name.pt"), None)
    for bad in ("no-equals", "=x.pt", "a=", "a=:full"):
        with pytest.raises(EvaluationError):
            parse_method(bad)


def test_normalize_methods_checks_files_and_selections(tmp_path):
    ckpt = tmp_path / "m.pt"
    ckpt.write_bytes(b"x")
    out = normalize_methods([f"a={ckpt}", ("b", ckpt, "random:0.5")])
    assert out == {"a": (ckpt, "learned", None), "b": (ckpt, "random:0.5", None)}
    assert normalize_methods({"c": ckpt}) == {"c": (ckpt, "learned", None)}
    target = {"method": "a", "usage": 20.0}
    assert normalize_methods([("d", ckpt, "regular:5", target)])["d"] == (ckpt, "regular:5", target)
    with pytest.raises(EvaluationError, match="missing.pt: checkpoint file not found"):
        normalize_methods([f"a={tmp_path / 'missing.pt'}"])
    with pytest.raises(EvaluationError, match=r"is a folder, not a checkpoint file; it holds m.pt"):
        normalize_methods([f"a={tmp_path}"])
    with pytest.raises(EvaluationError, match=r"unknown selection 'regualr:5'; did you mean 'reg"):
        normalize_methods([f"a={ckpt}:regualr:5"])  # the typo is blamed, not the checkpoint
    with pytest.raises(EvaluationError, match="unknown selection"):
        normalize_methods({"a": (ckpt, "sometimes")})
    with pytest.raises(EvaluationError, match="twice"):
        normalize_methods([f"a={ckpt}", f"a={ckpt}:full"])
    with pytest.raises(EvaluationError, match="no methods"):
        normalize_methods([])


def test_deterministic_selections():
    assert all(map(is_deterministic, ["full", "imu-only", "regular:3", "learned:0.5"]))
    assert not any(map(is_deterministic, ["learned", "random:0.3"]))


def test_gap_quantities_and_segments():
    imu = np.zeros((21, 6))
    imu[:11, 5] = 0.3
    imu[10:, 4] = -0.4
    # Sample 10 belongs to both gaps; its norm is 0.5.
    assert np.allclose(gap_angular_velocity(imu), [3.5 / 11, 4.5 / 11])
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[:, 2, 3] = [0.0, 1.0, 3.0]
    assert np.allclose(gap_speed(poses, np.array([0.0, 0.1, 0.2])), [10.0, 20.0])
    omega = np.zeros(400)
    omega[250:300] = 1.0
    segments = choose_segments(omega, 100)
    (turn, caption) = next(s for s in segments if s[1] == "sharpest turn")
    assert turn[0] <= 250 and turn[1] >= 300
    straight = next(s for s, c in segments if c == "straightest")
    assert abs(straight[0] - turn[0]) >= 100
    assert choose_segments(omega[:150], 100) == [((0, 150), "whole sequence")]


# --- streaming runs ------------------------------------------------------------------


def test_run_sequence_full_and_imu_only(kitti_root, checkpoint):
    from vsvio.model import load_checkpoint

    model, _ = load_checkpoint(checkpoint)  # in eval mode, as streaming needs
    sequence = load_dataset("kitti", kitti_root, ["01"]).sequences["01"]
    n = len(sequence)
    full = run_sequence(model, sequence, "full")
    assert not model.training  # the mode is the caller's: left as it was
    assert full.rel_poses.shape == (n - 1, 6) and full.poses.shape == (n, 4, 4)
    assert full.decisions.tolist() == [1] * (n - 1) and full.usage == 100.0
    assert np.allclose(full.poses, accumulate(full.rel_poses, sequence.poses[0]), atol=1e-9)
    assert full.metrics is not None and full.metrics["t_rmse"] > 0
    assert full.ms_per_frame > 0
    imu_only = run_sequence(model, sequence, "imu-only")
    assert imu_only.decisions.tolist() == [1] + [0] * (n - 2)
    assert np.all(np.isnan(imu_only.probs))
    learned = run_sequence(model, sequence, "learned", seed=3)
    assert np.all((learned.probs[1:] >= 0) & (learned.probs[1:] <= 1))
    again = run_sequence(model, sequence, "learned", seed=3)
    assert np.array_equal(learned.decisions, again.decisions)  # seeded
    # the saving is the hand-counted encoder cost on every gap that skipped it
    saved = run_gflops(full, model) - run_gflops(imu_only, model)
    assert saved == pytest.approx((n - 2) / (n - 1) * TINY_ENCODER_FLOPS / 1e9, rel=1e-9)


# --- end to end ----------------------------------------------------------------------

METHOD_NAMES = ("learned", "full", "random", "imu")


@pytest.mark.slow  # shares one ~15-25 s end-to-end evaluation
def test_evaluate_json_shape_and_files(evaluated):
    out, printed = evaluated
    assert set(printed["methods"]) == {*METHOD_NAMES, "learned@random", "learned@regular"}
    for method in printed["methods"].values():
        assert set(method["mean"]) == {"t_rel", "r_rel", "t_rmse", "r_rmse", "ate", "scale",
                                       "path_ratio", "usage", "gflops", "ms_per_frame"}  # fmt: skip
        assert set(method["sequences"]) == {"00", "01"}
        assert set(method["sequences"]["00"]["usage"]) >= {"mean", "std"}
    for name in ("results.json", "results.csv", "runs.csv", "report.md"):
        assert (out / name).stat().st_size > 0
    report = (out / "report.md").read_text()
    pngs = sorted((out / "plots").glob("*.png"))
    kinds = {p.name.split("_")[0] for p in pngs}
    assert kinds == {"trajectory", "speed", "usage", "decisions", "anatomy"}
    plots = json.loads((out / "results.json").read_text())["plots"]
    # usage figures only for the methods whose decisions vary, not for the matched baselines
    assert set(plots["usage_heatmap"]) == set(plots["decisions"]) == {"learned", "random"}
    assert set(plots["trajectory"]) == set(plots["speed"]) == {"00", "01"}
    for png in pngs:
        with Image.open(png) as image:
            assert image.format == "PNG" and image.width > 300
        assert f"(plots/{png.name})" in report
    assert "## Table 3" in report and "| learned | random |" in report


def _decisions(path: Path) -> np.ndarray:
    with open(path) as handle:
        return np.array([int(row["used_visual"]) for row in csv.DictReader(handle)])


@pytest.mark.slow  # shares one ~15-25 s end-to-end evaluation
def test_report_numbers_are_consistent(evaluated):
    out, printed = evaluated
    results = json.loads((out / "results.json").read_text())
    imu = printed["methods"]["imu"]
    # GFLOPs are affine in usage with the hand-counted encoder cost as slope; a learned
    # method pays the policy on top, the same amount on every run
    base_gflops, base_usage = imu["mean"]["gflops"], imu["mean"]["usage"]
    policy_cost = []
    for name, method in results["methods"].items():
        deterministic = method["deterministic"]
        assert len(method["seeds"]) == (1 if deterministic else 2)
        for row in method["runs"]:
            path = out / "runs" / name / f"seed{row['seed']}" / f"{row['sequence']}_decisions.csv"
            decisions = _decisions(path)
            assert row["usage"] == pytest.approx(100.0 * decisions.mean())
            expected = base_gflops + (row["usage"] - base_usage) / 100 * TINY_ENCODER_FLOPS / 1e9
            if method["selection"].startswith("learned"):
                policy_cost.append(row["gflops"] - expected)
            else:
                assert row["gflops"] == pytest.approx(expected, rel=1e-9)
        if deterministic:
            assert method["std"]["usage"] == 0.0
    assert min(policy_cost) > 0 and max(policy_cost) - min(policy_cost) < 1e-9
    full = printed["methods"]["full"]
    assert full["mean"]["usage"] == 100.0
    assert imu["sequences"]["01"]["usage"]["mean"] == pytest.approx(100.0 / (FRAMES["01"] - 1))
    matched = results["methods"]["learned@random"]
    assert matched["matched_to"]["method"] == "learned"
    p = float(matched["selection"].split(":")[1])
    assert p == pytest.approx(results["methods"]["learned"]["mean"]["usage"] / 100.0, abs=1e-4)
    # the matched regular baseline is regular at a random phase, over every seed
    regular = results["methods"]["learned@regular"]
    assert re.fullmatch(r"regular:\d+:any", regular["selection"]) and len(regular["seeds"]) == 2


@pytest.mark.slow  # shares one ~15-25 s end-to-end evaluation
def test_metrics_recomputed_from_pred_files_match(evaluated, kitti_root, capsys):
    out, printed = evaluated
    results = json.loads((out / "results.json").read_text())
    row = next(r for r in results["methods"]["random"]["runs"] if r["sequence"] == "00")
    pred = out / "runs" / "random" / f"seed{row['seed']}" / "00_pred.txt"
    code, stdout, _ = _run_cli(["metrics", str(kitti_root / "poses" / "00.txt"), str(pred),
                                "--json"], capsys)  # fmt: skip
    assert code == 0
    again = json.loads(stdout)
    assert again["segments"] > 0  # the 00 drive is longer than 100 m
    for key, ours in (("t_rel", "t_rel"), ("r_rel", "r_rel"), ("t_rmse", "t_rmse"),
                      ("r_rmse", "r_rmse"), ("ate_rmse", "ate")):  # fmt: skip
        assert again[key] == pytest.approx(row[ours], rel=1e-5, abs=1e-7)
    per_seq = printed["methods"]["full"]["sequences"]["00"]["t_rel"]
    full_metrics = json.loads((out / "runs" / "full" / "seed0" / "00_metrics.json").read_text())
    assert per_seq["mean"] == pytest.approx(full_metrics["t_rel"]) and per_seq["std"] == 0.0


def test_cli_run_writes_the_run_files(kitti_root, checkpoint, tmp_path, capsys):
    argv = ["run", "--checkpoint", str(checkpoint), "--data", str(kitti_root), "--sequence",
            "01", "--selection", "regular:3", "--out", str(tmp_path)]  # fmt: skip
    code, stdout, _ = _run_cli(argv, capsys)
    assert code == 0 and "usage" in stdout
    decisions = _decisions(tmp_path / "01_decisions.csv")
    assert decisions.tolist() == [1 if k % 3 == 0 else 0 for k in range(FRAMES["01"] - 1)]
    for name in ("01_pred.txt", "01_pred.tum", "01_metrics.json"):
        assert (tmp_path / name).stat().st_size > 0
    tum = np.loadtxt(tmp_path / "01_pred.tum")
    assert tum.shape == (FRAMES["01"], 8)
    from PIL import Image

    for kind in ("trajectory", "errors", "decisions", "usage"):  # the figures evaluate has
        with Image.open(tmp_path / f"01_{kind}.png") as image:
            assert image.format == "PNG", kind


def test_cli_run_says_how_many_gaps_the_camera_check_took_blind(kitti_root, checkpoint,
                                                                 tmp_path, capsys):  # fmt: skip
    """A drive whose camera went black for two frames: ``full`` skips the encoder there."""
    import shutil

    from PIL import Image

    root = tmp_path / "data"
    shutil.copytree(kitti_root, root)
    images = sorted((root / "sequences" / "01" / "image_2").iterdir())
    for path in images[3:5]:
        with Image.open(path) as image:
            size = image.size
        Image.new("RGB", size).save(path)
    argv = ["run", "--checkpoint", str(checkpoint), "--data", str(root), "--sequence", "01",
            "--selection", "full", "--out", str(tmp_path / "run"), "--no-plots"]  # fmt: skip
    code, _, stderr = _run_cli(argv, capsys)
    assert code == 0
    assert f"the camera check took 3 of {FRAMES['01'] - 1} gaps blind" in stderr
    decisions = _decisions(tmp_path / "run" / "01_decisions.csv")
    assert decisions.tolist() == [1, 1, 0, 0, 0] + [1] * (FRAMES["01"] - 6)


def test_cli_run_force_replaces_only_its_own_earlier_run(kitti_root, checkpoint, tmp_path, capsys):
    """A second run into the same --out needs --force, and then leaves only the new run."""
    out = tmp_path / "run"
    argv = ["run", "--checkpoint", str(checkpoint), "--data", str(kitti_root), "--sequence",
            "01", "--selection", "full", "--out", str(out)]  # fmt: skip
    assert _run_cli(argv, capsys)[0] == 0
    settings = json.loads((out / "run.json").read_text())
    assert settings["selection"] == "full" and settings["sequence"] == "01"
    assert _run_cli([*argv[:-1], str(out)], capsys)[0] == 2  # no --force: refused
    argv[argv.index("full")] = "imu-only"
    assert _run_cli([*argv, "--force"], capsys)[0] == 0
    assert json.loads((out / "run.json").read_text())["selection"] == "imu-only"
    decisions = _decisions(out / "01_decisions.csv")
    assert decisions.sum() < len(decisions)  # the new run (imu-only), not the old (full)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no partial folder left


def test_the_first_pose_is_an_exact_identity_in_gt_and_prediction(checkpoint, tmp_path, capsys):
    """KITTI's convention: frame 0 at the identity, exactly (it held 1e-18 off the axes)."""
    from vsvio.sim import simulate
    from vsvio.trajectory_io import read_kitti

    simulate(tmp_path / "sim", names=["00"], frames=6, resolution=(32, 64), seed=3)
    assert np.array_equal(read_kitti(tmp_path / "sim" / "poses" / "00.txt")[0], np.eye(4))
    argv = ["run", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "sim"),
            "--sequence", "00", "--selection", "full", "--out", str(tmp_path / "run")]  # fmt: skip
    assert _run_cli(argv, capsys)[0] == 0
    first = (tmp_path / "run" / "00_pred.txt").read_text().splitlines()[0].split()
    assert [float(x) for x in first] == [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]


def test_cli_run_threads_sets_torch_and_keeps_the_result(kitti_root, checkpoint, tmp_path, capsys):
    """--threads 1 (for a busy machine) streams the same poses as torch's default threads."""
    import torch

    before = torch.get_num_threads()
    try:
        outs = {}
        for threads in ("0", "1"):
            outs[threads] = tmp_path / threads
            argv = ["run", "--checkpoint", str(checkpoint), "--data", str(kitti_root),
                    "--sequence", "01", "--selection", "full", "--out", str(outs[threads]),
                    "--threads", threads]  # fmt: skip
            assert _run_cli(argv, capsys)[0] == 0
        assert torch.get_num_threads() == 1
        np.testing.assert_allclose(np.loadtxt(outs["1"] / "01_pred.txt"),
                                   np.loadtxt(outs["0"] / "01_pred.txt"), atol=1e-5)  # fmt: skip
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"--method": "oops"}, "NAME=CHECKPOINT"),
        ({"--method": "a=/nonexistent/x.pt"}, "checkpoint file not found"),
        ({"--sequences": "00,42"}, "42"),
        ({"--method": "a=CKPT:sometimes"}, "unknown selection 'sometimes'"),
        ({"--threads": "-1"}, "--threads -1"),
    ],
)
def test_cli_evaluate_errors_are_one_line_exit_2(
    change, message, kitti_root, checkpoint, tmp_path, capsys
):
    options = {"--data": str(kitti_root), "--sequences": "00", "--method": f"a={checkpoint}",
               "--out": str(tmp_path)}  # fmt: skip
    options.update({k: v.replace("CKPT", str(checkpoint)) for k, v in change.items()})
    argv = ["evaluate"] + [x for kv in options.items() for x in kv]
    code, _, err = _run_cli(argv, capsys)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_matched_baselines_at_full_usage_are_skipped_and_the_report_says_why(
    kitti_root, checkpoint, tmp_path
):
    """learned:0 uses vision on every gap: random:1 and regular:1 would repeat full vision."""
    dataset = load_dataset("kitti", kitti_root, ["01"])
    results = evaluate_methods({"always": (checkpoint, "learned:0")}, dataset, ["01"], 2,
                               tmp_path / "out", plots=False)  # fmt: skip
    assert results["methods"]["always"]["mean"]["usage"] == 100.0
    assert list(results["methods"]) == ["always"]
    report = (tmp_path / "out" / "report.md").read_text()
    for baseline in ("random", "regular"):
        assert f"always@{baseline} is skipped: at always's usage of 100.0 %" in report
    assert not (tmp_path / "out" / "runs" / "always@random").exists()


def test_cli_evaluate_prints_the_robustness_table(kitti_root, checkpoint, tmp_path, capsys):
    """--degrade: the console shows the robustness table of report.md, not just its name."""
    argv = ["evaluate", "--data", str(kitti_root), "--sequences", "01", "--seeds", "1",
            "--method", f"imu={checkpoint}:imu-only", "--method", f"full={checkpoint}:full",
            "--out", str(tmp_path / "eval"), "--no-plots",
            "--degrade", "blackout@5-20"]  # fmt: skip
    code, stdout, _ = _run_cli(argv, capsys)
    assert code == 0
    assert "robustness under 1 fault(s)" in stdout
    lines = [line.split() for line in stdout.splitlines()]
    assert ["blackout:1@5-20"] in lines, stdout
    start = lines.index(["blackout:1@5-20"])  # the fault's title row, then its methods
    printed = {w[0]: w for w in lines[start + 1 : start + 3]}
    assert set(printed) == {"imu", "full"}
    from vsvio.report.robustness import robustness_rows

    results = json.loads((tmp_path / "eval" / "results.json").read_text())
    _, expected = robustness_rows(results["robustness"])
    for row in expected:
        if row[0] == "blackout:1@5-20":  # t_rel and usage as report.md has them
            assert printed[row[1]][1:4] == [c.replace(" ± ", "±") for c in row[2:5]]


def test_euroc_evaluation_with_generated_ground_truth(kitti_root, checkpoint, tmp_path):
    from helpers.euroc import write_euroc

    source = load_dataset("kitti", kitti_root, ["01"]).sequences["01"]
    write_euroc(tmp_path / "euroc" / "SIM01", source, grey=False)
    dataset = load_dataset("euroc", tmp_path / "euroc", ["SIM01"])
    assert dataset.sequences["SIM01"].poses is not None
    results = evaluate_methods(
        {"full": (checkpoint, "full"), "every2": (checkpoint, "regular:2")},
        dataset, ["SIM01"], 3, tmp_path / "out", matched=False,
    )  # fmt: skip
    full = results["methods"]["full"]
    assert full["seeds"] == [0] and full["mean"]["usage"] == 100.0
    assert results["methods"]["every2"]["mean"]["usage"] == pytest.approx(
        100.0 * np.mean([k % 2 == 0 for k in range(len(source) - 1)])
    )
    assert full["mean"]["t_rmse"] is not None and full["mean"]["ate"] is not None
    assert results["plots"]["trajectory"] == {"SIM01": "plots/trajectory_SIM01.png"}
    with Image.open(tmp_path / "out" / "plots" / "trajectory_SIM01.png") as image:
        assert image.format == "PNG"
    assert "usage_heatmap" not in results["plots"]  # no method with varying decisions


def test_cli_run_on_euroc_without_ground_truth(kitti_root, checkpoint, tmp_path, capsys):
    from helpers.euroc import write_euroc

    source = load_dataset("kitti", kitti_root, ["01"]).sequences["01"]
    write_euroc(tmp_path / "SIM01", source, with_gt=False)
    argv = ["run", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "SIM01"),
            "--dataset", "euroc", "--sequence", "SIM01", "--selection", "learned:0.5",
            "--out", str(tmp_path / "out")]  # fmt: skip
    code, stdout, _ = _run_cli(argv, capsys)
    assert code == 0 and "usage" in stdout
    assert (tmp_path / "out" / "SIM01_pred.txt").stat().st_size > 0
    assert len(_decisions(tmp_path / "out" / "SIM01_decisions.csv")) == FRAMES["01"] - 1
    assert not (tmp_path / "out" / "SIM01_metrics.json").exists()  # no GT, no metrics


@pytest.mark.slow  # 12 streamed runs (3 methods × 3 faults × seeds): ~30 s of CPU
def test_degrade_runs_every_method_under_each_fault(kitti_root, checkpoint, tmp_path):
    from vsvio.evaluate.degrade import DegradedSequence, parse_fault

    dataset = load_dataset("kitti", kitti_root, ["01"])
    methods = {"full": (checkpoint, "full"), "imu": (checkpoint, "imu-only"),
               "rand": (checkpoint, "random:0.5")}  # fmt: skip
    faults = ["blackout@5-29", "imu-bias:0.5@5-20"]
    out = tmp_path / "out"
    results = evaluate_methods(methods, dataset, ["01"], 2, out, matched=False, plots=False,
                               degrade=faults)  # fmt: skip
    rob = results["robustness"]
    assert rob["faults"] == ["none", "blackout:1@5-29", "imu-bias:0.5@5-20"]
    full, imu = rob["methods"]["full"]["faults"], rob["methods"]["imu"]["faults"]
    assert full["none"]["mean"] == results["methods"]["full"]["mean"]
    # imu-only looks at frames 0 and 1 only: a camera fault from frame 5 on cannot touch it,
    # while every method reads the IMU
    assert imu["blackout:1@5-29"]["mean"]["t_rmse"] == imu["none"]["mean"]["t_rmse"]
    assert full["blackout:1@5-29"]["mean"]["t_rmse"] != full["none"]["mean"]["t_rmse"]
    assert imu["imu-bias:0.5@5-20"]["mean"]["t_rmse"] != imu["none"]["mean"]["t_rmse"]
    assert len(rob["methods"]["rand"]["faults"]["blackout:1@5-29"]["runs"]) == 2  # 2 seeds
    # a fault run is the run of the degraded sequence, written where the report says
    seq = dataset.sequences["01"]
    again = run_sequence(load_checkpoint_model(checkpoint), DegradedSequence(
        seq, [parse_fault("blackout@5-29")], seed=0), "full", seed=0)  # fmt: skip
    written = np.loadtxt(out / "faults" / "blackout_1_5-29" / "full" / "seed0" / "01_pred.txt")
    np.testing.assert_allclose(written, again.poses[:, :3, :].reshape(-1, 12), atol=1e-8)
    report = (out / "report.md").read_text()
    assert "## Robustness under sensor faults" in report and "`imu-bias:0.5@5-20`" in report
    rows = (out / "robustness.csv").read_text().strip().splitlines()
    assert rows[0].startswith("fault,method,selection,t_rel_mean") and len(rows) == 1 + 3 * 3


def load_checkpoint_model(path):
    from vsvio.model.checkpoint import load_checkpoint

    return load_checkpoint(path)[0]


def test_degrade_frames_beyond_a_sequence_are_refused_before_anything_runs(
    kitti_root, checkpoint, tmp_path
):
    dataset = load_dataset("kitti", kitti_root, ["01"])
    with pytest.raises(EvaluationError, match="blur:9@20-40: frames beyond the 30 frames"):
        evaluate_methods({"a": (checkpoint, "full")}, dataset, ["01"], 1, tmp_path / "o",
                         degrade=["blur@20-40"])  # fmt: skip
    assert not (tmp_path / "o").exists()
