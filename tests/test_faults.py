"""Surviving faults: SIGKILL and Ctrl-C in the long commands, then a rerun that finishes.

* ``train`` is killed (SIGKILL) at random points of a toy run, six times, and resumed; the
  final weights and optimiser state equal those of an uninterrupted run bit for bit.
* ``simulate`` and ``evaluate`` are killed mid-run: nothing that looks complete is left,
  and the same command run again finishes the job (``simulate`` keeping what was done).
* Ctrl-C (SIGINT) in each of them ends with exit code 130, one ``interrupted`` line and no
  traceback.

Everything runs in fresh ``python -m vsvio`` processes, as a user's shell would start them.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.slow

SRC = Path(__file__).resolve().parents[1] / "src"


def env() -> dict[str, str]:
    out = dict(os.environ)
    out["PYTHONPATH"] = os.pathsep.join([str(SRC), out.get("PYTHONPATH", "")])
    out["OMP_NUM_THREADS"] = "1"  # two OpenMP threads per process stall a small shared CPU
    return out


def vsvio(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "vsvio", *args],
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _default_sigint() -> None:
    # A suite started in the background (`cmd &` in a script) inherits SIGINT ignored, and
    # Python then leaves it ignored in every child: Ctrl-C would be tested against nothing.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "vsvio", *args],
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )


def wait_for(condition: Callable[[], bool], proc: subprocess.Popen, timeout: float = 600) -> None:
    """Poll ``condition`` every 10 ms; fail if ``proc`` ends or time runs out first."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended first: {proc.communicate()[1][-2000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError("timed out waiting")
        time.sleep(0.01)


