"""Inference-only copies of the heavy parts: the folded visual encoder and the LSTM step.

Both are built once from a trained :class:`~vsvio.model.vio.VIO` and never train. What
makes them fast on this project's CPU (measurements in ``bench/NOTES.md``):

* **Encoder**: each BatchNorm is folded into its convolution (one op less per block, and
  the bias comes free), the weights are cast to the engine's dtype and stored
  channels-last, and on the CPU they are packed once into oneDNN's blocked layout with the
  LeakyReLU fused as a post-op (``torch.ops.mkldnn._convolution_pointwise``, the op that
  ``torch.compile`` with freezing emits). Eager ``F.conv2d`` re-lays the weights out on
  every call, which costs most on the deep, weight-heavy layers. In bf16 this runs on
  AMX where the CPU has it.
* **LSTM**: one matrix-vector product per layer over ``[x, h]`` with ``[W_ih | W_hh]``
  (the weights read once, in the engine's dtype, packed for oneDNN in bf16), the gate
  arithmetic in fp32, state updated in place. With concatenation
  fusion, layer 0's columns for the visual feature are a separate matrix that a skipped
  frame never reads: its visual feature is zero.
"""

from __future__ import annotations

import logging

import torch
import torch.nn.functional as F
from torch import nn

from vsvio.model.visual import VisualEncoder

logger = logging.getLogger(__name__)

_LEAKY_SLOPE = 0.1  # FlowNet-S's LeakyReLU
#: Weights below this many elements stay unpacked (:class:`MatVec`).
PACK_MIN_WEIGHTS = 1 << 20


