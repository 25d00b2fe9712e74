"""The pose network: fused features → a stacked LSTM → an MLP → the relative pose.

Names follow the original ``Pose_net`` (``rnn``, ``regressor``), so its checkpoints import
by a prefix change (:mod:`vsvio.model.import_original`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class PoseLSTM(nn.Module):
    """Fused features → LSTM → MLP → relative pose (names as the original ``Pose_net``)."""

    def __init__(
        self, in_dim: int, hidden: int, layers: int, dropout: float, regressor_hidden: int
    ) -> None:
        super().__init__()
        self.rnn = nn.LSTM(
            in_dim, hidden, num_layers=layers, batch_first=True,
            dropout=dropout if layers > 1 else 0.0,
        )  # fmt: skip
        self.dropout = nn.Dropout(dropout)
        self.regressor = nn.Sequential(
            nn.Linear(hidden, regressor_hidden), nn.LeakyReLU(0.1, inplace=True),
            nn.Linear(regressor_hidden, 6),
        )  # fmt: skip

    def run(
        self, fused: torch.Tensor, hc: tuple[torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """``(B, T, in_dim)`` → LSTM outputs ``(B, T, hidden)`` and the new ``(h, c)``."""
        if fused.shape[1] == 1:
            return self._single_step(fused, hc)
        return self.rnn(fused, hc)

    def _single_step(
        self, fused: torch.Tensor, hc: tuple[torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        # Written out with the nn.LSTM's own weights because, on CPU, oneDNN's LSTM lays
        # its weights out afresh on every call: one step of the paper's 2x1024 LSTM took
        # 32 ms that way and 8 ms as plain matmuls. Streaming runs one step per frame.
        rnn = self.rnn
        batch = fused.shape[0]
        if hc is None:
            zeros = fused.new_zeros(rnn.num_layers, batch, rnn.hidden_size)
            hc = (zeros, zeros)
        x = fused[:, 0]
        h_out, c_out = [], []
        for layer in range(rnn.num_layers):
            if layer > 0:
                x = F.dropout(x, rnn.dropout, self.training)
            gates = F.linear(
                x, getattr(rnn, f"weight_ih_l{layer}"), getattr(rnn, f"bias_ih_l{layer}")
            )
            gates = gates + F.linear(
                hc[0][layer], getattr(rnn, f"weight_hh_l{layer}"), getattr(rnn, f"bias_hh_l{layer}")
            )
            i, f, g, o = gates.chunk(4, dim=-1)  # nn.LSTM's gate order
            c = torch.sigmoid(f) * hc[1][layer] + torch.sigmoid(i) * torch.tanh(g)
            x = torch.sigmoid(o) * torch.tanh(c)
            h_out.append(x)
            c_out.append(c)
        return x[:, None], (torch.stack(h_out), torch.stack(c_out))

    def regress(self, out: torch.Tensor) -> torch.Tensor:
        """LSTM outputs ``(B, T, hidden)`` → poses ``(B, T, 6)``."""
        return self.regressor(self.dropout(out))
