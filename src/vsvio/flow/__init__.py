"""Flow pretraining: the VIO visual encoder trained as FlowNet-S on simulated optical flow.

>>> from vsvio.flow import load_flow_config, pretrain_flow
>>> cfg = load_flow_config("tiny", ["data.root=sim", "data.val_root=sim-val"])  # doctest: +SKIP
>>> result = pretrain_flow(cfg, "runs/flow")  # doctest: +SKIP
>>> # then: vsvio train --set train.flownet=runs/flow/flownet.pt …
"""

from __future__ import annotations

from vsvio.flow.config import load_flow_config
from vsvio.flow.network import FlowNetS, build_flownet
from vsvio.flow.trainer import PretrainResult, pretrain_flow

__all__ = ["FlowNetS", "PretrainResult", "build_flownet", "load_flow_config", "pretrain_flow"]
