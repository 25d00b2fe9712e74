"""Flow pairs: the VIO preprocessing, flow resizing, the flip, missing flow, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vsvio.data.kitti import KITTIOdometry
from vsvio.data.preprocess import normalize, resize_uint8
from vsvio.errors import DataError
from vsvio.flow.data import FlowAugment, FlowPairs, flip_pair, resize_flow

from .conftest import SIZE, shifted_frames, write_flow_root


def warp_error(first: np.ndarray, second: np.ndarray, flow: np.ndarray, valid: np.ndarray):
    """Mean |first(p) - second(p + flow(p))| over valid pixels (integer flow)."""
    h, w = valid.shape
    rows, cols = np.mgrid[0:h, 0:w]
    r = np.clip(rows + np.rint(flow[..., 1]).astype(int), 0, h - 1)
    c = np.clip(cols + np.rint(flow[..., 0]).astype(int), 0, w - 1)
    diff = np.abs(first.astype(float) - second[r, c].astype(float)).mean(axis=-1)
    return diff[valid].mean()


def test_the_toy_flow_is_exact():
    images, flows = shifted_frames(3, SIZE, np.random.default_rng(0))
    for t, (flow, valid) in enumerate(flows):
        assert warp_error(images[t], images[t + 1], flow, valid) == 0.0
        zero = np.zeros_like(flow)
        assert warp_error(images[t], images[t + 1], zero, valid) > 5.0 or (flow == 0).all()


def test_flipping_a_pair_negates_u_and_keeps_the_flow_exact():
    images, flows = shifted_frames(4, SIZE, np.random.default_rng(3))
    for t, (flow, valid) in enumerate(flows):
        pair = torch.from_numpy(np.stack(images[t : t + 2])).permute(0, 3, 1, 2)
        flow_t = torch.from_numpy(flow).permute(2, 0, 1)
        f_images, f_flow, f_valid = flip_pair(pair, flow_t, torch.from_numpy(valid))
        a, b = (f_images[k].permute(1, 2, 0).numpy() for k in (0, 1))
        field = f_flow.permute(1, 2, 0).numpy()
        assert warp_error(a, b, field, f_valid.numpy()) == 0.0
        assert (field[..., 0] == -flow[..., 0]).all() and (field[..., 1] == flow[..., 1]).all()


def test_resize_scales_u_by_the_width_ratio_and_v_by_the_height_ratio():
    flow = np.zeros((64, 208, 2), np.float32)
    flow[..., 0], flow[..., 1] = 3.0, -2.0
    valid = np.ones((64, 208), bool)
    valid[:, :20] = False
    out, ok = resize_flow(flow, valid, (32, 416))
    assert out.shape == (2, 32, 416) and ok.shape == (32, 416)
    torch.testing.assert_close(out[0][ok], torch.full((int(ok.sum()),), 6.0))
    torch.testing.assert_close(out[1][ok], torch.full((int(ok.sum()),), -1.0))
    assert not ok[:, :40].any() and ok[:, 40:].all()  # nearest: the invalid band doubles
    assert (out[:, ~ok] == 0).all()


def test_same_size_is_untouched():
    flow = np.random.default_rng(0).normal(size=(8, 12, 2)).astype(np.float32)
    valid = np.random.default_rng(1).random((8, 12)) > 0.5
    out, ok = resize_flow(flow, valid, (8, 12))
    assert np.array_equal(out.permute(1, 2, 0).numpy(), flow) and np.array_equal(ok, valid)


def test_items_are_the_vio_preprocessing_of_both_frames(flow_root):
    seqs = list(KITTIOdometry(flow_root, ["00"]).sequences.values())
    pairs = FlowPairs(seqs, (32, 104))
    assert len(pairs) == len(seqs[0]) - 1
    item = pairs[5]
    frames = [resize_uint8(seqs[0].load_image(k), (32, 104)) for k in (5, 6)]
    expected = torch.cat([normalize(frame) for frame in frames])
    torch.testing.assert_close(item["images"], expected, rtol=0, atol=0)
    assert item["flow"].shape == (2, 32, 104) and item["valid"].dtype == torch.bool
    assert FlowPairs(seqs, SIZE, stride=4).__len__() == -(-(len(seqs[0]) - 1) // 4)


def test_cached_frames_equal_decoded_ones(flow_root, tmp_path):
    seqs = list(KITTIOdometry(flow_root, ["01"]).sequences.values())
    plain, cached = FlowPairs(seqs, SIZE), FlowPairs(seqs, SIZE, cache_dir=tmp_path)
    for i in (0, 7):
        torch.testing.assert_close(plain[i]["images"], cached[i]["images"], rtol=0, atol=0)


def test_augmentation_depends_on_seed_epoch_and_index_only(flow_root):
    seqs = list(KITTIOdometry(flow_root, ["00"]).sequences.values())
    a, b = (FlowPairs(seqs, SIZE, augment=FlowAugment(), seed=0) for _ in range(2))
    torch.testing.assert_close(a[3]["images"], b[3]["images"], rtol=0, atol=0)
    plain = FlowPairs(seqs, SIZE)[3]["images"]
    assert not torch.equal(a[3]["images"], plain)  # the photometric jitter changed the frames
    a.set_epoch(1)
    assert not torch.equal(a[3]["images"], b[3]["images"])


def test_a_forced_flip_mirrors_frames_and_flow(flow_root):
    seqs = list(KITTIOdometry(flow_root, ["00"]).sequences.values())
    flip = FlowAugment(flip_prob=1.0, brightness=0.0, colour=0.0, gamma=0.0)
    flipped, plain = FlowPairs(seqs, SIZE, augment=flip)[3], FlowPairs(seqs, SIZE)[3]
    torch.testing.assert_close(flipped["images"], plain["images"].flip(-1), rtol=0, atol=0)
    torch.testing.assert_close(flipped["flow"][0], -plain["flow"][0].flip(-1), rtol=0, atol=0)
    torch.testing.assert_close(flipped["flow"][1], plain["flow"][1].flip(-1), rtol=0, atol=0)
    assert torch.equal(flipped["valid"], plain["valid"].flip(-1))


def test_a_sequence_without_flow_names_the_folder(tmp_path):
    root = write_flow_root(tmp_path / "noflow", ["00"], frames=5, flow=False)
    seqs = list(KITTIOdometry(root, ["00"]).sequences.values())
    with pytest.raises(DataError, match=r"flow_2: no optical flow .*--flow"):
        FlowPairs(seqs, SIZE)


def test_a_missing_flow_file_is_named(tmp_path):
    root = write_flow_root(tmp_path / "gap", ["00"], frames=5)
    (root / "sequences" / "00" / "flow_2" / "000002.png").unlink()
    seqs = list(KITTIOdometry(root, ["00"]).sequences.values())
    with pytest.raises(DataError, match="000002.png: flow file missing"):
        FlowPairs(seqs, SIZE)
