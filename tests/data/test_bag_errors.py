"""What `vsvio import-bag` reports (dropped frames, IMU gaps, clock jumps) and what it refuses.

Every refusal is one line on stderr, exit code 2, and no sequence written.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers.rosbag import TOPICS, bag_path, write_bag
from vsvio.cli import main

NS0 = 1_650_000_000_000_000_000
FRAMES = 41  # 2 s at 20 Hz
IMU_SAMPLES = 420  # 2.1 s at 200 Hz, from 50 ms before the first frame


def recording(frames: int = FRAMES) -> dict:
    rng = np.random.default_rng(3)
    t_imu = -0.05 + np.arange(IMU_SAMPLES) / 200.0
    imu = np.column_stack(
        [np.sin(t_imu), np.cos(t_imu), 9.81 + 0 * t_imu, t_imu, -t_imu, 0 * t_imu]
    )
    return {
        "frame_ns": NS0 + np.arange(frames) * 50_000_000,
        "images": [rng.integers(0, 256, (6, 8), dtype=np.uint8) for _ in range(frames)],
        "imu_ns": NS0 + np.round(t_imu * 1e9).astype(np.int64),
        "imu": imu,
    }


def import_argv(bag: Path, out: Path, *extra: str) -> list[str]:
    topics = ["--image-topic", TOPICS["image"], "--imu-topic", TOPICS["imu"]]
    return ["import-bag", str(bag), "--out", str(out), *topics, *extra]


def refused(capsys, argv: list[str], *words: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, err
    assert "Traceback" not in err
    return err


def test_report_names_dropped_frames_imu_gaps_and_clock_jumps(tmp_path: Path, capsys) -> None:
    rec = recording()
    keep = np.ones(FRAMES, bool)
    keep[[10, 11]] = False  # two frames lost
    imu_keep = np.ones(IMU_SAMPLES, bool)
    imu_keep[200:206] = False  # 30 ms of IMU lost
    delay = np.full(FRAMES, 2_000_000)
    delay[30:] += 1_000_000_000  # the recorder's clock jumps by 1 s
    frame_ns = rec["frame_ns"].copy()
    frame_ns[20] = frame_ns[19]  # a camera driver that stamps one frame twice
    bag = write_bag(
        bag_path(tmp_path, "sqlite3"), "sqlite3", frame_ns[keep],
        [im for im, k in zip(rec["images"], keep, strict=True) if k],
        rec["imu_ns"][imu_keep], rec["imu"][imu_keep],
        receive_delay_ns={"image": delay[keep]},
    )  # fmt: skip
    out = tmp_path / "kitti"
    assert main(import_argv(bag, out, "--json")) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == FRAMES - 3 and report["duplicate_stamps"] == {TOPICS["image"]: 1}
    assert [(g["missing"], round(g["start_s"], 3)) for g in report["dropped_frames"]] == [
        (2, 0.45),  # frames 10 and 11 (and the repeated 20 drops one more gap's frame)
        (1, 0.95),
    ]
    (gap,) = report["imu_gaps"]
    assert gap["missing"] == 6 and gap["duration_s"] == pytest.approx(0.035)
    (jump,) = report["clock_jumps"]
    assert jump["topic"] == TOPICS["image"] and jump["jump_s"] == pytest.approx(1.0)
    assert jump["at_s"] == pytest.approx(1.5)
    assert (out / "sequences/00/import.yaml").read_text().count("clock_jumps") == 1


def test_stamps_receive_takes_the_bag_times(tmp_path: Path, capsys) -> None:
    rec = recording()
    zero = np.zeros(FRAMES, np.int64)  # a driver that never fills header.stamp
    bag = write_bag(bag_path(tmp_path, "mcap"), "mcap", zero, rec["images"], rec["imu_ns"],
                    rec["imu"], receive_delay_ns={"image": rec["frame_ns"]})  # fmt: skip
    refused(capsys, import_argv(bag, tmp_path / "a"), "no header stamps", "--stamps receive")
    assert not (tmp_path / "a" / "sequences").exists()


def _cut_in_half(path: Path) -> None:
    target = path if path.is_file() else next(path.glob("*.mcap"))
    target.write_bytes(target.read_bytes()[: target.stat().st_size // 2])


def _imu_stops(rec: dict) -> None:
    t = rec["imu_ns"]
    keep = (t < NS0 + 500_000_000) | (t >= NS0 + 1_500_000_000)
    rec["imu_ns"], rec["imu"] = t[keep], rec["imu"][keep]


def _goes_back(rec: dict) -> None:
    """Frame 5's header stamp jumps back; the recorder still writes it in its turn."""
    rec["frame_ns"] = rec["frame_ns"].copy()
    rec["frame_ns"][5] -= 150_000_000
    rec["delay"] = np.zeros(FRAMES, np.int64)
    rec["delay"][5] = 150_000_000


