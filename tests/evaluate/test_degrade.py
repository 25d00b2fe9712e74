"""Sensor faults: parsing, each mode against a hand-worked or statistical expectation, ranges."""

from __future__ import annotations

import numpy as np
import pytest

from vsvio.data.sequence import Sequence
from vsvio.errors import EvaluationError
from vsvio.evaluate.degrade import (
    DEG,
    MODES,
    DegradedSequence,
    Fault,
    degrade_imu,
    fault_rng,
    gaussian_noise,
    imu_bias,
    imu_drop,
    imu_shift,
    imu_white_noise,
    motion_blur,
    occlude,
    parse_fault,
    parse_faults,
    sample_mask,
    scale_brightness,
)


@pytest.mark.parametrize(
    ("text", "mode", "level", "frames", "spec"),
    [
        ("blur", "blur", 9, None, "blur:9"),
        ("blur:15@200-260", "blur", 15, ((200, 260),), "blur:15@200-260"),
        ("noise:12.5@50,10-20", "noise", 12.5, ((10, 20), (50, 50)), "noise:12.5@10-20,50"),
        ("freeze@3-5", "freeze", 1.0, ((3, 5),), "freeze:1@3-5"),
        ("IMU-Shift:-3", "imu-shift", -3, None, "imu-shift:-3"),
        ("imu-bias:0.1", "imu-bias", 0.1, None, "imu-bias:0.1"),
    ],
)
def test_parse(text, mode, level, frames, spec):
    fault = parse_fault(text)
    assert (fault.mode, fault.level, fault.frames, fault.spec) == (mode, level, frames, spec)
    assert parse_fault(fault.spec) == fault  # the canonical text round-trips


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("blurr:3", "unknown fault mode 'blurr'; did you mean 'blur'?"),
        ("fog", "unknown fault mode 'fog' (modes: blackout"),
        ("blur:1", "LEVEL must be ≥ 2"),
        ("blur:2.5", "whole number"),
        ("occlusion:1.5", "LEVEL must be > 0 and ≤ 1"),
        ("noise:abc", "LEVEL 'abc' is not a number"),
        ("imu-drop:1", "imu-drop"),  # every sample lost would leave no IMU at all
        ("imu-bias:0", "LEVEL 0 changes nothing"),
        ("blur@20-10", "frames '20-10' must be FIRST-LAST"),
        ("blur@x", "frames 'x'"),
        ("blur@-3", "frames '-3'"),
    ],
)
def test_parse_errors_name_the_text(text, message):
    if text == "imu-drop:1":  # P = 1 is allowed: the whole range repeats its first sample
        assert parse_fault(text).level == 1.0
        return
    with pytest.raises(EvaluationError, match=message.replace("(", r"\(").replace("?", r"\?")):
        parse_fault(text)


def test_a_fault_given_twice_is_refused():
    with pytest.raises(EvaluationError, match="blur:9 is given twice"):
        parse_faults(["blur", "blur:9"])


def test_every_mode_has_a_valid_default():
    for name, mode in MODES.items():
        assert parse_fault(name).level == mode.default


def image(h=20, w=30) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_brightness_and_blackout_by_hand():
    img = np.full((2, 2, 3), 100, np.uint8)
    assert (scale_brightness(img, 0.3) == 30).all() and (scale_brightness(img, 3.0) == 255).all()
    seq = tiny_sequence(4)
    frames = list(DegradedSequence(seq, [parse_fault("blackout@1-2")]).frames())
    assert [int(f.image.max() == 0) for f in frames] == [0, 1, 1, 0]


def test_motion_blur_spreads_a_line_over_its_length():
    img = np.zeros((4, 21, 3), np.uint8)
    img[:, 10] = 255
    out = motion_blur(img, 5)
    assert (out[:, 8:13] == 51).all()  # 255 / 5 on the 5 columns around the line
    assert (out[:, :8] == 0).all() and (out[:, 13:] == 0).all()


def test_gaussian_noise_has_its_standard_deviation():
    flat = np.full((200, 200, 3), 128, np.uint8)
    out = gaussian_noise(flat, 20.0, np.random.default_rng(1)).astype(float) - 128
    assert out.std() == pytest.approx(20.0, rel=0.02) and abs(out.mean()) < 0.3


def test_occlusion_covers_at_most_its_share():
    img = np.zeros((60, 90, 3), np.uint8)
    shares = [(occlude(img, 0.3, np.random.default_rng(s)) == 128).all(axis=2).mean()
              for s in range(20)]  # fmt: skip
    assert max(shares) <= 0.3 + 0.02 and np.mean(shares) > 0.2


