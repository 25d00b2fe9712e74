"""Small models and inputs for the model tests (everything tiny, CPU, seeded)."""

from __future__ import annotations

import pytest
import torch

from vsvio.model import VIO, build_model

#: Smaller than the tiny preset so each forward takes milliseconds.
SMALL_SIZE = (32, 64)


def small_model(seed: int = 0, **overrides) -> VIO:
    """A tiny-preset model at 32x64, eval mode, seeded weights and non-trivial BN stats."""
    torch.manual_seed(seed)
    model = build_model("tiny", image_size=SMALL_SIZE, **overrides)
    with torch.no_grad():  # non-default running statistics make BN mistakes visible
        for module in model.modules():
            if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
                module.running_mean.uniform_(-0.1, 0.1)
                module.running_var.uniform_(0.5, 1.5)
        # an undecided policy (p near 0.5), so that `learned` mixes used and skipped pairs
        model.policy.net[-1].weight.mul_(0.1)
        model.policy.net[-1].bias.zero_()
    return model.eval()


def window(batch: int, steps: int, seed: int = 0, size=SMALL_SIZE):
    """Random normalised images ``(B, T+1, 3, h, w)`` and IMU ``(B, 10T+1, 6)``."""
    gen = torch.Generator().manual_seed(seed)
    images = torch.rand(batch, steps + 1, 3, *size, generator=gen) - 0.5
    imu = torch.randn(batch, 10 * steps + 1, 6, generator=gen)
    imu[..., 2] += 9.81
    return images, imu


class EncoderCounter:
    """Counts calls to and pairs through ``model.visual_encoder`` with a forward hook."""

    def __init__(self, model: VIO) -> None:
        self.calls = 0
        self.pairs = 0
        self._handle = model.visual_encoder.register_forward_hook(self._hook)

    def _hook(self, module, inputs, output) -> None:
        self.calls += 1
        self.pairs += inputs[0].shape[0]

    def remove(self) -> None:
        self._handle.remove()


@pytest.fixture(autouse=True)
def _on_one_thread(one_thread):
    """Every test of these small models runs on one thread (tests/conftest.py)."""


@pytest.fixture
def model() -> VIO:
    return small_model()


@pytest.fixture
def make_model():
    """``make_model(seed=0, **overrides)`` → a small eval-mode model."""
    return small_model


@pytest.fixture
def make_window():
    """``make_window(batch, steps, seed=0)`` → ``(images, imu)``."""
    return window


@pytest.fixture
def counter():
    """``counter(model)`` → an :class:`EncoderCounter` (removed after the test)."""
    made: list[EncoderCounter] = []

    def attach(model: VIO) -> EncoderCounter:
        made.append(EncoderCounter(model))
        return made[-1]

    yield attach
    for item in made:
        item.remove()
