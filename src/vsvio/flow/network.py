"""FlowNet-S for flow pretraining: vsvio's visual encoder plus FlowNet-S's refinement decoder.

The encoder layers are the ones :class:`vsvio.model.visual.VisualEncoder` builds for the
preset (same blocks, widths, dropout), taken without its linear head, so what is pretrained
here is exactly what the VIO model runs. The state_dict uses FlowNet-S's names
(``conv1.0.weight`` …, ``deconv5.0.weight``, ``predict_flow6.weight``,
``upsampled_flow6_to_5.weight``), so a checkpoint loads into a VIO through
:func:`vsvio.model.import_original.load_flownet`, the path of the published ``flownets_bn``
file, which keeps the encoder keys and ignores the decoder ones.

The decoder is FlowNet-S's (Dosovitskiy et al., ICCV 2015), with its channels scaled by the
encoder's width: at every level ``k = 5 … 2`` a 4×4 stride-2 transposed conv of the coarser
features and of the coarser flow is concatenated with the encoder's skip feature, and a 3×3
conv predicts the flow at that level. Two differences from the published network:

* no ``conv6_1``: the VIO encoder ends at ``conv6``, and letting the coarsest flow head read
  ``conv6`` directly makes the layer that VIO uses learn about motion;
* odd input sizes (the tiny preset's 64×208 gives 2×7 at ``conv5``): a stride-2 conv gives
  ``ceil(n/2)``, so an upsampled map is never smaller than its skip and is cropped to it.

The network predicts ``flow / div_flow`` (FlowNet's 20) at strides 4 … 64, each in pixels of
the full-resolution input.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from vsvio.model.config import ModelConfig
from vsvio.model.visual import FLOWNET_LAYERS, VisualEncoder

#: FlowNet's flow scaling: the network outputs ``flow / DIV_FLOW``.
DIV_FLOW = 20.0

#: Encoder layers in order (conv1 … conv6).
ENCODER_LAYERS: tuple[str, ...] = tuple(name for name, *_ in FLOWNET_LAYERS)

#: (level k, transposed-conv channels at width 1, encoder skip joined at level k).
DECODER_LEVELS: tuple[tuple[int, int, str], ...] = (
    (5, 512, "conv5_1"),
    (4, 256, "conv4_1"),
    (3, 128, "conv3_1"),
    (2, 64, "conv2"),
)

#: Input pixels per output pixel of flow2 … flow6 (the order of :meth:`FlowNetS.forward`).
FLOW_STRIDES: tuple[int, ...] = (4, 8, 16, 32, 64)


def deconv_block(c_in: int, c_out: int) -> nn.Sequential:
    """FlowNet's upsampling block: bias-free 4×4 stride-2 transposed conv, LeakyReLU(0.1)."""
    return nn.Sequential(
        nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1, bias=False),
        nn.LeakyReLU(0.1, inplace=True),
    )


def flow_head(c_in: int) -> nn.Conv2d:
    """3×3 conv to the two flow channels ``(u, v)``."""
    return nn.Conv2d(c_in, 2, 3, stride=1, padding=1, bias=False)


def crop_like(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """The top-left ``like``-sized part of ``x`` (``(..., h, w)``)."""
    return x[..., : like.shape[-2], : like.shape[-1]]


class FlowNetS(nn.Module):
    """Two stacked frames → flow at five scales.

    Args:
        config: the VIO model config of the preset (``image_size``, ``visual_width`` and
            ``visual_dropout`` are used).
        preset: model preset name, recorded in checkpoints.
        div_flow: the network predicts ``flow / div_flow``.

    Attributes:
        config: ``config``, so that :func:`vsvio.model.save_checkpoint` records it.
    """

    def __init__(self, config: ModelConfig, preset: str = "custom", div_flow: float = DIV_FLOW):
        super().__init__()
        self.config = config
        self.preset = preset
        self.div_flow = float(div_flow)
        encoder = VisualEncoder(
            config.image_size, width=config.visual_width, v_dim=1, dropout=config.visual_dropout
        )
        channels: dict[str, int] = {}
        for name in ENCODER_LAYERS:
            block = getattr(encoder, name)
            self.add_module(name, block)
            channels[name] = block[0].out_channels
        width = float(config.visual_width)
        c_in = channels["conv6"]
        self.predict_flow6 = flow_head(c_in)
        for level, c_deconv, skip in DECODER_LEVELS:
            c_out = max(4, int(round(c_deconv * width)))
            self.add_module(f"deconv{level}", deconv_block(c_in, c_out))
            self.add_module(
                f"upsampled_flow{level + 1}_to_{level}",
                nn.ConvTranspose2d(2, 2, 4, stride=2, padding=1, bias=False),
            )
            c_in = channels[skip] + c_out + 2
            self.add_module(f"predict_flow{level}", flow_head(c_in))

    def forward(self, pairs: torch.Tensor) -> list[torch.Tensor]:
        """Predict flow.

        Args:
            pairs: ``(B, 6, h, w)`` frames t and t+1 stacked on channels, each normalised as
                ``x/255 - 0.5`` (:func:`vsvio.data.preprocess.normalize`).

        Returns:
            ``[flow2, …, flow6]``: ``(B, 2, ceil(h/s), ceil(w/s))`` for the strides ``s`` of
            :data:`FLOW_STRIDES`, in full-resolution pixels divided by ``div_flow``.
        """
        features: dict[str, torch.Tensor] = {}
        x = pairs
        for name in ENCODER_LAYERS:
            x = getattr(self, name)(x)
            features[name] = x
        flow = self.predict_flow6(x)
        flows = [flow]
        for level, _, skip_name in DECODER_LEVELS:
            skip = features[skip_name]
            up_features = crop_like(getattr(self, f"deconv{level}")(x), skip)
            up_flow = crop_like(getattr(self, f"upsampled_flow{level + 1}_to_{level}")(flow), skip)
            x = torch.cat([skip, up_features, up_flow], dim=1)
            flow = getattr(self, f"predict_flow{level}")(x)
            flows.append(flow)
        return flows[::-1]

    def full_resolution(self, flow2: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """``flow2`` → ``(B, 2, h, w)`` flow in pixels at the input size ``size = (h, w)``.

        Bilinear ×4 upsampling then a crop, so the output grid lines up with the strided
        grid :func:`vsvio.flow.loss.downsample_flow` pools the ground truth onto.
        """
        up = F.interpolate(
            flow2, scale_factor=FLOW_STRIDES[0], mode="bilinear", align_corners=False
        )
        return self.div_flow * up[..., : size[0], : size[1]]


def build_flownet(
    config: ModelConfig, preset: str = "custom", div_flow: float = DIV_FLOW, device: Any = "cpu"
) -> FlowNetS:
    """A :class:`FlowNetS` for a VIO model config, on ``device``."""
    return FlowNetS(config, preset=preset, div_flow=div_flow).to(device)