def fold_batchnorm(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Weight and bias of one convolution that equals ``bn(conv(x))`` in eval mode (fp32)."""
    scale = bn.weight.detach().float() / torch.sqrt(bn.running_var.float() + bn.eps)
    weight = conv.weight.detach().float() * scale[:, None, None, None]
    bias = bn.bias.detach().float() - bn.running_mean.float() * scale
    if conv.bias is not None:
        bias = bias + conv.bias.detach().float() * scale
    return weight, bias


def mkldnn_packing_available() -> bool:
    """Whether this torch build has the oneDNN conv ops used for packed weights."""
    ops = torch.ops.mkldnn
    return (
        torch.backends.mkldnn.is_available()
        and hasattr(ops, "_convolution_pointwise")
        and hasattr(ops, "_reorder_convolution_weight")
    )


class _ConvLayer:
    """One folded conv + LeakyReLU: packed oneDNN weights or plain ``F.conv2d``."""

    def __init__(self, weight, bias, stride, padding, input_shape, pack: bool) -> None:
        self.stride, self.padding = list(stride), list(padding)
        self.weight, self.bias = weight, bias
        self.packed = False
        if pack:
            try:
                self.weight = torch.ops.mkldnn._reorder_convolution_weight(
                    weight, self.padding, self.stride, [1, 1], 1, list(input_shape)
                )
                self.packed = True
            except RuntimeError as exc:  # an old or unusual build: fall back, but say so
                logger.warning("oneDNN weight packing failed (%s); using F.conv2d", exc)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if self.packed:
            return torch.ops.mkldnn._convolution_pointwise(
                x, self.weight, self.bias, self.padding, self.stride, [1, 1], 1,
                "leaky_relu", [_LEAKY_SLOPE], "",
            )  # fmt: skip
        return F.leaky_relu_(F.conv2d(x, self.weight, self.bias, self.stride, self.padding),
                             _LEAKY_SLOPE)  # fmt: skip


class MatVec:
    """``x @ W.t() (+ b)`` for one row ``x (1, K)``, the shape of every linear in the step.

    On the CPU in bf16 the weights are packed once for oneDNN's inner product
    (``torch.ops.mkldnn._linear_pointwise``): at batch 1 that is 1.7x faster than
    ``F.linear`` for the encoder's 512x32768 head and 1.5x for the LSTM's matrices, where
    plain bf16 matmuls are no faster than fp32 (bench/NOTES.md §4). Elsewhere ``torch.mv``.

    Args:
        weight: ``(N, K)`` in the dtype and on the device to run.
        bias: ``(N,)`` of the same dtype, or ``None``.
        pack: allow the packed oneDNN path (``False``: always ``torch.mv``).
    """

    def __init__(self, weight: torch.Tensor, bias: torch.Tensor | None, pack: bool = True):
        self.weight, self.bias = weight.contiguous(), bias
        self.packed = False
        # small matrices (the tiny preset's) are faster through torch.mv: a oneDNN call costs
        # ~50 us of fixed overhead
        big = weight.numel() >= PACK_MIN_WEIGHTS
        if pack and big and weight.device.type == "cpu" and weight.dtype == torch.bfloat16:
            if hasattr(torch.ops.mkldnn, "_reorder_linear_weight") and mkldnn_packing_available():
                try:
                    self.weight = torch.ops.mkldnn._reorder_linear_weight(self.weight, 1)
                    self.packed = True
                except RuntimeError as exc:
                    logger.warning("oneDNN linear packing failed (%s); using torch.mv", exc)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if self.packed:
            return torch.ops.mkldnn._linear_pointwise(x, self.weight, self.bias, "none", [], "")
        y = torch.mv(self.weight, x[0])
        return (y if self.bias is None else y.add_(self.bias))[None]


class FastEncoder:
    """The visual encoder for inference: folded BN, one dtype, channels-last, packed.

    Args:
        encoder: the trained encoder (its weights are copied; it is left untouched).
        dtype: ``torch.float32`` or ``torch.bfloat16``.
        device: where to run.
        pack: pack the weights for oneDNN (CPU only; ``None``: when available).

    Call it on ``(1, 6, h, w)`` pairs of ``dtype`` (channels-last is fastest); it returns
    ``(1, v_dim)`` in ``dtype``.
    """

    def __init__(
        self,
        encoder: VisualEncoder,
        dtype: torch.dtype,
        device: torch.device,
        pack: bool | None = None,
    ) -> None:
        device = torch.device(device)
        if pack is None:
            pack = device.type == "cpu" and mkldnn_packing_available()
        pack = bool(pack)
        h, w = encoder.image_size
        shape = [1, 6, h, w]
        self.layers: list[_ConvLayer] = []
        with torch.no_grad():
            for block in encoder.conv_layers():
                conv, bn = block[0], block[1]
                weight, bias = fold_batchnorm(conv, bn)
                weight = weight.to(device, dtype).contiguous(memory_format=torch.channels_last)
                layer = _ConvLayer(weight, bias.to(device, dtype), conv.stride, conv.padding,
                                   shape, pack)  # fmt: skip
                self.layers.append(layer)
                k, s, p = conv.kernel_size[0], conv.stride[0], conv.padding[0]
                shape = [1, conv.out_channels, (shape[2] + 2 * p - k) // s + 1,
                         (shape[3] + 2 * p - k) // s + 1]  # fmt: skip
            # The head reads the conv6 output in NHWC order, the order channels-last keeps
            # it in memory, so flattening is a view instead of a copy.
            c, oh, ow = shape[1:]
            head = encoder.visual_head.weight.detach().view(-1, c, oh, ow).permute(0, 2, 3, 1)
            head = head.reshape(head.shape[0], -1).to(device, dtype)
            self.head = MatVec(head, encoder.visual_head.bias.detach().to(device, dtype), pack)
        self.packed = all(layer.packed for layer in self.layers)

    def __call__(self, pairs: torch.Tensor) -> torch.Tensor:
        x = pairs
        for layer in self.layers:
            x = layer(x)
        return self.head(x.permute(0, 2, 3, 1).reshape(1, -1))


class FastLSTM:
    """A stacked ``nn.LSTM``'s single step at batch 1, state updated in place.

    Args:
        rnn: the trained LSTM (``batch_first``, unidirectional, with biases).
        visual_dim: with concatenation fusion, the length of the visual feature at the
            start of layer 0's input; its columns become a separate matrix (0: none).
        dtype: the weights' dtype (the gate arithmetic and the state stay fp32).
        device: where to run.
        pack: allow packed oneDNN matrix-vector products (see :class:`MatVec`).
    """

    def __init__(
        self,
        rnn: nn.LSTM,
        visual_dim: int,
        dtype: torch.dtype,
        device: torch.device,
        pack: bool = True,
    ) -> None:
        self.hidden, self.layers = rnn.hidden_size, rnn.num_layers
        self.visual_dim = visual_dim
        self.dtype = dtype
        self.weights: list[MatVec] = []  # [W_ih | W_hh] (4H, in + H) per layer
        self.biases: list[torch.Tensor] = []
        self.inputs: list[torch.Tensor] = []  # reused [x, h] rows
        with torch.no_grad():
            for layer in range(self.layers):
                w_ih = getattr(rnn, f"weight_ih_l{layer}").detach().float()
                w_hh = getattr(rnn, f"weight_hh_l{layer}").detach().float()
                bias = getattr(rnn, f"bias_ih_l{layer}") + getattr(rnn, f"bias_hh_l{layer}")
                if layer == 0 and visual_dim:
                    self.visual_weight = MatVec(w_ih[:, :visual_dim].to(device, dtype), None, pack)
                    w_ih = w_ih[:, visual_dim:]
                joined = torch.cat([w_ih, w_hh], dim=1)
                self.weights.append(MatVec(joined.to(device, dtype), None, pack))
                self.biases.append(bias.detach().float().to(device)[None])
                self.inputs.append(torch.zeros(1, joined.shape[1], device=device, dtype=dtype))
        self.gates32 = torch.zeros(1, 4 * self.hidden, device=device)
        self.tanh_c = torch.zeros(1, self.hidden, device=device)

    def step(
        self,
        x: torch.Tensor,
        h: torch.Tensor,
        c: torch.Tensor,
        visual: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """One step.

        Args:
            x: ``(1, in)`` layer-0 input without the visual columns (with concatenation
                fusion: the inertial feature; otherwise the whole fused feature).
            h, c: ``(layers, 1, H)`` fp32 state, overwritten with the new one.
            visual: ``(1, visual_dim)`` visual feature, or ``None`` for a skipped frame.

        Returns:
            ``(1, H)`` the top layer's new hidden state (a view of ``h``).
        """
        hidden = self.hidden
        for layer in range(self.layers):
            row = self.inputs[layer]
            n_in = row.shape[1] - hidden
            row[:, :n_in].copy_(x)
            row[:, n_in:].copy_(h[layer])
            gates = torch.add(self.weights[layer](row), self.biases[layer], out=self.gates32)
            if layer == 0 and visual is not None:
                gates.add_(self.visual_weight(visual.to(self.dtype)))
            ifgo = gates.view(4, hidden)  # nn.LSTM's gate order: input, forget, cell, output
            ifgo[:2].sigmoid_()
            ifgo[2].tanh_()
            ifgo[3].sigmoid_()
            cell = c[layer]
            cell.mul_(ifgo[1]).addcmul_(ifgo[0], ifgo[2])
            torch.tanh(cell, out=self.tanh_c)
            torch.mul(ifgo[3], self.tanh_c, out=h[layer])
            x = h[layer]
        return h[-1]
