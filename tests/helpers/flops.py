"""FLOPs of the tiny preset's visual encoder, counted by hand (not by vsvio's accounting).

FLOPs = 2 × multiply-accumulates, the convention of ``torch.utils.flop_counter``.
"""

from __future__ import annotations

# The tiny preset's FlowNet-S encoder on a 64×208 pair (6 channels), width 1/8, worked out
# on paper: a k×k conv, stride s, padding (k-1)/2 maps H to (H + 2p - k) // s + 1, and costs
# c_out · c_in · k² · H_out · W_out multiply-accumulates.
#   layer    c_out c_in  k  H_out W_out            MACs
TINY_CONVS = [
    ("conv1",      8,   6, 7,   32,  104),  # 7 827 456
    ("conv2",     16,   8, 5,   16,   52),  # 2 662 400
    ("conv3",     32,  16, 5,    8,   26),  # 2 662 400
    ("conv3_1",   32,  32, 3,    8,   26),  # 1 916 928
    ("conv4",     64,  32, 3,    4,   13),  #   958 464
    ("conv4_1",   64,  64, 3,    4,   13),  # 1 916 928
    ("conv5",     64,  64, 3,    2,    7),  #   516 096
    ("conv5_1",   64,  64, 3,    2,    7),  #   516 096
    ("conv6",    128,  64, 3,    1,    4),  #   294 912
]  # fmt: skip
TINY_CONV_MACS = 19_271_680  # the sum of the column above
TINY_HEAD_MACS = (128 * 1 * 4) * 64  # flattened conv6 (128 × 1 × 4) → v_dim 64
TINY_ENCODER_FLOPS = 2 * (TINY_CONV_MACS + TINY_HEAD_MACS)  # 38 608 896
