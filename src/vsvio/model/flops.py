"""FLOPs per frame gap, part by part.

Convention: **FLOPs = 2 × multiply-accumulates**, as ``torch.utils.flop_counter`` counts
them, matmuls and convolutions only (BN, activations and additions are not counted). The
counter does not see inside ``nn.LSTM``, so the LSTM is counted here by hand with the same
convention: per layer ``2 · 4H · (in + H)``.

The parts are measured on a copy of the network built on the ``meta`` device, so counting
the paper model allocates nothing and runs no arithmetic. For the paper preset the visual
encoder's convolutions are 7.75 GMAC = 15.5 GFLOP per step.
"""

from __future__ import annotations

import functools
import json

import torch
from torch.utils.flop_counter import FlopCounterMode

from vsvio.conventions import IMU_WINDOW
from vsvio.model.config import ModelConfig

#: Parts in the order a step runs them.
PARTS = ("inertial_encoder", "policy", "visual_encoder", "fusion", "pose_lstm", "regressor")
#: Under ``model.policy_correction`` a visual gap also runs its blind branch: the fusion, the
#: LSTM and the regressor once more, on a zero visual feature.
BLIND_BRANCH = "blind_branch"


def lstm_flops(in_dim: int, hidden: int, layers: int) -> float:
    """FLOPs of one LSTM step (2·MAC of the gate matmuls)."""
    total = 0.0
    for layer in range(layers):
        x_dim = in_dim if layer == 0 else hidden
        total += 2.0 * 4 * hidden * (x_dim + hidden)
    return total


def _count(fn) -> float:
    counter = FlopCounterMode(display=False)
    with counter:
        fn()
    return float(counter.get_total_flops())


@functools.lru_cache(maxsize=16)
def _measure(config_json: str) -> dict[str, float]:
    from vsvio.model.vio import VIO

    cfg = ModelConfig.from_dict(json.loads(config_json))
    with torch.device("meta"):
        model = VIO(cfg).eval()
        h, w = cfg.image_size
        pairs = torch.zeros(1, 6, h, w)
        imu = torch.zeros(1, 1, IMU_WINDOW, 6)
        fv = torch.zeros(1, 1, cfg.v_dim)
        fi = torch.zeros(1, 1, cfg.i_dim)
        h_prev = torch.zeros(1, cfg.lstm_hidden)
        out = torch.zeros(1, 1, cfg.lstm_hidden)
        with torch.no_grad():
            return {
                "inertial_encoder": _count(lambda: model.inertial_encoder(imu)),
                "policy": _count(lambda: model.policy(fi[:, 0], h_prev)),
                "visual_encoder": _count(lambda: model.visual_encoder(pairs)),
                "fusion": _count(lambda: model.fusion(fv, fi)),
                "pose_lstm": lstm_flops(cfg.v_dim + cfg.i_dim, cfg.lstm_hidden, cfg.lstm_layers),
                "regressor": _count(lambda: model.pose_net.regress(out)),
            }


def part_flops(config: ModelConfig) -> dict[str, float]:
    """FLOPs of each part for one step, every part running (a fresh dict)."""
    return dict(_measure(json.dumps(config.to_dict(), sort_keys=True)))


def flops_per_step(config: ModelConfig, used_visual: bool, policy: bool = True) -> dict[str, float]:
    """FLOPs of one frame gap per part, :data:`BLIND_BRANCH`, and ``"total"``.

    Args:
        config: the model sizes.
        used_visual: whether the visual encoder ran on this gap.
        policy: whether the policy ran (``learned`` strategies; fixed schedules skip it).
    """
    parts = part_flops(config)
    blind = config.policy_correction and policy and used_visual
    parts[BLIND_BRANCH] = (
        parts["fusion"] + parts["pose_lstm"] + parts["regressor"] if blind else 0.0
    )
    if not used_visual:
        parts["visual_encoder"] = 0.0
    if not policy:
        parts["policy"] = 0.0
    parts["total"] = sum(parts[name] for name in (*PARTS, BLIND_BRANCH))
    return parts


def gflops_per_frame(config: ModelConfig, usage: float, policy: bool = True) -> float:
    """Mean GFLOPs per frame gap at a visual usage rate: ``usage·(encoder + blind branch)
    + rest``."""
    with_vision = flops_per_step(config, used_visual=True, policy=policy)
    visual = with_vision["visual_encoder"] + with_vision[BLIND_BRANCH]
    rest = with_vision["total"] - visual
    return (usage * visual + rest) / 1e9
