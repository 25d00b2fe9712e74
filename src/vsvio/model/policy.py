"""The visual-modality selection policy and its Gumbel-Softmax straight-through sampler.

Index convention (kept from the original code so that its checkpoints import unchanged):
**logit index 0 = use the visual encoder**, index 1 = skip it. Everything outside this
module sees decisions as ``1`` = vision used, ``0`` = skipped
(``decision = onehot[..., VISION]``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

#: Logit index meaning "run the visual encoder" (the original's convention).
VISION = 0


class RunningStandardize(nn.Module):
    """Per-feature ``(x - mean) / std`` with running statistics, in training as at inference.

    The policy's two inputs live on different scales: the inertial feature spreads by ~2 per
    dimension, the LSTM state moves by ~0.02 from one gap to the next, and that small
    movement is what says how long ago vision last ran (issue 21's probe: a LayerNorm over
    the raw concatenation let the policy ignore it). Standardising every feature puts both
    on one scale. BatchNorm would do that too, but with *batch* statistics in training: the
    windows of a batch sit at the same step, so the batch mean removes exactly the "vision
    ran k gaps ago" that they share. Here training updates an exponential moving average
    and normalises with it, so the train-time and inference-time policies are one function
    (an affine map, which the fast engine folds into the next linear layer).

    Args:
        dim: feature count.
        momentum: weight of each new batch in the moving average (the first batch sets it).
    """

    def __init__(self, dim: int, momentum: float = 0.01, eps: float = 1e-6) -> None:
        super().__init__()
        self.momentum, self.eps = momentum, eps
        self.register_buffer("running_mean", torch.zeros(dim))
        self.register_buffer("running_var", torch.ones(dim))
        self.register_buffer("batches_seen", torch.zeros((), dtype=torch.long))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training and x.shape[0] > 1:  # one row has no spread to learn from
            with torch.no_grad():
                rows = x.detach().reshape(-1, x.shape[-1]).float()
                weight = 1.0 if int(self.batches_seen) == 0 else self.momentum
                self.running_mean.lerp_(rows.mean(0), weight)
                self.running_var.lerp_(rows.var(0, unbiased=False), weight)
                self.batches_seen += 1
        scale, shift = self.affine()
        return x * scale + shift

    def affine(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(scale, shift)`` with ``forward(x) == x * scale + shift``."""
        scale = torch.rsqrt(self.running_var + self.eps)
        return scale, -self.running_mean * scale


