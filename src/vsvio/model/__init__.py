"""The adaptive VIO model: encoders, fusion, pose LSTM, policy, selection, checkpoints.

>>> from vsvio.model import build_model
>>> model = build_model("tiny")
>>> out = model(images, imu, selection="regular:5")   # doctest: +SKIP
"""

from __future__ import annotations

from vsvio.model.checkpoint import load_checkpoint, save_checkpoint
from vsvio.model.config import MODEL_PRESETS, ModelConfig, preset_config
from vsvio.model.flops import flops_per_step, gflops_per_frame, part_flops
from vsvio.model.import_original import convert_original, import_original, load_flownet
from vsvio.model.policy import VISION
from vsvio.model.selection import SELECTION_CHOICES, SELECTIONS, Selection, parse_selection
from vsvio.model.vio import VIO, VIOOutput, VIOState, build_model

__all__ = [
    "MODEL_PRESETS",
    "SELECTIONS",
    "SELECTION_CHOICES",
    "VIO",
    "VISION",
    "ModelConfig",
    "Selection",
    "VIOOutput",
    "VIOState",
    "build_model",
    "convert_original",
    "flops_per_step",
    "gflops_per_frame",
    "import_original",
    "load_checkpoint",
    "load_flownet",
    "parse_selection",
    "part_flops",
    "preset_config",
    "save_checkpoint",
]
