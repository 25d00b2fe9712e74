"""The inertial encoder: three conv1d blocks over one 11-sample IMU window, then a linear.

Names follow the original (``encoder_conv`` = ``Sequential`` of
``Conv1d, BN, LeakyReLU, Dropout`` × 3 at indices 0/4/8, and ``proj``), so the original key
``Feature_net.inertial_encoder.encoder_conv.4.weight`` becomes
``inertial_encoder.encoder_conv.4.weight``.
"""

from __future__ import annotations

import torch
from torch import nn

from vsvio.conventions import IMU_WINDOW


class InertialEncoder(nn.Module):
    """IMU windows → inertial features.

    Args:
        channels: output channels of the three conv1d layers (paper: 64, 128, 256).
        i_dim: output feature length.
        dropout: dropout after each conv block.
    """

    def __init__(
        self,
        channels: tuple[int, int, int] = (64, 128, 256),
        i_dim: int = 256,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 6
        for c_out in channels:
            layers += [
                nn.Conv1d(c_in, c_out, kernel_size=3, padding=1),
                nn.BatchNorm1d(c_out),
                nn.LeakyReLU(0.1, inplace=True),
                nn.Dropout(dropout),
            ]
            c_in = c_out
        self.encoder_conv = nn.Sequential(*layers)
        self.proj = nn.Linear(c_in * IMU_WINDOW, i_dim)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """Encode IMU windows.

        Args:
            windows: ``(B, T, 11, 6)`` float, columns ``ax ay az`` (m/s²), ``wx wy wz``
                (rad/s), unnormalised as in the original.

        Returns:
            ``(B, T, i_dim)`` features.
        """
        b, t = windows.shape[:2]
        x = windows.reshape(b * t, IMU_WINDOW, 6).transpose(1, 2)  # conv over time
        x = self.encoder_conv(x)
        return self.proj(x.flatten(1)).view(b, t, -1)