def tiny_sequence(n: int = 8) -> Sequence:
    rng = np.random.default_rng(3)
    imu = rng.normal(size=(10 * (n - 1) + 1, 6))
    paths = [f"/nonexistent/{k:06d}.png" for k in range(n)]
    seq = Sequence("07", paths, imu, 0.1 * np.arange(n), np.repeat(np.eye(4)[None], n, 0))
    images = [np.full((4, 6, 3), 10 * k + 5, np.uint8) for k in range(n)]
    seq.load_image = lambda k: images[k]  # type: ignore[method-assign]
    return seq


def test_freeze_repeats_the_last_delivered_frame():
    seq = tiny_sequence()
    out = [f.image[0, 0, 0] for f in DegradedSequence(seq, [parse_fault("freeze@3-5")]).frames()]
    assert out == [5, 15, 25, 25, 25, 25, 65, 75]


def test_imu_faults_by_hand():
    imu = np.arange(40.0 * 6).reshape(40, 6)
    everywhere = np.ones(40, dtype=bool)
    biased = imu_bias(imu, 0.5, everywhere)
    np.testing.assert_allclose(biased - imu, np.tile([0.5] * 3 + [0.5 * DEG] * 3, (40, 1)))
    shifted = imu_shift(imu, 3, everywhere)
    np.testing.assert_array_equal(shifted[3:], imu[:-3])
    np.testing.assert_array_equal(shifted[:3], np.repeat(imu[:1], 3, 0))  # clamped
    np.testing.assert_array_equal(imu_shift(imu, -2, everywhere)[:-2], imu[2:])
    dropped = imu_drop(imu, 0.5, np.random.default_rng(0), everywhere)
    kept = (dropped == imu).all(axis=1)
    assert kept[0] and 0.3 < 1 - kept.mean() < 0.7
    for i in np.flatnonzero(~kept):  # a lost sample repeats the last received one
        assert (dropped[i] == imu[np.flatnonzero(kept[:i])[-1]]).all()


def test_imu_white_noise_has_its_standard_deviation_per_sensor():
    imu = np.zeros((20000, 6))
    noise = imu_white_noise(imu, 0.5, np.random.default_rng(2), np.ones(20000, dtype=bool))
    np.testing.assert_allclose(noise.std(axis=0), [0.5] * 3 + [0.5 * DEG] * 3, rtol=0.03)


def test_sample_mask_covers_the_gaps_that_end_in_the_range():
    mask = sample_mask(parse_fault("imu-bias@2-3"), 51)
    assert np.flatnonzero(mask).tolist() == list(range(11, 31))  # gaps 1→2 and 2→3
    assert sample_mask(parse_fault("imu-bias@0-1"), 51).nonzero()[0].tolist() == list(range(11))


def test_imu_faults_limited_to_frames_leave_the_rest_alone():
    seq = tiny_sequence()
    degraded = DegradedSequence(seq, [parse_fault("imu-noise:1@3-4")], seed=5)
    changed = np.flatnonzero((degraded.imu != seq.imu).any(axis=1))
    assert changed.tolist() == list(range(21, 41))
    frames = list(degraded.frames())
    for k in range(1, len(seq)):  # the windows are slices of the degraded stream
        np.testing.assert_array_equal(frames[k].imu, degraded.imu[10 * (k - 1) : 10 * k + 1])
    assert frames[0].imu is None
    np.testing.assert_array_equal(frames[5].pose, seq.poses[5])


def test_faults_are_seeded_and_independent_of_the_method():
    seq = tiny_sequence()
    faults = [parse_fault("noise:30"), parse_fault("imu-drop:0.3")]
    a = [f.image for f in DegradedSequence(seq, faults, seed=1).frames()]
    b = [f.image for f in DegradedSequence(seq, faults, seed=1).frames()]
    c = [f.image for f in DegradedSequence(seq, faults, seed=2).frames()]
    assert all((x == y).all() for x, y in zip(a, b, strict=True))
    assert any((x != y).any() for x, y in zip(a, c, strict=True))
    np.testing.assert_array_equal(
        DegradedSequence(seq, faults, seed=1).imu,
        degrade_imu(seq.imu, faults, [fault_rng(1, f, "07", -1) for f in faults]),  # fmt: skip
    )


def test_ranges_beyond_the_sequence_are_refused():
    with pytest.raises(EvaluationError, match="blur:9@5-9: frames beyond the 8 frames .0…7. of"):
        DegradedSequence(tiny_sequence(), [parse_fault("blur@5-9")])
    assert Fault("blur", 9, ((5, 7),)).covers(7) and not Fault("blur", 9, ((5, 7),)).covers(8)
