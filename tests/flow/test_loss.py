"""Multi-scale EPE: masked pooling onto the strided grids, FlowNet's weights, hand values."""

from __future__ import annotations

import pytest
import torch

from vsvio.flow.loss import MULTISCALE_WEIGHTS, downsample_flow, end_point_error, multiscale_epe
from vsvio.flow.network import FLOW_STRIDES


def test_downsample_averages_valid_pixels_of_each_cell():
    flow = torch.zeros(1, 2, 3, 5)
    flow[0, 0] = torch.arange(15.0).view(3, 5)
    valid = torch.ones(1, 3, 5, dtype=torch.bool)
    valid[0, 0, 0] = False  # the 0 at (0, 0) is left out of its cell
    pooled, ok = downsample_flow(flow, valid, 2, (2, 3))
    # cells cover rows [0,2) / [2,4) and columns [0,2) / [2,4) / [4,6); padding is invalid
    expected = torch.tensor(
        [[(1 + 5 + 6) / 3, (2 + 3 + 7 + 8) / 4, (4 + 9) / 2], [(10 + 11) / 2, (12 + 13) / 2, 14]]
    )
    torch.testing.assert_close(pooled[0, 0], expected)
    assert ok.all()
    none = torch.zeros_like(valid)
    assert not downsample_flow(flow, none, 2, (2, 3))[1].any()


def test_downsample_refuses_a_grid_of_another_stride():
    with pytest.raises(ValueError, match="stride-4"):
        downsample_flow(torch.zeros(1, 2, 64, 208), torch.ones(1, 64, 208, dtype=bool), 4, (8, 26))


def shapes(h: int, w: int) -> list[tuple[int, int]]:
    return [(-(-h // s), -(-w // s)) for s in FLOW_STRIDES]


def test_exact_pooled_predictions_cost_nothing_and_invalid_pixels_do_not_count():
    torch.manual_seed(0)
    target = torch.randn(2, 2, 64, 208) * 5
    valid = torch.rand(2, 64, 208) > 0.3
    flows = [downsample_flow(target / 20, valid, s, hw)[0] for s, hw in
             zip(FLOW_STRIDES, shapes(64, 208), strict=True)]  # fmt: skip
    assert multiscale_epe(flows, target, valid, FLOW_STRIDES).total.item() == pytest.approx(0.0)
    changed = torch.where(valid[:, None], target, target + 100.0)
    assert multiscale_epe(flows, changed, valid, FLOW_STRIDES).total.item() == pytest.approx(
        0.0, abs=1e-6
    )


def test_zero_prediction_of_a_constant_flow_by_hand():
    # constant flow (3, 4) px: EPE 5 px = 0.25 in div_flow units at every valid cell
    target = torch.empty(2, 2, 64, 208)
    target[:, 0], target[:, 1] = 3.0, 4.0
    valid = torch.ones(2, 64, 208, dtype=torch.bool)
    flows = [torch.zeros(2, 2, *hw) for hw in shapes(64, 208)]
    loss = multiscale_epe(flows, target, valid, FLOW_STRIDES)
    cells = [h * w for h, w in shapes(64, 208)]  # per pair; the batch mean keeps it
    assert loss.per_scale == pytest.approx([0.25 * c for c in cells], rel=1e-4)
    expected = sum(wt * 0.25 * c for wt, c in zip(MULTISCALE_WEIGHTS, cells, strict=True))
    assert loss.total.item() == pytest.approx(expected, rel=1e-4)


def test_gradient_reaches_every_scale():
    target = torch.randn(1, 2, 64, 208)
    valid = torch.ones(1, 64, 208, dtype=torch.bool)
    flows = [torch.zeros(1, 2, *hw, requires_grad=True) for hw in shapes(64, 208)]
    multiscale_epe(flows, target, valid, FLOW_STRIDES).total.backward()
    assert all(f.grad is not None and f.grad.abs().sum() > 0 for f in flows)


def test_end_point_error_is_the_euclidean_distance():
    a = torch.tensor([[[[0.0]], [[0.0]]]])
    b = torch.tensor([[[[3.0]], [[-4.0]]]])
    assert end_point_error(a, b).item() == pytest.approx(5.0)
