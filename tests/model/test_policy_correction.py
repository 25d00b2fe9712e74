"""``model.policy_correction``: the policy reads the last visual gap's correction.

Checked against an independent computation (the gap run both ways with ``VIO.step`` under
``full`` and ``imu-only`` from the same state), across the batched forward, the streaming
engines and the teacher, and through a warm-up checkpoint without the input.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vsvio.data.preprocess import normalize
from vsvio.inference import StreamingVIO
from vsvio.model.selection import Full, ImuOnly
from vsvio.train.policy_teacher import taught_forward


@pytest.fixture
def correction_model(make_model):
    """A small model whose policy reads the correction, and reacts to it visibly."""
    return lambda seed=0: _reacting(make_model(seed, policy_correction=True,
                                               policy_standardize=True))  # fmt: skip


def _reacting(model):
    with torch.no_grad():  # a policy that reacts to the correction, so that errors show
        model.policy.input_norm.running_var[-6:] = 1e-4
        model.visual_encoder.visual_head.weight.mul_(20.0)  # vision moves the pose
    return model


def hand_corrections(model, images, imu, decisions):
    """Each gap's correction after it, from ``VIO.step`` both ways (batch 1)."""
    state, last, out = None, torch.zeros(1, 6), []
    for t, d in enumerate(decisions):
        args = (images[:, t], images[:, t + 1], imu[:, 10 * t : 10 * t + 11])
        with torch.no_grad():
            pose_v, *_, state_v = model.step(*args, Full(), state=state)
            pose_b, *_, state_b = model.step(*args, ImuOnly(), state=state)
        if d:
            last = pose_v - pose_b
        state = state_v if d else state_b
        out.append(last.clone())
    return out


def test_the_forward_carries_the_last_visual_gaps_correction(correction_model, make_window):
    model = correction_model()
    images, imu = make_window(1, 12, seed=2)
    with torch.no_grad():
        out = model(images, imu, "learned", generator=torch.Generator().manual_seed(1))
    decisions = out.decisions[0].tolist()
    assert 0 < np.mean(decisions[1:]) < 1  # used and skipped gaps both
    expected = hand_corrections(model, images, imu, decisions)[-1]
    torch.testing.assert_close(out.state.correction, expected, rtol=1e-4, atol=1e-6)
    assert float(expected.abs().max()) > 1e-3  # vision did move the pose


def test_the_correction_changes_the_policys_probability(correction_model):
    model = correction_model()
    fi = torch.randn(2, model.config.i_dim)
    h = torch.randn(model.config.lstm_layers, 2, model.config.lstm_hidden) * 0.1
    none = model.policy_logits(fi, h)
    moved = model.policy_logits(fi, h, torch.full((2, 6), 0.05))
    assert not torch.allclose(none, moved)
    torch.testing.assert_close(none, model.policy_logits(fi, h, torch.zeros(2, 6)))


def _frames(model, n: int, seed: int):
    rng = np.random.default_rng(seed)
    h, w = model.config.image_size
    texture = rng.integers(0, 256, (3, h, w + 3 * n), dtype=np.uint8)
    frames = [torch.from_numpy(np.ascontiguousarray(texture[:, :, 3 * k : 3 * k + w]))
              for k in range(n)]  # fmt: skip
    imu = rng.normal(0, 0.5, size=(10 * (n - 1) + 1, 6)).astype(np.float32)
    imu[:, 2] += 9.81
    return frames, imu


@pytest.mark.parametrize("spec", ["learned", "learned:fire"])
def test_streaming_equals_the_batched_forward(correction_model, spec):
    model = correction_model(seed=3)
    frames, imu = _frames(model, 14, seed=4)
    ref = StreamingVIO(model, spec, seed=5).run(torch.stack(frames), imu)
    images = torch.stack([normalize(f) for f in frames])[None]
    with torch.no_grad():
        out = model(images, torch.as_tensor(imu)[None], spec,
                    generator=torch.Generator().manual_seed(5))  # fmt: skip
    assert out.decisions[0].tolist() == ref["decisions"].tolist()
    assert 0 < ref["decisions"][1:].mean() < 1
    np.testing.assert_allclose(ref["rel_poses"], out.poses[0].numpy(), atol=1e-5, rtol=0)
    np.testing.assert_allclose(ref["probs"][1:], out.probs[0, 1:].numpy(), atol=1e-5)


