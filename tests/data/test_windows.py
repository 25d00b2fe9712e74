"""WindowDataset: shapes, alignment with the sequence, the frame cache, sampling weights."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from vsvio.data.augment import Augment
from vsvio.data.cache import FrameCache
from vsvio.data.kitti import KITTIOdometry
from vsvio.data.preprocess import normalize, resize_uint8
from vsvio.data.windows import WindowDataset, inverse_density_weights
from vsvio.errors import DataError

SIZE = (16, 32)


def test_window_items_follow_the_contract(kitti_root: Path) -> None:
    seqs = list(KITTIOdometry(kitti_root))
    ds = WindowDataset(seqs, SIZE, window=6, stride=3)
    assert len(ds) == 2 * len(range(0, 24 - 6 + 1, 3))
    item = ds[2]
    seq, start = seqs[0], 6  # windows 0, 1, 2 of sequence 00 start at frames 0, 3, 6
    assert item["images"].shape == (6, 3, *SIZE) and item["images"].dtype == torch.float32
    assert item["imu"].shape == (51, 6) and item["poses"].shape == (5, 6)
    expected = normalize(resize_uint8(seq.load_image(start + 1), SIZE))
    torch.testing.assert_close(item["images"][1], expected)
    np.testing.assert_allclose(item["imu"].numpy(), seq.imu[60:111], rtol=1e-6)
    np.testing.assert_allclose(item["poses"].numpy(), seq.relative_poses()[6:11], atol=1e-6)
    assert -0.5 <= item["images"].min() and item["images"].max() <= 0.5


def test_windows_need_ground_truth(kitti_root: Path) -> None:
    (kitti_root / "poses/00.txt").unlink()
    with pytest.raises(DataError, match="ground-truth"):
        WindowDataset(list(KITTIOdometry(kitti_root)), SIZE)


def test_cache_gives_the_same_items_and_tracks_source_changes(
    kitti_root: Path, tmp_path: Path
) -> None:
    seqs = list(KITTIOdometry(kitti_root))
    cache_dir = tmp_path / "cache"
    plain = WindowDataset(seqs, SIZE, window=4)
    cached = WindowDataset(seqs, SIZE, window=4, cache_dir=cache_dir)
    for i in (0, 7, len(plain) - 1):
        torch.testing.assert_close(cached[i]["images"], plain[i]["images"], rtol=0, atol=0)
    files = sorted(cache_dir.glob("*.npy"))
    assert [f.name.split("-")[0] for f in files] == ["00", "01"]
    first_key = FrameCache(cache_dir, seqs[0], SIZE).path

    # A touched source image changes the key; the next build replaces the stale file.
    img = seqs[0].image_paths[3]
    st = img.stat()
    os.utime(img, ns=(st.st_atime_ns, st.st_mtime_ns + 5_000_000_000))
    fresh = FrameCache(cache_dir, seqs[0], SIZE)
    assert fresh.path != first_key and not fresh.exists
    fresh.build()
    assert not first_key.exists() and fresh.exists
    assert FrameCache(cache_dir, seqs[0], (8, 16)).path != fresh.path  # size is in the key


def test_cache_pickles_without_its_memmap(kitti_root: Path, tmp_path: Path) -> None:
    seq = KITTIOdometry(kitti_root)["00"]
    cache = FrameCache(tmp_path / "c", seq, SIZE)
    frames = cache.frames(0, 3)
    assert frames.shape == (3, 3, *SIZE) and frames.dtype == np.uint8
    state = pickle.loads(pickle.dumps(cache))
    assert state._array is None
    np.testing.assert_array_equal(state.frames(0, 3), frames)


def test_dataloader_workers_share_the_cache(kitti_root: Path, tmp_path: Path) -> None:
    seqs = list(KITTIOdometry(kitti_root))
    ds = WindowDataset(seqs, SIZE, window=4, cache_dir=tmp_path / "c", augment=Augment(), seed=3)
    ds.build_cache()
    serial = [ds[i] for i in range(8)]
    loader = torch.utils.data.DataLoader(ds, batch_size=4, num_workers=2)
    batches = [b for _, b in zip(range(2), loader, strict=False)]
    for key in ("images", "imu", "poses"):
        torch.testing.assert_close(
            torch.cat([b[key] for b in batches]), torch.stack([s[key] for s in serial])
        )
    ds.set_epoch(1)
    assert not all(torch.equal(ds[i]["images"], serial[i]["images"]) for i in range(8))


def test_sample_weights_favour_turns(kitti_root: Path) -> None:
    ds = WindowDataset(list(KITTIOdometry(kitti_root)), SIZE, window=5)
    weights = ds.sample_weights()
    mags = ds.rotation_magnitudes()
    assert weights.shape == (len(ds),) and (weights > 0).all()
    assert weights.mean() == pytest.approx(1.0)
    assert weights[np.argmax(mags)] > weights[np.argmin(np.abs(mags - np.median(mags)))]


def test_inverse_density_weights_flatten_a_skewed_histogram() -> None:
    values = np.concatenate([np.zeros(90), np.full(10, 5.0)])
    w = inverse_density_weights(values, bins=10, sigma=1.0)
    # after weighting both groups carry comparable total mass
    assert 0.5 < w[90:].sum() / w[:90].sum() < 2.0
    assert w[95] > 5 * w[0]