class Policy(nn.Module):
    """3-layer MLP over ``[x_imu, h_prev]`` (and optionally the last correction) → 2 logits.

    Layout ``net = Sequential(Linear, LeakyReLU, BN, Linear, LeakyReLU, BN, Linear)``,
    indices 0/2/3/5/6 as in the original ``Policy_net.net``; with ``standardize`` the input
    first goes through :class:`RunningStandardize` (``input_norm``, outside ``net`` so that
    the original's names still map).

    Args:
        i_dim: inertial feature length.
        hidden: LSTM hidden size (``h_prev`` is the last layer's hidden state).
        widths: the two hidden widths (paper: 256, 32).
        norm: ``batch`` (the paper's BatchNorm) or ``layer`` (LayerNorm, same layout).
        standardize: standardise each input feature first (see :class:`RunningStandardize`).
        detach_inertial: cut the policy's gradient from the inertial feature too, as the
            original does, so the usage penalty cannot reshape the inertial encoder.
        extra_dim: length of a further input after ``[x_imu, h_prev]`` (the last visual
            gap's correction, 6; 0: none, the paper's policy).
    """

    def __init__(
        self,
        i_dim: int,
        hidden: int,
        widths: tuple[int, int] = (256, 32),
        norm: str = "batch",
        standardize: bool = False,
        detach_inertial: bool = True,
        extra_dim: int = 0,
    ) -> None:
        super().__init__()
        w1, w2 = widths
        norm_layer = nn.BatchNorm1d if norm == "batch" else nn.LayerNorm
        self.detach_inertial, self.extra_dim = detach_inertial, extra_dim
        width = i_dim + hidden + extra_dim
        self.input_norm = RunningStandardize(width) if standardize else None
        self.net = nn.Sequential(
            nn.Linear(width, w1),
            nn.LeakyReLU(0.1, inplace=True),
            norm_layer(w1),
            nn.Linear(w1, w2),
            nn.LeakyReLU(0.1, inplace=True),
            norm_layer(w2),
            nn.Linear(w2, 2),
        )

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        # Standardisation statistics that were never updated carry no information, so a
        # checkpoint may go either way across them: a warm-up (which never runs the policy)
        # is shared by runs with and without standardisation, and an older checkpoint
        # without them starts a standardised fine-tuning with fresh ones.
        norm = f"{prefix}input_norm."
        seen = state_dict.get(norm + "batches_seen")
        untrained = seen is None or int(seen) == 0
        if untrained:
            self._widen_for_extra_input(state_dict, prefix)
        if self.input_norm is None and seen is not None and int(seen) == 0:
            for key in [k for k in state_dict if k.startswith(norm)]:
                del state_dict[key]
        elif self.input_norm is not None and seen is None:
            for name, buffer in self.input_norm.named_buffers():
                state_dict[norm + name] = buffer.detach().clone()
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def _widen_for_extra_input(self, state_dict: dict, prefix: str) -> None:
        """A policy without the extra input loads into one with it (a shared warm-up, which
        never trains the policy): the common columns are the checkpoint's, the extra ones
        this module's fresh ones (and fresh statistics for them)."""
        key = f"{prefix}net.0.weight"
        weight = state_dict.get(key)
        mine = self.net[0].weight
        if not self.extra_dim or weight is None or weight.shape[1] == mine.shape[1]:
            return
        state_dict[key] = torch.cat([weight, mine.detach()[:, weight.shape[1] :]], dim=1)
        if self.input_norm is not None:
            for name in ("running_mean", "running_var"):
                old = state_dict.get(f"{prefix}input_norm.{name}")
                if old is not None:
                    fresh = getattr(self.input_norm, name).detach()[old.shape[0] :]
                    state_dict[f"{prefix}input_norm.{name}"] = torch.cat([old, fresh])

    def forward(
        self, fi: torch.Tensor, h_prev: torch.Tensor, extra: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Logits for one step.

        Args:
            fi: ``(B, i_dim)`` inertial feature of the current gap.
            h_prev: ``(B, hidden)`` previous last-layer LSTM hidden state; detached here so
                the policy cannot steer the pose network's memory.
            extra: ``(B, extra_dim)`` the further input (detached; ``None``: zeros).

        Returns:
            ``(B, 2)`` logits, index :data:`VISION` = use vision.
        """
        if self.detach_inertial:
            fi = fi.detach()
        parts = [fi, h_prev.detach()]
        if self.extra_dim:
            if extra is None:
                extra = fi.new_zeros(fi.shape[0], self.extra_dim)
            parts.append(extra.detach().to(fi.dtype))
        x = torch.cat(parts, dim=-1)
        if self.input_norm is not None:
            x = self.input_norm(x)
        for layer in self.net:
            if isinstance(layer, nn.BatchNorm1d) and self.training and x.shape[0] == 1:
                # Batch statistics of one row are undefined; a single sequence in
                # training mode (streaming fine-tuning) uses the running statistics.
                x = F.batch_norm(
                    x, layer.running_mean, layer.running_var, layer.weight, layer.bias,
                    training=False, eps=layer.eps,
                )  # fmt: skip
            else:
                x = layer(x)
        return x


def vision_probability(logits: torch.Tensor) -> torch.Tensor:
    """``(B, 2)`` logits → ``(B,)`` probability of using vision."""
    return torch.softmax(logits, dim=-1)[..., VISION]


def gumbel_softmax_st(
    logits: torch.Tensor, temperature: float, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Straight-through Gumbel-Softmax: one-hot forward, soft gradient backward.

    Written out rather than ``F.gumbel_softmax`` because that one cannot take a
    ``torch.Generator``, and seeded runs must be reproducible.

    Args:
        logits: ``(B, 2)``.
        temperature: Gumbel-Softmax temperature (> 0).
        generator: random source (``None``: the global one).

    Returns:
        ``(B, 2)`` one-hot values carrying the gradient of the tempered softmax.
    """
    noise = torch.empty_like(logits).exponential_(generator=generator).log_().neg_()
    soft = torch.softmax((logits + noise) / temperature, dim=-1)
    hard = F.one_hot(soft.argmax(dim=-1), soft.shape[-1]).to(soft.dtype)
    return hard - soft.detach() + soft
