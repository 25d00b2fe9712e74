"""The weight average (``train.ema_decay``) against an EMA computed by hand."""

from __future__ import annotations

import pytest
import torch

from vsvio.errors import TrainingError
from vsvio.train.averaging import WeightAverage, warmed_decay


def small_model() -> torch.nn.Module:
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.BatchNorm1d(2))


def test_the_decay_is_the_running_mean_until_it_reaches_its_set_value():
    assert warmed_decay(0.999, 0) == 0.0  # the first update replaces the copy
    assert warmed_decay(0.999, 3) == pytest.approx(3 / 4)  # a plain mean of 4
    assert warmed_decay(0.9, 1000) == 0.9


def test_the_average_is_the_warmed_ema_of_every_update():
    model = small_model()
    average = WeightAverage(model, decay=0.8)
    expected = None
    for n in range(12):  # the running mean for 5 updates, then the EMA at 0.8
        with torch.no_grad():
            model[0].weight.fill_(float(n))
        model.train()
        model(torch.randn(4, 3) + n)  # moves BatchNorm's running statistics
        average.update(model)
        current = {k: v.clone() for k, v in model.state_dict().items()}
        if expected is None:  # the first update copies the model
            expected = current
        else:
            d = warmed_decay(0.8, n)
            expected = {k: (d * expected[k] + (1 - d) * v if v.is_floating_point() else v)
                        for k, v in current.items()}  # fmt: skip
    assert average.updates == 12
    got = average.module.state_dict()
    for key, value in expected.items():
        torch.testing.assert_close(got[key], value, msg=key)
    # the integer buffer follows the model instead of being averaged
    assert int(got["1.num_batches_tracked"]) == 12


def test_the_average_reloads_with_its_update_count():
    model = small_model()
    average = WeightAverage(model, decay=0.9)
    average.update(model)
    with torch.no_grad():
        model[0].bias.add_(1.0)
    average.update(model)
    restored = WeightAverage(small_model(), decay=0.9)
    restored.load(average.module.state_dict(), average.updates)
    assert restored.updates == 2
    for a, b in zip(restored.module.parameters(), average.module.parameters(), strict=True):
        torch.testing.assert_close(a, b)


def test_a_restart_makes_the_average_a_copy_of_the_weights():
    model = small_model()
    average = WeightAverage(model, decay=0.9)
    average.update(model)
    with torch.no_grad():
        model[0].weight.add_(1.0)
    average.update(model, restart=True)
    assert average.updates == 1
    torch.testing.assert_close(average.module[0].weight, model[0].weight)


@pytest.mark.parametrize("decay", [0.0, 1.0, 1.5])
def test_a_decay_outside_the_unit_interval_is_refused(decay):
    with pytest.raises(TrainingError, match="ema_decay"):
        WeightAverage(small_model(), decay)
