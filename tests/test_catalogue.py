"""A catalogue of bad inputs, each tried through the command line as a user would.

Every case damages a copy of a small simulated dataset (or gives a bad option) and runs one
``vsvio`` command. Each must exit with code 2 and print one ``error:`` line that names the
file or value and the problem, with no traceback, and leave the folder it worked in exactly
as it found it: no partial output, no half-written run or report.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from vsvio.cli import main
from vsvio.data.imu_io import read_imu_mat, write_imu_mat
from vsvio.trajectory_io import read_kitti, write_kitti

FRAMES = 24
LOG_PREFIXES = (
    "INFO ",
    "WARNING ",
    "DEBUG ",
    "training on ",
    "validating on ",
    "threads: ",
    "dtype auto → ",
)  # the engine choice says what auto picked


@pytest.fixture(autouse=True)
def _restore_logging(restore_vsvio_logging):
    """Every test here runs the CLI, which installs a log handler (tests/conftest.py)."""


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict[str, Path]:
    """A two-sequence simulated dataset and checkpoints, made once (copied by each case)."""
    from vsvio.model import build_model, save_checkpoint
    from vsvio.sim import simulate

    root = tmp_path_factory.mktemp("catalogue")
    simulate(root / "data", names=["00", "01"], frames=FRAMES, resolution=(32, 64), seed=4)
    torch.manual_seed(0)
    save_checkpoint(root / "tiny.pt", build_model("tiny"))
    save_checkpoint(root / "wide.pt", build_model("tiny", lstm_hidden=64))
    return {"data": root / "data", "tiny": root / "tiny.pt", "wide": root / "wide.pt"}


@dataclass
class Case:
    """One bad input: ``setup(work, base)`` prepares ``work`` and returns the argv."""

    id: str
    setup: Callable[[Path, dict[str, Path]], list[str]]
    needle: str  # must appear in the error line (the file or value, and the problem)


def _data(work: Path, base: dict[str, Path]) -> Path:
    shutil.copytree(base["data"], work / "data")
    return work / "data"


def _check(edit: Callable[[Path], object], *extra: str) -> Callable:
    """``vsvio data check DATA`` after ``edit(DATA)``."""

    def setup(work: Path, base: dict[str, Path]) -> list[str]:
        root = _data(work, base)
        edit(root)
        return ["data", "check", str(root), *extra]

    return setup


def _frame(root: Path, k: int, seq: str = "00") -> Path:
    return root / "sequences" / seq / "image_2" / f"{k:06d}.png"


def _save(path: Path, shape: tuple[int, ...]) -> None:
    Image.fromarray(np.full(shape, 90, dtype=np.uint8)).save(path)


def _imu_edit(change: Callable[[np.ndarray], np.ndarray]) -> Callable[[Path], None]:
    def edit(root: Path) -> None:
        path = root / "imus" / "00.mat"
        write_imu_mat(path, change(read_imu_mat(path)))

    return edit


def _set_value(row: int, column: int, value: float) -> Callable[[np.ndarray], np.ndarray]:
    def change(imu: np.ndarray) -> np.ndarray:
        imu[row, column] = value
        return imu

    return change


def _times(values: list[float]) -> Callable[[Path], None]:
    def edit(root: Path) -> None:
        (root / "sequences/00/times.txt").write_text("".join(f"{t:.6e}\n" for t in values))

    return edit


def _euroc(edit_lines: Callable[[list[str]], list[str]]) -> Callable:
    def setup(work: Path, base: dict[str, Path]) -> list[str]:
        from helpers.euroc import write_euroc
        from vsvio.data.kitti import KITTIOdometry

        seq = KITTIOdometry(base["data"], ["00"])["00"]
        folder = write_euroc(work / "euroc" / "S00", seq)
        csv = folder / "mav0/cam0/data.csv"
        csv.write_text("\n".join(edit_lines(csv.read_text().splitlines())) + "\n")
        return ["data", "check", str(work / "euroc"), "--dataset", "euroc"]

    return setup


def _swap_names(lines: list[str]) -> list[str]:
    a, b = lines[3].split(","), lines[4].split(",")
    lines[3], lines[4] = f"{a[0]},{b[1]}", f"{b[0]},{a[1]}"
    return lines


def _simulate(*options: str, imu_rows: int | None = None) -> Callable:
    """``vsvio simulate WORK/out --trajectory DATA/poses/00.txt OPTIONS``."""

    def setup(work: Path, base: dict[str, Path]) -> list[str]:
        argv = ["simulate", str(work / "out"), "--trajectory", str(base["data"] / "poses/00.txt")]
        if imu_rows is not None:
            write_imu_mat(work / "imu.mat", np.zeros((imu_rows, 6)))
            argv += ["--imu", str(work / "imu.mat")]
        return [*argv, "--resolution", "16x32", *options]

    return setup


def _train(*options: str, edit: Callable[[Path], object] | None = None) -> Callable:
    """``vsvio train`` on a copy of the data into the new run folder WORK/run."""

    def setup(work: Path, base: dict[str, Path]) -> list[str]:
        root = _data(work, base)
        if edit is not None:
            edit(root)
        seqs = ["--train-seqs", "00", "--val-seqs", "01"]
        argv = ["train", "--data", str(root), *seqs, "--out", str(work / "run"), "--no-progress"]
        return [*argv, "--set", "train.batch_size=2", *options]

    return setup


def _replace_first_number(path: Path, line: int, value: str) -> None:
    lines = path.read_text().splitlines()
    lines[line] = " ".join([value, *lines[line].split()[1:]])
    path.write_text("\n".join(lines) + "\n")


def _truncate(path: Path, keep: int) -> None:
    path.write_bytes(path.read_bytes()[:keep])


def _evaluate(
    *options: str, method: str = "a=TINY", seeds: str = "1", sequences: str = "01"
) -> Callable:
    """``vsvio evaluate`` of the checkpoint(s) on sequence 01 into WORK/eval."""

    def setup(work: Path, base: dict[str, Path]) -> list[str]:
        shutil.copy(base["tiny"], work / "tiny.pt")
        shutil.copy(base["wide"], work / "wide.pt")
        spec = method.replace("TINY", str(work / "tiny.pt")).replace("WIDE", str(work / "wide.pt"))
        spec = spec.replace("WORK", str(work))
        argv = ["evaluate", "--data", str(base["data"]), "--sequences", sequences, "--seeds", seeds]
        argv += ["--method", spec, "--out", str(work / "eval"), "--no-plots", "--no-matched"]
        out = [*argv, *options]
        return [x.replace("WORK", str(work)) for x in out]

    return setup


def _with(prepare: Callable[[Path], object], setup: Callable) -> Callable:
    def wrapped(work: Path, base: dict[str, Path]) -> list[str]:
        argv = setup(work, base)
        prepare(work)
        return argv

    return wrapped


def _export_folder(work: Path, manifest: str = '{"format": "vsvio-onnx", "version": 1}') -> None:
    """A folder that says it is a ``vsvio export`` (the refusals read no graph)."""
    (work / "graphs").mkdir()
    (work / "graphs" / "vsvio_onnx.json").write_text(manifest)


def _damaged_checkpoint(work: Path) -> None:
    _truncate(work / "tiny.pt", 5000)


def _junk_checkpoint(work: Path) -> None:
    (work / "tiny.pt").write_text("weights, honestly\n")


def _other_architecture(work: Path) -> None:
    """The wide model's weights under the tiny model's config."""
    tiny = torch.load(work / "tiny.pt", weights_only=True)
    tiny["state_dict"] = torch.load(work / "wide.pt", weights_only=True)["state_dict"]
    torch.save(tiny, work / "tiny.pt")


def _used_out(work: Path, name: str = "eval") -> None:
    (work / name).mkdir()
    (work / name / "notes.txt").write_text("my own notes\n")


def _run(*options: str, checkpoint: str = "TINY") -> Callable:
    def setup(work: Path, base: dict[str, Path]) -> list[str]:
        shutil.copy(base["tiny"], work / "tiny.pt")
        ckpt = checkpoint.replace("TINY", str(work / "tiny.pt")).replace("WORK", str(work))
        argv = ["run", "--checkpoint", ckpt, "--data", str(base["data"]), "--sequence", "01"]
        return [*argv, "--out", str(work / "run01"), *options]

    return setup


CASES = [
    # --- wrong data never loads silently (data check) ---------------------------------
    Case(
        "renamed-frame",
        _check(lambda r: _frame(r, 3).rename(_frame(r, 99))),
        "000003.png: frame 3 is missing, but 000099.png exists",
    ),
    Case(
        "unpadded-name",
        _check(lambda r: shutil.copy(_frame(r, 9), _frame(r, 0).with_name("9.png"))),
        "image_2/9.png: numbered with a different width",
    ),
    Case(
        "stray-file",
        _check(lambda r: shutil.copy(_frame(r, 2), _frame(r, 0).with_name("copy.png"))),
        "image_2/copy.png: not a frame file",
    ),
    Case(
        "mixed-suffix-case",
        _check(lambda r: _frame(r, 4).rename(_frame(r, 4).with_suffix(".PNG"))),
        "000004.PNG: suffix differs",
    ),
    Case(
        "frame-size-changes",
        _check(lambda r: _save(_frame(r, 5, "01"), (31, 64, 3))),
        "01/image_2/000005.png: 64×31 RGB, but 000000.png is 64×32 RGB",
    ),
    Case(
        "colour-mode-changes",
        _check(lambda r: _save(_frame(r, 6), (32, 64))),
        "000006.png: 64×32 L, but 000000.png is 64×32 RGB",
    ),
    Case(
        "times-missing",
        _check(lambda r: (r / "sequences/00/times.txt").unlink()),
        "00/times.txt: missing",
    ),
    Case(
        "uneven-frame-spacing",
        _check(_times([0.1 * k + (0.1 if k >= 7 else 0.0) for k in range(FRAMES)])),
        "times.txt: frame 7 comes 0.2 s after frame 6",
    ),
    Case(
        "times-not-increasing",
        _check(_times([0.1 * k if k != 5 else 0.3 for k in range(FRAMES)])),
        "times.txt:6: timestamps do not increase",
    ),
    Case(
        "calib-key-repeated",
        _check(
            lambda r: (r / "sequences/00/calib.txt").write_text(
                (r / "sequences/00/calib.txt").read_text() + "P2: " + "0 " * 12 + "\n"
            )
        ),
        "P2 is given twice",
    ),
    Case(
        "truncated-png",
        _check(lambda r: _truncate(_frame(r, 8), 200)),
        "000008.png: cannot decode image",
    ),
    Case("nan-imu", _check(_imu_edit(_set_value(40, 2, np.nan))), "00.mat: non-finite IMU"),
    Case("inf-imu", _check(_imu_edit(_set_value(7, 4, np.inf))), "00.mat: non-finite IMU"),
    Case(
        "imu-shorter-than-frames",
        _check(_imu_edit(lambda imu: imu[:-10])),
        "00.mat: 221 IMU rows fit 23 frames, but",
    ),
    Case(
        "poses-fewer-than-frames",
        _check(lambda r: write_kitti(r / "poses/01.txt", read_kitti(r / "poses/01.txt")[:-1])),
        "01.txt: 23 poses, but",
    ),
    Case(
        "pose-not-finite",
        _check(lambda r: _replace_first_number(r / "poses/00.txt", 2, "nan")),
        "poses/00.txt:3: non-finite value",
    ),
    Case(
        "unknown-sequence",
        _check(lambda r: None, "--sequences", "07"),
        "no sequence '07'; the dataset has 00, 01",
    ),
    Case(
        "unknown-dataset",
        _check(lambda r: None, "--dataset", "kiti"),
        "unknown dataset 'kiti'; did you mean 'kitti'?",
    ),
    Case(
        "euroc-name-disagrees-with-timestamp",
        _euroc(_swap_names),
        "data.csv:4: file",
    ),
    Case(
        "euroc-frame-listed-twice",
        _euroc(lambda lines: [*lines[:3], lines[2], *lines[3:]]),
        "is listed twice (first on line 3)",
    ),
    Case(
        "euroc-data-read-as-kitti",
        lambda work, base: (
            _euroc(lambda lines: lines)(work, base),
            ["data", "check", str(work / "euroc")],
        )[1],
        "not a KITTI-layout dataset (no sequences/ or imus/ folder); it looks like EuRoC "
        "data (mav0/): add --dataset euroc",
    ),
    Case(
        "run-data-is-a-sequence-folder",
        lambda work, base: [
            "run",
            "--checkpoint",
            "sim-tiny-adaptive",
            "--sequence",
            "00",
            "--data",
            str(_data(work, base) / "sequences" / "00"),
            "--out",
            str(work / "r"),
        ],  # fmt: skip
        "it looks like one KITTI sequence folder: give the dataset root, --data ",
    ),
    Case(
        "kitti-data-read-as-euroc",
        _check(lambda r: None, "--dataset", "euroc"),
        "no EuRoC sequence (no mav0/ folder); it looks like a KITTI-layout dataset",
    ),
    # --- simulate ---------------------------------------------------------------------
    Case(
        "simulate-imu-longer-than-trajectory",
        _simulate(imu_rows=10 * FRAMES + 1 + 50),
        "imu.mat: 291 IMU samples, but",
    ),
    Case(
        "simulate-frames-beyond-trajectory",
        _simulate("--frames", "999"),
        f"--frames 999, but the file has {FRAMES} poses",
    ),
    Case(
        "simulate-output-not-writable",
        lambda work, base: (
            (work / "afile").write_text("x"),
            ["simulate", str(work / "afile" / "out"), "--frames", "3", "--resolution", "16x32"],
        )[1],
        "afile is a file, not a folder",
    ),
    Case(
        "simulate-bad-resolution",
        lambda work, base: ["simulate", str(work / "o"), "--resolution", "64by208"],
        "--resolution '64by208'",
    ),
    Case(
        "simulate-threads-zero",
        lambda work, base: ["simulate", str(work / "o"), "--frames", "3", "--threads", "0"],
        "--threads 0: give 1 or more",
    ),
    Case(
        "demo-threads-negative",
        lambda work, base: ["demo", "--out", str(work / "demo"), "--threads", "-1"],
        "--threads -1: give 1 or more",
    ),
    # --- train ------------------------------------------------------------------------
    Case(
        "train-flownet-missing",
        _train("--set", "train.flownet=WORK_NOPE"),
        "nope.pth",
    ),
    Case(
        "train-undecodable-frame",
        _train(edit=lambda r: _truncate(_frame(r, 11), 150)),
        "00/image_2/000011.png: damaged image file",
    ),
    Case(
        "train-unknown-key",
        _train("--set", "train.batchsize=4"),
        "'train.batchsize=4': unknown key 'batchsize' in train; did you mean 'train.batch_size'?",
    ),
    Case(
        "train-stage-key-typo",
        _train("--set", "train.stages.warmup.epoch=1"),
        "did you mean 'train.stages.warmup.epochs'?",
    ),
    Case(
        "train-wrong-type",
        _train("--set", "train.seed=abc"),
        "'train.seed=abc'",
    ),
    Case(
        "train-unknown-selection",
        _train("--baseline", "regualr:5"),
        "unknown selection 'regualr:5'; did you mean 'regular:5'?",
    ),
    Case(
        "train-init-from-another-architecture",
        lambda work, base: [*_train()(work, base), "--init-from", str(base["wide"])],
        "wide.pt: its model config differs",
    ),
    Case(
        "train-preset-sequences-absent",
        lambda work, base: [
            "train",
            "--data",
            str(_data(work, base)),
            "--out",
            str(work / "run"),
        ],  # fmt: skip
        "--val-seqs not given, and the tiny preset names 02",
    ),
    Case(
        "train-validates-on-a-training-drive",
        lambda work, base: [
            "train",
            "--data",
            str(_data(work, base)),
            "--train-seqs",
            "00,01",
            "--val-seqs",
            "01",
            "--out",
            str(work / "run"),
        ],  # fmt: skip
        "--val-seqs 01: 01 is also in --train-seqs; validating on a training drive",
    ),
    Case("train-threads-zero", _train("--threads", "0"), "train.threads"),
    Case(
        "train-resume-foreign-folder",
        lambda work, base: (
            (work / "mine").mkdir(),
            ["train", "--resume", str(work / "mine")],
        )[1],
        "mine: not a vsvio run folder",
    ),
    Case(
        "train-unknown-sequence",
        lambda work, base: [
            "train",
            "--data",
            str(_data(work, base)),
            "--train-seqs",
            "00,05",
            "--val-seqs",
            "01",
            "--out",
            str(work / "run"),
        ],  # fmt: skip
        "no sequence '05'; the dataset has 00, 01",
    ),
    # --- evaluate and run -------------------------------------------------------------
    Case(
        "evaluate-seeds-not-a-number",
        _evaluate(seeds="three"),
        "Invalid value for '--seeds'",
    ),
    Case(
        "run-unknown-option",
        _run("--treads", "1"),
        "No such option: --treads",
    ),
    Case(
        "run-missing-option",
        lambda work, base: ["run", "--data", str(base["data"]), "--sequence", "01"],
        "Missing option '--checkpoint'",
    ),
    Case("evaluate-zero-seeds", _evaluate(seeds="0"), "--seeds 0: need at least one seed"),
    Case(
        "evaluate-selection-typo",
        _evaluate(method="a=TINY:regualr:5"),
        "unknown selection 'regualr:5'; did you mean 'regular:5'?",
    ),
    Case(
        "evaluate-selection-typo-on-a-shipped-model",
        _evaluate(method="a=sim-tiny-adaptive:learnd"),
        "unknown selection 'learnd'; did you mean 'learned'?",
    ),
    Case(
        "evaluate-random-without-p-on-a-shipped-model",
        _evaluate(method="a=sim-tiny-adaptive:random"),
        "selection 'random': write random:P",
    ),
    Case(
        "evaluate-truncated-checkpoint",
        _with(_damaged_checkpoint, _evaluate()),
        "tiny.pt: not a readable torch checkpoint",
    ),
    Case(
        "evaluate-not-a-checkpoint",
        _with(_junk_checkpoint, _evaluate()),
        "tiny.pt: not a PyTorch checkpoint",
    ),
    Case(
        "evaluate-checkpoint-of-another-architecture",
        _with(_other_architecture, _evaluate()),
        "tiny.pt: weights do not fit its model config: 10 tensor(s) of another shape, e.g.",
    ),
    Case(
        "evaluate-checkpoint-is-a-folder",
        _evaluate(method="a=WORK"),
        "is a folder, not a checkpoint file; it holds tiny.pt, wide.pt",
    ),
    Case(
        "evaluate-out-used",
        _with(_used_out, _evaluate()),
        "eval: folder exists and is not empty; add --force",
    ),
    Case(
        "evaluate-force-on-a-foreign-folder",
        _with(_used_out, _evaluate("--force")),
        "eval: not a vsvio evaluation folder (no results.json)",
    ),
    Case(
        "evaluate-out-is-a-file",
        _with(lambda work: (work / "eval").write_text("x"), _evaluate()),
        "eval is a file, not a folder",
    ),
    Case(
        "evaluate-unknown-sequence",
        _evaluate(sequences="07"),
        "no sequence '07'; the dataset has 00, 01",
    ),
    Case(
        "evaluate-degrade-unknown-mode",
        _evaluate("--degrade", "blurr:5"),
        "--degrade 'blurr:5': unknown fault mode 'blurr'; did you mean 'blur'?",
    ),
    Case(
        "evaluate-degrade-frames-beyond-the-sequence",
        _evaluate("--degrade", "freeze@20-30"),
        f"--degrade freeze:1@20-30: frames beyond the {FRAMES} frames",
    ),
    Case(
        "evaluate-degrade-level-out-of-range",
        _evaluate("--degrade", "occlusion:2"),
        "LEVEL must be > 0 and ≤ 1, got 2",
    ),
    Case(
        "run-checkpoint-is-a-folder",
        _run(checkpoint="WORK"),
        "is a folder, not a checkpoint file; it holds tiny.pt",
    ),
    Case(
        "run-export-folder-on-the-reference-engine",
        _with(_export_folder, _run(checkpoint="WORK/graphs")),
        "graphs: an ONNX export (vsvio_onnx.json), not a checkpoint; only the onnx engine runs it",
    ),
    Case(
        "run-export-folder-that-is-not-vsvios",
        _with(
            lambda work: _export_folder(work, '{"format": "other"}'),
            _run("--engine", "onnx", checkpoint="WORK/graphs"),
        ),  # fmt: skip
        "vsvio_onnx.json: not a vsvio ONNX manifest",
    ),
    Case(
        "evaluate-export-folder-on-the-reference-engine",
        _with(_export_folder, _evaluate(method="a=WORK/graphs")),
        "graphs: an ONNX export (vsvio_onnx.json), not a checkpoint; only the onnx engine",
    ),
    Case(
        "evaluate-oracle-on-an-export-folder",
        _with(_export_folder, _evaluate("--engine", "onnx", method="a=WORK/graphs:oracle:0.2")),
        "the oracle steps the torch model both ways at every gap, which an ONNX export",
    ),
    Case(
        "export-asl-over-an-existing-folder",
        _with(
            lambda work: _used_out(work, "asl"),
            lambda work, base: [
                "export-asl",
                "--data",
                str(base["data"]),
                "--sequence",
                "00",
                "--out",
                str(work / "asl"),
            ],
        ),  # fmt: skip
        "asl: already exists; pass --force to replace it",
    ),
    Case(
        "run-out-used",
        _with(lambda work: _used_out(work, "run01"), _run()),
        "run01: folder exists and is not empty; add --force",
    ),
    Case(
        "run-force-on-a-foreign-folder",
        _with(lambda work: _used_out(work, "run01"), _run("--force")),
        "run01: not a vsvio run folder (no run.json)",
    ),
    Case(
        "run-imu-with-gravity-on-x",
        lambda work, base: (
            _imu_edit(lambda imu: imu[:, [2, 1, 0, 5, 4, 3]])(_data(work, base)),
            [
                "run",
                "--checkpoint",
                "sim-tiny-full",
                "--data",
                str(work / "data"),
                "--sequence",
                "00",
                "--out",
                str(work / "r"),
            ],
        )[1],  # fmt: skip
        "gravity is along +x of its IMU, but the model was trained with gravity along +z",
    ),
    Case(
        "run-selection-typo",
        _run("--selection", "fulll"),
        "--selection 'fulll': unknown selection 'fulll'; did you mean 'full'?",
    ),
    Case(
        "info-truncated-checkpoint",
        lambda work, base: (
            shutil.copy(base["tiny"], work / "t.pt"),
            _truncate(work / "t.pt", 3000),
            ["info", "--checkpoint", str(work / "t.pt")],
        )[2],
        "t.pt: not a readable torch checkpoint",
    ),
    Case(
        "metrics-lengths-differ",
        lambda work, base: (
            write_kitti(work / "short.txt", read_kitti(base["data"] / "poses/00.txt")[:-3]),
            ["metrics", str(base["data"] / "poses/00.txt"), str(work / "short.txt")],
        )[1],
        "short.txt: 21 poses, but",
    ),
    Case(
        "metrics-neither-kitti-nor-tum",
        lambda work, base: (
            (work / "est.txt").write_text("0 1 2 3 4 5 6\n"),
            ["metrics", str(base["data"] / "poses/00.txt"), str(work / "est.txt")],
        )[1],
        "est.txt: 7 numbers on the first line; expected KITTI (12",
    ),
    Case(
        "metrics-tum-pairs-none-in-time",
        lambda work, base: (
            (work / "a.tum").write_text("".join(f"{k} 0 0 {k} 0 0 0 1\n" for k in range(5))),
            (work / "b.tum").write_text("".join(f"{k + 50} 0 0 {k} 0 0 0 1\n" for k in range(5))),
            ["metrics", str(work / "a.tum"), str(work / "b.tum")],
        )[2],
        "b.tum: no pose pairs in time with the ground truth",
    ),
]


def snapshot(folder: Path) -> dict[str, tuple]:
    """Every file and folder under ``folder`` with its size and modification time."""
    out = {}
    for path in sorted(folder.rglob("*")):
        st = path.stat()
        out[str(path.relative_to(folder))] = (path.is_dir(), st.st_size if path.is_file() else 0,
                                              st.st_mtime_ns if path.is_file() else 0)  # fmt: skip
    return out


def test_the_catalogue_is_large_enough():
    assert len(CASES) >= 30 and len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(case: Case, base, tmp_path, capsys):
    work = tmp_path / "work"
    work.mkdir()
    argv = [a.replace("WORK_NOPE", str(work / "nope.pth")) for a in case.setup(work, base)]
    before, base_before = snapshot(work), snapshot(base["data"])
    code = main(argv)
    captured = capsys.readouterr()
    err_lines = [line for line in captured.err.splitlines() if line.strip()]
    errors = [line for line in err_lines if line.startswith("error:")]
    assert code == 2, (argv, captured.err)
    assert "Traceback" not in captured.err + captured.out
    assert len(errors) == 1 and err_lines[-1] == errors[0], captured.err
    # before it, only log records (and their wrapped continuation lines)
    assert all(line.startswith(LOG_PREFIXES) or line[0] == " " for line in err_lines[:-1])
    assert case.needle in errors[0], errors[0]
    assert snapshot(work) == before, "the command left output behind"
    assert snapshot(base["data"]) == base_before