# case → (storage, change to the recording, write options, change to the bag, argv, words)
BAD = {
    "missing-topic": ("mcap", None, {}, None, ["--image-topic", "/left"],
                      ["no topic '/left'", "/cam0/image_raw (Image)", "/imu0 (Imu)"]),
    "wrong-type": ("mcap", None, {}, None, ["--imu-topic", TOPICS["image"]],
                   ["topic '/cam0/image_raw' is sensor_msgs/msg/Image", "sensor_msgs/msg/Imu"]),
    "encoding": ("mcap", None, {"encoding": "bayer_rggb8"}, None, [],
                 ["unsupported image encoding 'bayer_rggb8'"]),
    "empty-imu": ("sqlite3", None, {"imu_messages": False}, None, [],
                  ["topic '/imu0' has no messages"]),
    "truncated-ros1": ("ros1", None, {}, _cut_in_half, [], ["cannot read bag"]),
    "truncated-mcap": ("mcap", None, {}, _cut_in_half, [], ["cannot read"]),
    "no-overlap": ("mcap", lambda r: r.update(imu_ns=r["imu_ns"] + 100 * 10**9), {}, None, [],
                   ["fewer than 2 camera frames lie inside the IMU/GT span"]),
    "imu-stops": ("mcap", _imu_stops, {}, None, [],
                  ["the IMU stops for 1.005 s", "--start/--duration"]),
    "goes-back": ("ros1", _goes_back, {}, None, [],
                  ["header stamps go back by 0.100000 s at message 5", "clock jump"]),
    "vehicle-without-calib": ("mcap", None, {}, None, ["--imu-frame", "vehicle"],
                              ["--imu-frame vehicle needs the camera-IMU extrinsic"]),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_bags_are_one_line_and_exit_2(tmp_path: Path, capsys, case: str) -> None:
    storage, change, options, damage, argv_extra, words = BAD[case]
    rec = recording()
    if change is not None:
        change(rec)
    path = write_bag(bag_path(tmp_path, storage), storage, rec["frame_ns"], rec["images"],
                     rec["imu_ns"], rec["imu"], receive_delay_ns={"image": rec.get("delay", 0)},
                     **options)  # fmt: skip
    if damage is not None:
        damage(path)
    out = tmp_path / "kitti"
    argv = import_argv(path, out)
    for flag, value in zip(argv_extra[::2], argv_extra[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    refused(capsys, argv, *words)
    assert not (out / "sequences").exists()


def test_frames_must_keep_one_size(tmp_path: Path, capsys) -> None:
    rec = recording()
    rec["images"][7] = np.zeros((8, 8), np.uint8)  # the driver switched resolution
    path = write_bag(bag_path(tmp_path, "mcap"), "mcap", rec["frame_ns"], rec["images"],
                     rec["imu_ns"], rec["imu"])  # fmt: skip
    out = tmp_path / "kitti"
    refused(capsys, import_argv(path, out), "frame 7 is 8×8 grey but frame 0 is 6×8 grey")
    assert not (out / "sequences/00").exists() and not any(out.rglob("*.mat"))
    assert not any(p.name.startswith(".") for p in (out / "sequences").iterdir())  # no leftovers


def test_a_missing_bag_is_one_line(tmp_path: Path, capsys) -> None:
    refused(capsys, import_argv(tmp_path / "nope.bag", tmp_path / "out"), "does not exist")


def test_without_rosbags_the_command_says_what_to_install(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags → ImportError
    refused(
        capsys,
        import_argv(tmp_path / "x.bag", tmp_path / "out"),
        'pip install -e ".[ros]" from a clone',
    )