def stop(proc: subprocess.Popen, sig: int) -> tuple[int, str]:
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def assert_one_interrupted_line(code: int, err: str) -> str:
    """Exit 130; the last line says ``interrupted``; no traceback."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 130, err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    assert lines and lines[-1].startswith("interrupted"), err[-2000:]
    return lines[-1]


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    """Two short drives at a small size, shared by every test here."""
    root = tmp_path_factory.mktemp("faults") / "sim"
    done = vsvio("simulate", str(root), "--count", "2", "--frames", "40", "--resolution", "32x64")
    assert done.returncode == 0, done.stderr
    return root


# --- train: SIGKILL at random points, then resume -----------------------------------------

TOY = [
    "data.val_sequences=[]",
    "data.stride=5",
    "model.image_size=[32,64]",
    "model.lstm_hidden=32",
    "train.batch_size=2",
    "train.max_steps_per_epoch=4",
    "train.stages.warmup.epochs=2",  # random:0.5 selection: its random stream must replay
    "train.stages.joint.epochs=2",  # Gumbel sampling
    "train.stages.finetune.epochs=1",
]
EPOCHS = 5


def train_args(sim: Path, run: Path) -> list[str]:
    sets = [x for item in TOY for x in ("--set", item)]
    return ["train", "--data", str(sim), "--train-seqs", "00,01", "--out", str(run),
            "--no-progress", *sets]  # fmt: skip


class Epochs:
    """Counts the replacements of ``RUN/last.pt`` (one per finished epoch)."""

    def __init__(self, run: Path) -> None:
        self.last, self.seen, self.times = run / "last.pt", set(), []

    def poll(self) -> int:
        try:
            st = self.last.stat()
        except FileNotFoundError:
            return len(self.seen)
        version = (st.st_ino, st.st_mtime_ns)  # a freed inode number may come back
        if version not in self.seen:
            self.seen.add(version)
            self.times.append(time.monotonic())
        return len(self.seen)


@pytest.fixture(scope="module")
def reference(sim, tmp_path_factory) -> tuple[Path, float, float]:
    """The uninterrupted toy run: its folder, start-up time and mean epoch time (s)."""
    run = tmp_path_factory.mktemp("reference") / "run"
    began = time.monotonic()
    proc = start(*train_args(sim, run))
    epochs = Epochs(run)
    while proc.poll() is None:
        epochs.poll()
        time.sleep(0.005)
    _, err = proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    epochs.poll()
    startup = epochs.times[0] - began if epochs.times else 1.0
    per_epoch = float(np.mean(np.diff(epochs.times))) if len(epochs.times) > 1 else 0.5
    return run, startup, per_epoch


def state(path: Path) -> dict:
    return torch.load(path, weights_only=True)


def assert_bit_identical(a: dict, b: dict, where: str = "") -> None:
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            assert_bit_identical(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_bit_identical(x, y, f"{where}[{i}]")
    else:
        assert a == b or (a != a and b != b), where  # NaN equals NaN here


# Where each trial kills: (epochs finished first, then this fraction of an epoch); None
# anchors at the process start instead, so the kill can land before the run folder exists.
TRIALS = 6


def kill_points(seed: int = 14) -> list[tuple[int | None, float]]:
    rng = np.random.default_rng(seed)
    points: list[tuple[int | None, float]] = [(None, float(rng.uniform(0.3, 1.0)))]
    for _ in range(TRIALS - 1):
        points.append((int(rng.integers(0, EPOCHS)), float(rng.uniform(0.0, 0.9))))
    return points


def test_kill_points_cover_the_run():
    points = kill_points()
    assert len(points) >= 5 and points[0][0] is None
    assert len({k for k, _ in points[1:]}) >= 3  # several different epochs


@pytest.mark.parametrize("trial", range(TRIALS))
def test_sigkill_at_a_random_point_then_resume_is_bit_identical(trial, reference, sim, tmp_path):
    ref_run, startup, per_epoch = reference
    after, fraction = kill_points()[trial]
    run = tmp_path / "run"
    proc = start(*train_args(sim, run))
    epochs = Epochs(run)
    if after is None:
        time.sleep(fraction * startup)  # somewhere in the start-up, before or after the folder
    else:
        wait_for(lambda: epochs.poll() >= after, proc)
        time.sleep(fraction * per_epoch)
    proc.kill()
    proc.communicate()
    killed = proc.returncode == -signal.SIGKILL
    # nothing half-written looks finished: every visible checkpoint loads
    for path in run.glob("*.pt"):
        state(path)
    if (run / "config.yaml").exists():
        again = vsvio("train", "--resume", str(run), "--no-progress")
    else:  # killed before the run existed: the same command starts it afresh
        again = vsvio(*train_args(sim, run))
    assert again.returncode == 0, again.stderr[-3000:]
    ours, theirs = state(run / "last.pt"), state(ref_run / "last.pt")
    assert ours["trainer"]["global_step"] == theirs["trainer"]["global_step"] == 4 * EPOCHS
    assert_bit_identical(ours["state_dict"], theirs["state_dict"], "state_dict")
    assert_bit_identical(ours["optimizer"], theirs["optimizer"], "optimizer")
    assert killed or after is None, "the run ended before the kill"


def test_sigint_in_train_saves_and_says_how_to_resume(reference, sim, tmp_path):
    _, _, per_epoch = reference
    run = tmp_path / "run"
    proc = start(*train_args(sim, run))
    epochs = Epochs(run)
    wait_for(lambda: epochs.poll() >= 2, proc)
    time.sleep(0.3 * per_epoch)
    code, err = stop(proc, signal.SIGINT)
    line = assert_one_interrupted_line(code, err)
    assert f"vsvio train --resume {run}" in line
    # one message, not a log record beside it that names another epoch
    assert sum("--resume" in x for x in err.splitlines()) == 1, err[-2000:]
    assert "stopped after" not in err, err[-2000:]
    again = vsvio("train", "--resume", str(run), "--no-progress")
    assert again.returncode == 0, again.stderr[-3000:]
    assert_bit_identical(state(run / "last.pt")["state_dict"],
                         state(reference[0] / "last.pt")["state_dict"])  # fmt: skip


# --- simulate -------------------------------------------------------------------------------

# Long enough that, once 00 is visible, 01 and 02 take far longer than a signal's delivery.
SIM_ARGS = ["--count", "3", "--frames", "100", "--resolution", "32x64", "--seed", "7"]


@pytest.fixture(scope="module")
def sim_reference(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("simref") / "sim"
    done = vsvio("simulate", str(root), *SIM_ARGS)
    assert done.returncode == 0, done.stderr
    return root


def visible_sequences(root: Path) -> list[str]:
    folder = root / "sequences"
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) if (
        folder.is_dir()
    ) else []  # fmt: skip


def assert_same_files(root: Path, reference: Path, names: list[str]) -> None:
    for name in names:
        for sub in (f"poses/{name}.txt", f"imus/{name}.mat", f"sequences/{name}/times.txt",
                    f"sequences/{name}/image_2/000029.png"):  # fmt: skip
            assert (root / sub).read_bytes() == (reference / sub).read_bytes(), sub


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_interrupted_simulate_leaves_only_complete_sequences_and_a_rerun_finishes(
    sig, sim_reference, tmp_path
):
    from vsvio.data.kitti import KITTIOdometry

    root = tmp_path / "sim"
    proc = start("simulate", str(root), *SIM_ARGS)
    wait_for(lambda: len(visible_sequences(root)) >= 1, proc)  # 00 done, 01 under way
    code, err = stop(proc, sig)
    if sig == signal.SIGINT:
        line = assert_one_interrupted_line(code, err)
        assert "kept the complete sequence(s) 00" in line and "run the same command" in line
    visible = visible_sequences(root)
    assert visible and visible != ["00", "01", "02"]
    KITTIOdometry(root, require_poses=True)  # what is visible loads: nothing half-written
    assert_same_files(root, sim_reference, visible)
    again = vsvio("simulate", str(root), *SIM_ARGS)
    assert again.returncode == 0, again.stderr
    assert "kept (complete, same settings)" in again.stdout
    assert visible_sequences(root) == ["00", "01", "02"]
    assert_same_files(root, sim_reference, ["00", "01", "02"])


# --- evaluate -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    from vsvio.model import build_model, save_checkpoint

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, build_model("tiny", image_size=(32, 64)))
    return path


def evaluate_args(sim: Path, checkpoint: Path, out: Path) -> list[str]:
    # A method's run files are written when all its runs are done, so the signal (sent once
    # method a's appear) must find methods b and c still to stream: 20 runs, not a report.
    methods = [f"a={checkpoint}", f"b={checkpoint}:random:0.5", f"c={checkpoint}:random:0.3"]
    return ["evaluate", "--data", str(sim), "--sequences", "00,01", "--seeds", "5", "--out",
            str(out), *(x for m in methods for x in ("--method", m)), "--no-plots",
            "--no-matched"]  # fmt: skip


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_interrupted_evaluate_leaves_nothing_and_a_rerun_finishes(sig, sim, checkpoint, tmp_path):
    out = tmp_path / "eval"
    proc = start(*evaluate_args(sim, checkpoint, out))
    # mid-run: the first run files exist in the hidden folder beside --out
    wait_for(lambda: any(tmp_path.glob(".eval.partial-*/runs/a/seed*/00_pred.txt")), proc)
    code, err = stop(proc, sig)
    if sig == signal.SIGINT:
        line = assert_one_interrupted_line(code, err)
        assert f"nothing was written to {out}" in line
        assert not list(tmp_path.glob(".eval.partial-*")), "Ctrl-C cleans its scratch folder"
    assert not out.exists()
    again = vsvio(*evaluate_args(sim, checkpoint, out))
    assert again.returncode == 0, again.stderr[-3000:]
    assert (out / "results.json").is_file() and (out / "report.md").is_file()
    if sig == signal.SIGKILL:  # the finished folder is kept unless --force replaces it
        refused = vsvio(*evaluate_args(sim, checkpoint, out))
        assert refused.returncode == 2 and "add --force" in refused.stderr
        replaced = vsvio(*evaluate_args(sim, checkpoint, out), "--force")
        assert replaced.returncode == 0, replaced.stderr[-3000:]


# --- pretrain-flow --------------------------------------------------------------------------

FLOW_SETS = [
    "train.epochs=4",
    "train.max_steps_per_epoch=3",
    "train.batch_size=2",
    "data.val_sequences=[]",
    "model.image_size=[64,128]",
    "data.augment.enabled=false",
]


@pytest.fixture(scope="module")
def flow_sim(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("flowsim") / "sim"
    done = vsvio("simulate", str(root), "--count", "1", "--frames", "12", "--resolution",
                 "64x128", "--flow")  # fmt: skip
    assert done.returncode == 0, done.stderr
    return root


def flow_args(root: Path, run: Path) -> list[str]:
    sets = [x for item in FLOW_SETS for x in ("--set", item)]
    return ["pretrain-flow", "--data", str(root), "--train-seqs", "00", "--out", str(run),
            "--no-progress", *sets]  # fmt: skip


@pytest.fixture(scope="module")
def flow_reference(flow_sim, tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("flowref") / "run"
    done = vsvio(*flow_args(flow_sim, run))
    assert done.returncode == 0, done.stderr[-3000:]
    return run


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_interrupted_pretrain_flow_leaves_no_flownet_and_resumes_exactly(
    sig, flow_sim, flow_reference, tmp_path
):
    run = tmp_path / "run"
    proc = start(*flow_args(flow_sim, run))
    epochs = Epochs(run)
    wait_for(lambda: epochs.poll() >= 2, proc)  # 2 of 4 epochs done
    code, err = stop(proc, sig)
    if sig == signal.SIGINT:
        line = assert_one_interrupted_line(code, err)
        assert f"vsvio pretrain-flow --resume {run}" in line
    assert not (run / "flownet.pt").exists(), "an unfinished run looks finished"
    again = vsvio("pretrain-flow", "--resume", str(run), "--no-progress")
    assert again.returncode == 0, again.stderr[-3000:]
    for name in ("flownet.pt", "last.pt"):
        assert_bit_identical(state(run / name)["state_dict"],
                             state(flow_reference / name)["state_dict"], name)  # fmt: skip