def test_the_fast_engine_matches_the_reference(correction_model):
    model = correction_model(seed=3)
    frames, imu = _frames(model, 14, seed=4)
    ref = StreamingVIO(model, "learned", seed=5).run(torch.stack(frames), imu)
    fast = StreamingVIO(model, "learned", seed=5, engine="fast", dtype="fp32").run(
        torch.stack(frames), imu
    )
    assert np.array_equal(fast["decisions"], ref["decisions"])
    assert np.allclose(fast["probs"], ref["probs"], atol=1e-5, equal_nan=True)
    scale = np.abs(ref["rel_poses"]).max()
    assert np.abs(fast["rel_poses"] - ref["rel_poses"]).max() <= 1e-5 * scale


def test_the_onnx_engine_matches_the_reference(correction_model):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    from vsvio.engine.onnx import OnnxEngine
    from vsvio.export import export_graphs

    model = correction_model(seed=3)
    frames, imu = _frames(model, 10, seed=4)
    ref = StreamingVIO(model, "learned", seed=5).run(torch.stack(frames), imu)
    engine = OnnxEngine(export_graphs(model), model.config)
    onnx = StreamingVIO(model, "learned", seed=5, engine=engine).run(torch.stack(frames), imu)
    assert np.array_equal(onnx["decisions"], ref["decisions"])
    assert np.allclose(onnx["probs"], ref["probs"], atol=1e-5, equal_nan=True)
    assert np.abs(onnx["rel_poses"] - ref["rel_poses"]).max() <= 1e-4


def test_the_teacher_carries_the_correction_of_the_decided_branch(correction_model, make_window):
    model = correction_model()
    images, imu = make_window(1, 8, seed=6)
    target = torch.zeros(1, 8, 6)
    torch.manual_seed(0)
    with torch.no_grad():
        taught = taught_forward(model, images, imu, target, None, 100.0, 0.5,
                                charge=torch.tensor([0.3]))  # fmt: skip
    decisions = taught.out.decisions[0].tolist()
    assert 0 < np.mean(decisions[1:]) < 1
    expected = hand_corrections(model, images, imu, decisions)[-1]
    torch.testing.assert_close(taught.out.state.correction, expected, rtol=1e-4, atol=1e-6)


def test_a_warmup_without_the_input_loads_and_a_trained_policy_does_not(make_model):
    plain = make_model(policy_standardize=True)
    widened = make_model(seed=1, policy_standardize=True, policy_correction=True)
    fresh = widened.policy.net[0].weight.detach().clone()
    widened.load_state_dict(plain.state_dict())  # a shared warm-up never trains the policy
    first = widened.policy.net[0].weight
    torch.testing.assert_close(first[:, :-6], plain.policy.net[0].weight)
    torch.testing.assert_close(first[:, -6:], fresh[:, -6:])  # the new input's own columns
    assert widened.policy.input_norm.running_var.shape[0] == first.shape[1]
    with torch.no_grad():
        plain.policy.input_norm.batches_seen += 1  # the policy has trained: no grafting
    with pytest.raises(RuntimeError, match="size mismatch"):
        make_model(policy_standardize=True, policy_correction=True).load_state_dict(
            plain.state_dict()
        )


def test_a_fixed_schedule_runs_no_blind_branch(correction_model):
    model = correction_model(seed=3)
    frames, imu = _frames(model, 8, seed=4)
    vio = StreamingVIO(model, "regular:2", seed=5)
    calls = []
    blind = vio.engine.blind
    vio.engine.blind = lambda: calls.append(1) or blind()
    vio.run(torch.stack(frames), imu)
    assert calls == []  # nothing reads the correction, so nothing computes it
