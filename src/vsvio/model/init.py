"""The paper's weight initialisation (``train.init=paper``), against PyTorch's defaults.

The paper's network starts from Kaiming-normal weights (fan-in, gain √2) in every
convolution, linear layer and LSTM matrix, zero biases, BatchNorm at the identity, and an
LSTM forget-gate bias of 1, so that the cell state starts by keeping what it holds.
PyTorch's defaults (``train.init=torch``) give convolutions and linear layers
Kaiming-*uniform* weights with ``a = √5`` (std ``1/√(3·fan_in)``, √6 smaller than the
paper's ``√(2/fan_in)``) and uniform biases, and the LSTM uniform weights and biases in
``±1/√hidden``. Issue 21 lists the difference as one that could flatten the policy
(docs/policy.md P11).

``nn.LSTM`` adds two bias vectors per layer (``bias_ih`` and ``bias_hh``); the forget
gate's *sum* is set to 1 (``bias_ih``'s forget slice 1, ``bias_hh``'s 0).
"""

from __future__ import annotations

import torch
from torch import nn

#: Initialisations a run may start from (``train.init``).
INITS: tuple[str, ...] = ("torch", "paper")


@torch.no_grad()
def paper_init(module: nn.Module) -> nn.Module:
    """Re-initialise every layer of ``module`` in place as the paper does; returns it."""
    for layer in module.modules():
        if isinstance(layer, nn.Conv1d | nn.Conv2d | nn.Linear):
            nn.init.kaiming_normal_(layer.weight)
            if layer.bias is not None:
                layer.bias.zero_()
        elif isinstance(layer, nn.modules.batchnorm._BatchNorm | nn.LayerNorm):
            if layer.weight is not None:
                layer.weight.fill_(1.0)
                layer.bias.zero_()
        elif isinstance(layer, nn.LSTM):
            _lstm(layer)
    return module


def _lstm(lstm: nn.LSTM) -> None:
    hidden = lstm.hidden_size
    for name, param in lstm.named_parameters():
        if name.startswith("weight"):
            nn.init.kaiming_normal_(param)
        elif name.startswith("bias"):
            param.zero_()
            if name.startswith("bias_ih"):  # gate order: input, forget, cell, output
                param[hidden : 2 * hidden] = 1.0
