"""The visual encoder: FlowNet-S (batch-norm variant) convolutions and a linear head.

Submodule names follow FlowNet-S exactly (``conv1`` … ``conv6``, each a
``Sequential(Conv2d, BatchNorm2d, LeakyReLU, Dropout)``), so that a FlowNet-S checkpoint
key ``conv3_1.0.weight`` and an original Visual-Selective-VIO key
``Feature_net.conv3_1.0.weight`` both map by a prefix change only:

=================================  ====================================
original / FlowNet key             vsvio key (``VIO`` state_dict)
=================================  ====================================
``conv{k}.0.weight`` (FlowNet)     ``visual_encoder.conv{k}.0.weight``
``Feature_net.conv{k}.*``          ``visual_encoder.conv{k}.*``
``Feature_net.visual_head.*``      ``visual_encoder.visual_head.*``
=================================  ====================================
"""

from __future__ import annotations

import torch
from torch import nn

#: (name, out_channels at width 1, kernel, stride) of the FlowNet-S encoder up to conv6.
FLOWNET_LAYERS: tuple[tuple[str, int, int, int], ...] = (
    ("conv1", 64, 7, 2),
    ("conv2", 128, 5, 2),
    ("conv3", 256, 5, 2),
    ("conv3_1", 256, 3, 1),
    ("conv4", 512, 3, 2),
    ("conv4_1", 512, 3, 1),
    ("conv5", 512, 3, 2),
    ("conv5_1", 512, 3, 1),
    ("conv6", 1024, 3, 2),
)


def conv_block(c_in: int, c_out: int, kernel: int, stride: int, dropout: float) -> nn.Sequential:
    """FlowNet-S BN block: bias-free conv (the BN carries the bias), BN, LeakyReLU(0.1), dropout."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=(kernel - 1) // 2, bias=False),
        nn.BatchNorm2d(c_out),
        nn.LeakyReLU(0.1, inplace=True),
        nn.Dropout(dropout),
    )


def scaled_channels(width: float) -> list[int]:
    """Output channels of each encoder layer at a width multiplier (at least 4)."""
    return [max(4, int(round(c * width))) for _, c, _, _ in FLOWNET_LAYERS]


def conv_output_size(image_size: tuple[int, int]) -> tuple[int, int]:
    """Spatial size ``(h, w)`` of the conv6 output for an input of ``image_size``."""
    h, w = image_size
    for _, _, kernel, stride in FLOWNET_LAYERS:
        pad = (kernel - 1) // 2
        h = (h + 2 * pad - kernel) // stride + 1
        w = (w + 2 * pad - kernel) // stride + 1
    return h, w


class VisualEncoder(nn.Module):
    """Two stacked RGB frames → one visual feature.

    Args:
        image_size: ``(h, w)`` input size in pixels.
        width: channel multiplier (1.0 = the FlowNet-S channels).
        v_dim: output feature length.
        dropout: dropout after each conv block.
    """

    def __init__(
        self,
        image_size: tuple[int, int],
        width: float = 1.0,
        v_dim: int = 512,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        channels = scaled_channels(width)
        c_in = 6
        for (name, _, kernel, stride), c_out in zip(FLOWNET_LAYERS, channels, strict=True):
            self.add_module(name, conv_block(c_in, c_out, kernel, stride, dropout))
            c_in = c_out
        out_h, out_w = conv_output_size(image_size)
        self.flat_dim = c_in * out_h * out_w
        self.visual_head = nn.Linear(self.flat_dim, v_dim)
        self.image_size = tuple(image_size)

    def conv_layers(self) -> list[nn.Sequential]:
        """The conv blocks in order (conv1 … conv6)."""
        return [getattr(self, name) for name, *_ in FLOWNET_LAYERS]

    def forward(self, pairs: torch.Tensor) -> torch.Tensor:
        """Encode frame pairs.

        Args:
            pairs: ``(K, 6, h, w)`` float, frame t and frame t+1 stacked on channels,
                each normalised as ``x/255 - 0.5``.

        Returns:
            ``(K, v_dim)`` features.
        """
        x = pairs
        for block in self.conv_layers():
            x = block(x)
        return self.visual_head(x.flatten(1))
