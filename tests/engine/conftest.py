"""Models and streams for the engine tests (tiny preset, CPU, seeded)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vsvio.model import VIO, build_model


def tiny_model(seed: int = 0, **overrides) -> VIO:
    """The tiny preset, eval mode, with non-default BN statistics and an undecided policy.

    Random running statistics make a BN-folding mistake visible; a policy near p = 0.5
    makes ``learned`` mix used and skipped frames.
    """
    torch.manual_seed(seed)
    model = build_model("tiny", **overrides)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
                module.running_mean.uniform_(-0.1, 0.1)
                module.running_var.uniform_(0.5, 1.5)
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.1, 0.1)
        model.policy.net[-1].weight.mul_(0.3)
        model.policy.net[-1].bias.zero_()
    return model.eval()


def stream_inputs(model: VIO, n: int, seed: int = 0) -> tuple[torch.Tensor, np.ndarray]:
    """``n`` smoothly moving uint8 frames ``(n, 3, h, w)`` and IMU ``(10(n-1)+1, 6)``."""
    h, w = model.config.image_size
    rng = np.random.default_rng(seed)
    texture = rng.integers(0, 256, (3, h, w + 4 * n), dtype=np.uint8)
    frames = np.stack([texture[:, :, 4 * k : 4 * k + w] for k in range(n)])
    imu = rng.normal(0, 0.5, size=(10 * (n - 1) + 1, 6)).astype(np.float32)
    imu[:, 2] += 9.81
    return torch.from_numpy(np.ascontiguousarray(frames)), imu


@pytest.fixture(autouse=True)
def _on_one_thread(one_thread):
    """Every test of these small models runs on one thread (tests/conftest.py)."""


@pytest.fixture
def model() -> VIO:
    return tiny_model()


@pytest.fixture
def make_model():
    return tiny_model


@pytest.fixture
def make_stream():
    return stream_inputs
