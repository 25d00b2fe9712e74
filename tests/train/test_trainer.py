"""End-to-end training on simulated data: the tiny recipe, λ, resume after SIGKILL/SIGTERM, DDP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from vsvio.cli import main
from vsvio.config import load_config, to_yaml
from vsvio.errors import TrainingError
from vsvio.train import train
from vsvio.train.trainer import CONFIG_FILE

from .conftest import run_cli, run_env, vsvio_command

pytestmark = pytest.mark.slow


def data_args(root: Path, val: bool = True) -> list[str]:
    args = ["--data", str(root), "--train-seqs", "00,01"]
    return [*args, "--val-seqs", "02"] if val else args


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def trainer_state(path: Path) -> dict:
    return torch.load(path, weights_only=True)["trainer"]


@pytest.fixture(scope="module")
def tiny_run(sim_root, cache_dir, tmp_path_factory) -> Path:
    """The tiny preset as a user runs it: ``vsvio train --preset tiny …`` (8 epochs)."""
    run = tmp_path_factory.mktemp("runs") / "tiny"
    args = ["train", "--preset", "tiny", *data_args(sim_root), "--out", str(run)]
    code = main([*args, "--no-progress", "--set", f"data.cache_dir={cache_dir}"])
    assert code == 0
    return run


def test_tiny_preset_end_to_end(tiny_run):
    files = {p.name for p in tiny_run.iterdir()}
    expected = {CONFIG_FILE, "last.pt", "best.pt", "warmup.pt", "joint.pt", "finetune.pt"}
    assert expected | {"train.log", "tensorboard"} <= files
    history = trainer_state(tiny_run / "last.pt")["history"]
    assert [h["stage"] for h in history] == ["warmup"] * 4 + ["joint"] * 3 + ["finetune"]
    assert history[-1]["pose"] <= 0.5 * history[0]["pose"], [h["pose"] for h in history]
    assert all(h["val_t_rmse"] is not None and 0 <= h["val_usage"] <= 100 for h in history)
    assert trainer_state(tiny_run / "warmup.pt")["epoch"] == 4
    saved = yaml.safe_load((tiny_run / CONFIG_FILE).read_text())
    assert saved["train"]["stages"][0]["name"] == "warmup"
    log = (tiny_run / "train.log").read_text()
    assert log.count("vsvio.train.trainer: epoch ") == 8 and "windows/s" in log

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tiny_run / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    for tag in ("pose", "angle", "translation", "penalty", "usage", "temperature", "lr"):
        assert f"train/{tag}" in tags
    assert {"val/t_rmse", "val/usage"} <= tags
    assert len(events.Scalars("train/pose")) == 8


def test_training_checkpoints_record_the_sensor_setup(tiny_run):
    from vsvio.model.checkpoint import read_checkpoint

    for name in ("last.pt", "warmup.pt"):
        sensor = read_checkpoint(tiny_run / name)["meta"]["sensor"]
        assert sensor["frame_rate"] == 10.0 and sensor["gravity"] == "+z"  # simulated KITTI


def test_training_checkpoints_record_how_the_model_decides(tiny_run):
    """A plain tiny run records ``learned``; run and evaluate read it when given no selection."""
    from vsvio.evaluate.methods import normalize_methods
    from vsvio.model.checkpoint import read_checkpoint

    assert read_checkpoint(tiny_run / "last.pt")["meta"]["selection"] == "learned"
    last = tiny_run / "last.pt"
    methods = normalize_methods([f"own={last}", f"full={last}:full"])
    assert methods["own"][1] == "learned" and methods["full"][1] == "full"


def test_large_lambda_lowers_usage_in_the_joint_stage(tiny_run, sim_root, cache_dir, tmp_path):
    usage = {}
    for lam in (0.0, 1.0):
        cfg = load_config(
            "tiny",
            [
                f"data.root={sim_root}",
                f"data.cache_dir={cache_dir}",
                "data.val_sequences=[]",
                "train.stages.finetune.epochs=0",
                f"train.loss.usage_weight={lam}",
            ],
        )
        result = train(cfg, tmp_path / f"lambda-{lam}", init_from=tiny_run / "warmup.pt")
        joint = [h for h in result.state.history if h["stage"] == "joint"]
        assert len(joint) == 3 and result.state.history[0]["stage"] == "warmup"
        usage[lam] = joint[-1]["usage"]
    # λ = 1 is ~300× the tiny preset's λ: the penalty outweighs the pose loss and usage falls
    # to its floor (a 10-gap window always uses vision on its first gap: 10 %), while λ = 0
    # keeps vision on (measured: 100 % against 10 %). Demand at least half of that gap.
    assert usage[1.0] < usage[0.0] - 45, usage


def test_burn_in_removes_the_free_visual_frame_from_the_trained_gaps(
    tiny_run, sim_root, cache_dir, tmp_path
):
    # With λ = 1 usage falls to its floor. Without burn-in that floor is the forced first
    # gap of every 10-gap window (10 %, the test above); with 5 burn-in gaps the trained
    # gaps continue a state and get no free frame, so the floor is gone.
    cfg = load_config("tiny", [
        f"data.root={sim_root}", f"data.cache_dir={cache_dir}", "data.val_sequences=[]",
        "train.stages.finetune.epochs=0", "train.loss.usage_weight=1.0", "data.window=16",
        "train.burn_in=5",
    ])  # fmt: skip
    result = train(cfg, tmp_path / "burn", init_from=tiny_run / "warmup.pt")
    joint = [h for h in result.state.history if h["stage"] == "joint"]
    assert joint[-1]["usage"] < 5.0, joint[-1]


def test_the_gain_teacher_takes_usage_to_its_target(tiny_run, sim_root, cache_dir, tmp_path):
    # The untrained policy starts near p = 0.5; taught that a tenth of the gaps gain most
    # from vision, its streaming-like Bernoulli decisions fall toward a tenth, with no λ.
    cfg = load_config("tiny", [
        f"data.root={sim_root}", f"data.cache_dir={cache_dir}", "data.val_sequences=[]",
        "train.stages.finetune.epochs=0", "train.stages.joint.epochs=2", "data.window=16",
        "train.burn_in=5", "train.loss.policy_target=gain", "train.loss.target_usage=0.1",
        "train.loss.usage_weight=0",
    ])  # fmt: skip
    result = train(cfg, tmp_path / "teach", init_from=tiny_run / "warmup.pt")
    joint = [h for h in result.state.history if h["stage"] == "joint"]
    assert joint[-1]["usage"] < 25.0, joint


def test_both_branches_add_the_untaken_pose_loss(tiny_run, sim_root, cache_dir, tmp_path):
    sets = [
        f"data.root={sim_root}", f"data.cache_dir={cache_dir}", "data.val_sequences=[]",
        "train.stages.finetune.epochs=0", "train.stages.joint.epochs=1", "data.window=8",
        "train.loss.policy_target=gain", "train.loss.teacher_decisions=fire",
        "train.loss.usage_weight=0",
    ]  # fmt: skip
    both = train(load_config("tiny", [*sets, "train.loss.branches=both"]),
                 tmp_path / "both", init_from=tiny_run / "warmup.pt")  # fmt: skip
    taken = train(load_config("tiny", sets), tmp_path / "taken", init_from=tiny_run / "warmup.pt")
    joint_both = [h for h in both.state.history if h["stage"] == "joint"][-1]
    joint_taken = [h for h in taken.state.history if h["stage"] == "joint"][-1]
    assert joint_both["untaken_pose"] > 0 and "untaken_pose" not in joint_taken
    # the total is the taken branch's pose loss, the teacher's and the untaken pose loss
    assert joint_both["loss"] > joint_both["pose"] + 0.5 * joint_both["untaken_pose"]
    # a fixed schedule trains on both branches too (a baseline trained alike)
    regular = train(load_config("tiny", [*sets[:4], "data.window=8",
                                         "train.stages.joint.selection=regular:3",
                                         "train.stages.joint.policy_trainable=false",
                                         "train.loss.branches=both"]),
                    tmp_path / "regular", init_from=tiny_run / "warmup.pt")  # fmt: skip
    joint = [h for h in regular.state.history if h["stage"] == "joint"][-1]
    assert joint["untaken_pose"] > 0 and "teacher_bce" not in joint
    assert joint["usage"] == pytest.approx(100 * 3 / 7, abs=1.0)  # decisions at 0, 3, 6


def ema_sets(root: Path, cache: Path) -> list[str]:
    return [f"data.root={root}", f"data.cache_dir={cache}", "data.train_sequences=[00,01]",
            "data.val_sequences=[02]", "train.stages.finetune.epochs=0",
            "train.stages.joint.epochs=2", "train.ema_decay=0.9"]  # fmt: skip


def test_the_weight_average_is_validated_and_published(tiny_run, sim_root, cache_dir, tmp_path):
    cfg = load_config("tiny", ema_sets(sim_root, cache_dir))
    result = train(cfg, tmp_path / "ema", init_from=tiny_run / "warmup.pt")
    joint = [h for h in result.state.history if h["stage"] == "joint"]
    # validation scores the average and, beside it, the raw weights
    assert all(h["val_t_rmse"] != h["val_raw_t_rmse"] for h in joint), joint
    assert "raw weights: t_rel" in (tmp_path / "ema" / "train.log").read_text()
    last = torch.load(tmp_path / "ema" / "last.pt", weights_only=True)
    assert last["meta"]["ema_decay"] == 0.9
    assert last["averaged_steps"] == result.state.global_step - trainer_state(
        tiny_run / "warmup.pt")["global_step"]  # fmt: skip
    published, trained = last["state_dict"], last["training_state_dict"]
    assert published.keys() == trained.keys()
    assert any(not torch.equal(published[k], trained[k]) for k in published)
    for key, value in result.model.state_dict().items():  # what train() returns is the average
        torch.testing.assert_close(value.cpu(), published[key], msg=key)


def test_before_ema_start_the_average_is_the_weights(tiny_run, sim_root, cache_dir, tmp_path):
    # the warm-up has 4 epochs; the average starts after the first joint one (epoch 5)
    sets = [*ema_sets(sim_root, cache_dir), "train.ema_start=5", "train.keep_every=1"]
    train(load_config("tiny", sets), tmp_path / "late", init_from=tiny_run / "warmup.pt")
    first, second = (torch.load(tmp_path / "late" / f"epoch00{k}.pt", weights_only=True)
                     for k in (5, 6))  # fmt: skip
    for key, value in first["state_dict"].items():
        torch.testing.assert_close(value, first["training_state_dict"][key], msg=key)
    assert any(not torch.equal(v, second["training_state_dict"][k])
               for k, v in second["state_dict"].items())  # fmt: skip


def test_a_stopped_run_resumes_its_weight_average_exactly(
    tiny_run, sim_root, cache_dir, tmp_path, monkeypatch
):
    import vsvio.train.epoch as epoch_module

    cfg = load_config("tiny", ema_sets(sim_root, cache_dir))
    reference = train(cfg, tmp_path / "ref", init_from=tiny_run / "warmup.pt")
    per_epoch = reference.state.history[-1]["windows"] // cfg.train.batch_size
    real_step, done = epoch_module.train_step, []

    def step_then_sigterm(*args, **kwargs):
        out = real_step(*args, **kwargs)
        done.append(1)
        if len(done) == per_epoch + 1:  # one step into the second joint epoch
            os.kill(os.getpid(), signal.SIGTERM)
        return out

    monkeypatch.setattr(epoch_module, "train_step", step_then_sigterm)
    stopped = train(cfg, tmp_path / "run", init_from=tiny_run / "warmup.pt")
    monkeypatch.undo()
    assert stopped.interrupted
    train(cfg, tmp_path / "run", resume=True)
    ours = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    theirs = torch.load(tmp_path / "ref" / "last.pt", weights_only=True)
    assert ours["averaged_steps"] == theirs["averaged_steps"]
    for part in ("state_dict", "training_state_dict"):
        for key, value in theirs[part].items():
            torch.testing.assert_close(ours[part][key], value, rtol=1e-6, atol=1e-7, msg=key)


def _joint_epoch_from_warmup(tiny_run, sim_root, cache_dir, run_dir, *model_sets):
    """One joint epoch continued from ``tiny_run``'s warm-up with ``model_sets`` changed:
    ``(the run's overrides, its trained model)``."""
    from vsvio.model import load_checkpoint

    sets = [f"data.root={sim_root}", f"data.cache_dir={cache_dir}", "data.val_sequences=[]",
            "train.stages.finetune.epochs=0", "train.stages.joint.epochs=1",
            *model_sets]  # fmt: skip
    train(load_config("tiny", sets), run_dir, init_from=tiny_run / "warmup.pt")
    return sets, load_checkpoint(run_dir / "last.pt")[0]


def test_init_from_a_warmup_may_switch_on_policy_standardisation(
    tiny_run, sim_root, cache_dir, tmp_path
):
    sets, model = _joint_epoch_from_warmup(
        tiny_run, sim_root, cache_dir, tmp_path / "std",
        "model.policy_standardize=true", "model.policy_detach_inertial=false",
    )  # fmt: skip
    norm = model.policy.input_norm
    assert int(norm.batches_seen) > 0 and float(norm.running_var.min()) > 0
    # the other fields still have to agree
    wide = load_config("tiny", [*sets, "model.lstm_hidden=64"])
    with pytest.raises(TrainingError, match="lstm_hidden"):
        train(wide, tmp_path / "wide", init_from=tiny_run / "warmup.pt")


def test_init_from_a_warmup_may_switch_on_the_correction_input(
    tiny_run, sim_root, cache_dir, tmp_path
):
    from vsvio.model import load_checkpoint

    _, model = _joint_epoch_from_warmup(
        tiny_run, sim_root, cache_dir, tmp_path / "corr", "model.policy_correction=true"
    )
    warm, _ = load_checkpoint(tiny_run / "warmup.pt")
    assert model.policy.net[0].weight.shape[1] == warm.policy.net[0].weight.shape[1] + 6


def test_init_from_may_switch_where_the_lstm_reads_the_inertial_feature(
    tiny_run, sim_root, cache_dir, tmp_path
):
    # model.inertial_with_vision owns no weights: a run trained with the paper's fusion
    # continues with the switch, its weights and moments as they were
    from vsvio.model import load_checkpoint

    _, model = _joint_epoch_from_warmup(
        tiny_run, sim_root, cache_dir, tmp_path / "seen", "model.inertial_with_vision=false"
    )
    warm, _ = load_checkpoint(tiny_run / "warmup.pt")
    assert warm.config.inertial_with_vision and not model.config.inertial_with_vision
    log = (tmp_path / "seen" / "train.log").read_text()
    assert f"starting from {tiny_run / 'warmup.pt'}" in log


def test_the_paper_initialisation_starts_the_forget_gate_at_one(sim_root, cache_dir, tmp_path):
    sets = [f"data.root={sim_root}", f"data.cache_dir={cache_dir}", "data.val_sequences=[]",
            "data.train_sequences=[00]", "train.stages.joint.epochs=0",
            "train.stages.finetune.epochs=0", "train.stages.warmup.epochs=1"]  # fmt: skip
    forget = {}
    for init in ("torch", "paper"):
        train(load_config("tiny", [*sets, f"train.init={init}"]), tmp_path / init)
        rnn = weights(tmp_path / init / "last.pt")
        hidden = rnn["pose_net.rnn.weight_hh_l0"].shape[1]
        total = rnn["pose_net.rnn.bias_ih_l0"] + rnn["pose_net.rnn.bias_hh_l0"]
        forget[init] = float(total[hidden : 2 * hidden].mean())
    # one short epoch moves the biases by far less than the initialisations differ
    assert forget["paper"] > 0.9 and abs(forget["torch"]) < 0.1


def test_init_from_refuses_a_different_history(tiny_run, sim_root, tmp_path):
    cfg = load_config("tiny", [f"data.root={sim_root}", "train.selection_override=full"])
    with pytest.raises(TrainingError, match="differ"):
        train(cfg, tmp_path / "full", init_from=tiny_run / "warmup.pt")


# warm-up (random selection) then joint (Gumbel): both stages' random streams must replay
RESUME_SETS = [
    "data.val_sequences=[]",
    "train.batch_size=4",
    "train.stages.warmup.epochs=2",
    "train.stages.joint.epochs=3",
    "train.stages.finetune.epochs=0",
]


def resume_args(root: Path, cache: Path, run: Path) -> list[str]:
    sets = [x for s in [*RESUME_SETS, f"data.cache_dir={cache}"] for x in ("--set", s)]
    return ["train", *data_args(root, val=False), "--out", str(run), "--no-progress", *sets]


@pytest.fixture(scope="module")
def reference_run(sim_root, cache_dir, tmp_path_factory) -> Path:
    """The uninterrupted run the interrupted ones must reproduce."""
    run = tmp_path_factory.mktemp("ref") / "run"
    done = run_cli(*resume_args(sim_root, cache_dir, run))
    assert done.returncode == 0, done.stderr
    return run


def start_and_stop(args: list[str], run: Path, sig: int) -> int:
    """Start ``vsvio ARGS`` and send ``sig`` early in epoch 3 (of 5).

    The epoch's length is measured from the first two ``last.pt`` replacements, so the
    signal lands mid-epoch on a fast machine and on a loaded one alike; two more epochs
    leave slack for a poller that the load delays.
    """
    proc = subprocess.Popen(
        vsvio_command(*args), env=run_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    last = run / "last.pt"
    try:
        seen: list[tuple[int, float]] = []  # (inode, time) of each new last.pt
        while len(seen) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()
            if last.exists() and (not seen or last.stat().st_ino != seen[-1][0]):
                seen.append((last.stat().st_ino, time.monotonic()))
            time.sleep(0.01)
        time.sleep(0.3 * (seen[1][1] - seen[0][1]))
        proc.send_signal(sig)
        return proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def assert_same_weights(a: Path, b: Path) -> None:
    wa, wb = weights(a), weights(b)
    assert wa.keys() == wb.keys()
    for key in wa:
        torch.testing.assert_close(wa[key], wb[key], rtol=1e-6, atol=1e-7, msg=key)


def test_resume_after_sigkill_equals_an_uninterrupted_run(
    reference_run, sim_root, cache_dir, tmp_path
):
    run = tmp_path / "killed"
    code = start_and_stop(resume_args(sim_root, cache_dir, run), run, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert trainer_state(run / "last.pt")["epoch"] in (2, 3, 4)  # killed before the end
    assert not list(run.glob("*.tmp")), "no half-written checkpoint is left visible"
    resumed = run_cli("train", "--resume", str(run), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    assert (
        trainer_state(run / "last.pt")["global_step"]
        == trainer_state(reference_run / "last.pt")["global_step"]
    )
    assert_same_weights(run / "last.pt", reference_run / "last.pt")


STEPS_PER_EPOCH = 7  # 2 × 80-frame drives in 10-gap windows, batch 4
SIGTERM_AFTER_STEP = 2 * STEPS_PER_EPOCH + 3  # three steps into epoch 3 (the first joint one)


def test_sigterm_saves_mid_epoch_and_resumes_exactly(
    reference_run, sim_root, cache_dir, tmp_path, monkeypatch
):
    """A real SIGTERM, sent by the process to itself right after a known step, so that the
    stop always lands mid-epoch, however loaded the machine is."""
    import vsvio.train.epoch as epoch_module

    real_step, done = epoch_module.train_step, []

    def step_then_sigterm(*args, **kwargs):
        out = real_step(*args, **kwargs)
        done.append(1)
        if len(done) == SIGTERM_AFTER_STEP:
            os.kill(os.getpid(), signal.SIGTERM)
        return out

    monkeypatch.setattr(epoch_module, "train_step", step_then_sigterm)
    run = tmp_path / "stopped"
    assert main(resume_args(sim_root, cache_dir, run)) == 130
    monkeypatch.undo()
    state = trainer_state(run / "last.pt")
    reference = trainer_state(reference_run / "last.pt")
    assert len(reference["history"]) * STEPS_PER_EPOCH == reference["global_step"]
    assert (state["epoch"], state["step_in_epoch"]) == (2, 3)  # saved mid-epoch
    assert state["global_step"] == SIGTERM_AFTER_STEP and len(state["rng"]) == 1
    resumed = run_cli("train", "--resume", str(run), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    assert_same_weights(run / "last.pt", reference_run / "last.pt")
    ours, theirs = (trainer_state(r / "last.pt")["history"] for r in (run, reference_run))
    for a, b in zip(ours, theirs, strict=True):  # the resumed epoch's summary is whole
        assert a["windows"] == b["windows"]
        assert a["pose"] == pytest.approx(b["pose"], rel=1e-6)


def test_ddp_two_gloo_processes_agree_and_only_rank0_writes(sim_root, cache_dir, tmp_path):
    cfg = load_config(
        "tiny",
        [
            f"data.root={sim_root}",
            f"data.cache_dir={cache_dir}",
            "data.val_sequences=[]",
            "train.batch_size=4",
            "train.max_steps_per_epoch=3",
            "train.stages.warmup.epochs=1",
            "train.stages.joint.epochs=1",
            "train.stages.finetune.epochs=0",
        ],
    )
    config = tmp_path / "ddp.yaml"
    config.write_text(to_yaml(cfg))
    run, params = tmp_path / "run", tmp_path / "params"
    worker = Path(__file__).with_name("ddp_worker.py")
    launch = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    done = subprocess.run(
        [*launch, str(worker), str(config), str(run), str(params)],
        env=run_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    ranks = [torch.load(params / f"rank{r}.pt", weights_only=True) for r in range(2)]
    assert ranks[0]["steps"] == ranks[1]["steps"] == 6
    assert ranks[0]["params"].keys() == ranks[1]["params"].keys()
    for key, value in ranks[0]["params"].items():
        torch.testing.assert_close(value, ranks[1]["params"][key], rtol=0, atol=0, msg=key)
    assert (run / "last.pt").exists() and (run / "warmup.pt").exists()
    assert not run.with_name("run-rank1").exists()  # rank 1 wrote nothing
    initial = torch.load(run / "warmup.pt", weights_only=True)["state_dict"]
    assert any(not torch.equal(initial[k], v) for k, v in ranks[0]["params"].items())


def test_cli_refuses_a_folder_that_is_not_its_own(sim_root, tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    code = main(["train", *data_args(sim_root), "--out", str(foreign), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "not empty" in err
    assert main(["train", "--resume", str(foreign)]) == 2
    assert "not a vsvio run folder" in capsys.readouterr().err
    assert main(["train", "--resume", str(foreign), "--set", "train.seed=1"]) == 2
    assert main(["train", *data_args(sim_root)]) == 2  # neither --out nor --resume
    assert (foreign / "notes.txt").read_text() == "mine" and len(list(foreign.iterdir())) == 1
    fresh = tmp_path / "fresh"  # a run that cannot start leaves no folder behind
    assert (
        main(["train", *data_args(sim_root), "--out", str(fresh), "--set", "train.batch_size=999"])
        == 2
    )
    assert "fewer than one batch" in capsys.readouterr().err and not fresh.exists()
