"""StreamingVIO: push == forward, real skipping, preprocessing as in training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import vsvio
from vsvio.data.preprocess import normalize, resize_uint8
from vsvio.errors import ModelError
from vsvio.geometry import accumulate
from vsvio.inference import StepResult, StreamingVIO
from vsvio.model import build_model, save_checkpoint

SIZE = (32, 64)


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # small models on a shared 2-core machine
    yield
    torch.set_num_threads(before)


@pytest.fixture
def model():
    torch.manual_seed(0)
    return build_model("tiny", image_size=SIZE).eval()


def sequence(n: int, seed: int = 0, shape=(48, 96, 3)):
    rng = np.random.default_rng(seed)
    frames = [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(n)]
    imu = rng.normal(size=(10 * (n - 1) + 1, 6))
    imu[:, 2] += 9.81
    return frames, imu


def stream(vio, frames, imu):
    results = [vio.push(frames[0], None)]
    for k in range(1, len(frames)):
        results.append(vio.push(frames[k], imu[10 * (k - 1) : 10 * k + 1]))
    return results


@pytest.mark.parametrize(
    "spec",
    ["full", "regular:3", "regular:3:2", "regular:3:any", "random:0.3", "learned:0.5", "learned",
     "learned:fire", "learned:fire:1.5"],
)  # fmt: skip
def test_push_equals_forward(model, spec):
    frames, imu = sequence(14, seed=1)
    vio = StreamingVIO(model, selection=spec, seed=5)
    results = stream(vio, frames, imu)
    assert results[0] is None and all(isinstance(r, StepResult) for r in results[1:])
    rel = np.stack([r.rel_pose for r in results[1:]])
    used = [float(r.used_visual) for r in results[1:]]

    images = torch.stack([normalize(resize_uint8(f, SIZE)) for f in frames])[None]
    with torch.no_grad():
        out = model(images, torch.as_tensor(imu, dtype=torch.float32)[None], spec,
                    generator=torch.Generator().manual_seed(5))  # fmt: skip
    assert out.decisions[0].tolist() == used
    np.testing.assert_allclose(rel, out.poses[0].numpy(), atol=1e-5, rtol=0)
    np.testing.assert_allclose(results[-1].pose, accumulate(rel)[-1], atol=1e-9)
    assert vio.usage == pytest.approx(np.mean(used))


@pytest.mark.parametrize("spec", ["learned", "learned:fire", "random:0.2", "regular:5", "imu-only"])
def test_skipped_frames_never_touch_the_encoder(model, spec):
    calls = []
    handle = model.visual_encoder.register_forward_hook(lambda m, i, o: calls.append(len(i[0])))
    try:
        results = stream(StreamingVIO(model, spec, seed=2), *sequence(21, seed=3))
    finally:
        handle.remove()
    used = sum(r.used_visual for r in results[1:])
    assert len(calls) == used and sum(calls) == used
    assert results[1].used_visual  # the first gap always uses vision
    assert used < 20


def test_p_visual_only_for_learned(model):
    frames, imu = sequence(4)
    fixed = stream(StreamingVIO(model, "regular:2"), frames, imu)
    learned = stream(StreamingVIO(model, "learned:0.5"), frames, imu)
    assert all(r.p_visual is None for r in fixed[1:])
    assert learned[1].p_visual is None  # forced first step
    assert all(0.0 <= r.p_visual <= 1.0 for r in learned[2:])


def test_grey_and_pre_resized_frames_match(model):
    frames, imu = sequence(5, shape=(40, 80, 3))
    grey = [f[:, :, 0] for f in frames]
    a = stream(StreamingVIO(model, "full"), grey, imu)
    rgb = stream(StreamingVIO(model, "full"), [np.repeat(g[:, :, None], 3, 2) for g in grey], imu)
    np.testing.assert_array_equal(a[-1].pose, rgb[-1].pose)
    vio = StreamingVIO(model, "full")
    b = [vio.push_resized(resize_uint8(grey[0], SIZE), None)]
    b += [vio.push_resized(resize_uint8(grey[k], SIZE), imu[10 * (k - 1) : 10 * k + 1])
          for k in range(1, 5)]  # fmt: skip
    np.testing.assert_array_equal(np.stack([r.pose for r in a[1:]]),
                                  np.stack([r.pose for r in b[1:]]))  # fmt: skip


def test_reset_and_initial_pose(model):
    frames, imu = sequence(4)
    vio = StreamingVIO(model, "random:0.5", seed=1)
    first = stream(vio, frames, imu)
    start = np.eye(4)
    start[:3, 3] = [1.0, 2.0, 3.0]
    vio.reset(initial_pose=start)
    second = stream(vio, frames, imu)
    np.testing.assert_allclose(second[-1].pose, start @ first[-1].pose, atol=1e-12)
    assert [r.used_visual for r in first[1:]] == [r.used_visual for r in second[1:]]
    with pytest.raises(ModelError, match="4x4"):
        vio.reset(initial_pose=np.eye(3))


def test_bad_inputs(model):
    vio = StreamingVIO(model, "full")
    vio.push(np.zeros((8, 8, 3), np.uint8), None)
    with pytest.raises(ModelError, match=r"imu must be \(11, 6\)"):
        vio.push(np.zeros((8, 8, 3), np.uint8), np.zeros((10, 6)))
    with pytest.raises(ModelError, match="uint8"):
        vio.push_resized(torch.zeros(3, *SIZE), np.zeros((11, 6)))
    with pytest.raises(ModelError, match="unknown selection"):
        StreamingVIO(model, "sometimes")


def test_from_checkpoint_and_root_exports(model, tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", model)
    frames, imu = sequence(6)
    a = stream(vsvio.StreamingVIO.from_checkpoint(path, selection="regular:2"), frames, imu)
    b = stream(StreamingVIO(model, "regular:2"), frames, imu)
    np.testing.assert_array_equal(a[-1].pose, b[-1].pose)
    assert vsvio.StepResult is StepResult and vsvio.build_model is build_model


def test_run_a_whole_sequence(model):
    frames, imu = sequence(9, seed=4)
    resized = torch.stack([resize_uint8(f, SIZE) for f in frames])
    run = StreamingVIO(model, "learned", seed=3).run(resized, imu)
    pushed = stream(StreamingVIO(model, "learned", seed=3), frames, imu)
    np.testing.assert_array_equal(run["poses"][1:], np.stack([r.pose for r in pushed[1:]]))
    assert run["decisions"].tolist() == [int(r.used_visual) for r in pushed[1:]]
    assert np.isnan(run["probs"][0]) and np.all(np.isfinite(run["probs"][1:]))
    with pytest.raises(ModelError, match="for 9 frames"):
        StreamingVIO(model, "full").run(resized, imu[:-1])


def test_streaming_leaves_the_model_mode_to_the_caller(model):
    frames, imu = sequence(3)
    stream(StreamingVIO(model, "full"), frames, imu)
    assert not model.training  # an eval-mode model stays in eval mode
    model.train()
    vio = StreamingVIO(model, "full")
    assert model.training  # constructing the stream does not switch it
    vio.push(frames[0], None)
    with pytest.raises(ModelError, match=r"model\.eval\(\)"):
        vio.push(frames[1], imu[:11])
    assert model.training


@pytest.mark.parametrize("spec", ["full", "learned:fire"])
def test_a_black_or_frozen_camera_is_taken_blind(model, spec):
    frames, imu = sequence(12, seed=4)
    faulty = list(frames)
    faulty[5] = faulty[6] = np.zeros_like(frames[0])  # a blackout of frames 5 and 6
    faulty[9] = faulty[8].copy()  # frame 9 repeats frame 8
    calls = []
    handle = model.visual_encoder.register_forward_hook(lambda m, i, o: calls.append(1))
    try:
        checked = stream(StreamingVIO(model, spec, seed=2), faulty, imu)[1:]
    finally:
        handle.remove()
    # the gaps that end at frames 5, 6, 9, and the stale ones that start from 6 and 9
    expected = {4: "blank", 5: "blank", 6: "stale", 8: "frozen", 9: "stale"}
    assert {k: r.camera_fault for k, r in enumerate(checked) if r.camera_fault} == expected
    assert not any(checked[k].used_visual for k in expected)
    assert len(calls) == sum(r.used_visual for r in checked)

    unchecked = stream(StreamingVIO(model, spec, seed=2, camera_check=False), faulty, imu)[1:]
    assert all(r.camera_fault is None for r in unchecked)
    if spec == "full":
        assert all(r.used_visual for r in unchecked)
    # up to the first fault the two streams are the same
    for a, b in zip(checked[:4], unchecked[:4], strict=True):
        np.testing.assert_array_equal(a.rel_pose, b.rel_pose)


def test_an_engine_without_the_camera_check_is_refused_up_front(model):
    from vsvio.engine.reference import ReferenceEngine

    class OldEngine(ReferenceEngine):
        def step(self, imu, selection, step, generator):
            return super().step(imu, selection, step, generator)

    with pytest.raises(ModelError, match="camera_ok"):
        StreamingVIO(model, "full", engine=OldEngine(model))
    frames, imu = sequence(4)
    assert stream(StreamingVIO(model, "full", engine=OldEngine(model), camera_check=False),
                  frames, imu)[-1].used_visual  # fmt: skip
