"""The adaptive VIO network: encoders, fusion, pose LSTM and policy, with real skipping.

The step of the paper's Figure 2 is defined here once, as four public parts that
``forward``, every streaming engine (:mod:`vsvio.engine`) and the ONNX graphs
(:mod:`vsvio.export`) are built from:

1. :meth:`VIO.inertial_feature`: the inertial encoder on the gap's IMU window;
2. :meth:`VIO.policy_logits`: the policy over ``[x_imu, h_prev]``, before any vision;
3. :meth:`VIO.encode`: the visual encoder on the frame pair, only where the decision is 1;
4. :meth:`VIO.update`: fusion, the LSTM, the pose regressor and the rotation prior.

``forward`` runs them over windows of ``T`` gaps (fixed schedules in one batch, ``learned``
one gap at a time, since its decision at ``t`` needs ``h_{t-1}``).

When the encoder runs (the point of this module):

* ``learned`` while training with gradients: on every gap, then multiplied by the
  straight-through decision, because the policy's gradient flows through that product.
* everything else (fixed strategies; ``learned`` under ``torch.no_grad()`` or in eval
  mode): only on the (batch, step) pairs whose decision is 1, gathered into one batched
  call (one per step for ``learned``, whose decision at ``t`` needs ``h_{t-1}``) and
  scattered back; skipped gaps get a zero feature, identical to the masked computation.

State-dict names map onto the original code by prefix only (see
:mod:`vsvio.model.import_original`): ``Feature_net.conv*`` → ``visual_encoder.conv*``,
``Feature_net.inertial_encoder`` → ``inertial_encoder``, ``Pose_net`` → ``pose_net``,
``Policy_net`` → ``policy``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from vsvio.conventions import IMU_WINDOW, imu_samples
from vsvio.errors import ModelError
from vsvio.model.config import ModelConfig, preset_config
from vsvio.model.fusion import CatFusion, build_fusion
from vsvio.model.gyro_prior import gyro_euler
from vsvio.model.inertial import InertialEncoder
from vsvio.model.policy import Policy
from vsvio.model.pose_lstm import PoseLSTM
from vsvio.model.selection import Selection, parse_selection
from vsvio.model.visual import VisualEncoder

logger = logging.getLogger(__name__)

#: Length of the last visual gap's correction (a relative pose) under ``policy_correction``.
CORRECTION_DIM = 6


@dataclass
class VIOState:
    """What carries over between windows of one sequence.

    Attributes:
        h: ``(layers, B, hidden)`` LSTM hidden states.
        c: ``(layers, B, hidden)`` LSTM cell states.
        step: frame gaps already processed (selection schedules continue from it).
        correction: ``(B, 6)`` the last visual gap's pose with vision minus without, for a
            policy that reads it (``model.policy_correction``; ``None``: none yet, zeros).
    """

    h: torch.Tensor
    c: torch.Tensor
    step: int
    correction: torch.Tensor | None = None

    def detach(self) -> VIOState:
        """The same state cut from the autograd graph (truncated BPTT)."""
        correction = None if self.correction is None else self.correction.detach()
        return VIOState(self.h.detach(), self.c.detach(), self.step, correction)


@dataclass
class VIOOutput:
    """Result of :meth:`VIO.forward`.

    Attributes:
        poses: ``(B, T, 6)`` relative poses ``[rx, ry, rz (rad), tx, ty, tz (m)]``.
        decisions: ``(B, T)`` float {0, 1}, 1 = vision used (straight-through under
            ``learned`` in training).
        probs: ``(B, T)`` probability of using vision (1/0 for fixed schedules, the
            strategy's P for ``random:P``, 1 at the forced first step).
        state: state to pass to the next window of the same sequences.
    """

    poses: torch.Tensor
    decisions: torch.Tensor
    probs: torch.Tensor
    state: VIOState


class VIO(nn.Module):
    """The whole network. Build it with :func:`build_model`.

    Attributes:
        visual_encoder: the FlowNet-S encoder; hook it to count calls.
        inertial_encoder, fusion, pose_net, policy: the other parts.
        config: the :class:`ModelConfig` it was built from.
        preset: the preset name it started from (overrides are in ``config``), or
            ``"custom"``.
    """

    def __init__(self, config: ModelConfig, preset: str = "custom") -> None:
        super().__init__()
        self.config = config
        self.preset = preset
        self.visual_encoder = VisualEncoder(
            config.image_size, config.visual_width, config.v_dim, config.visual_dropout
        )
        self.inertial_encoder = InertialEncoder(
            config.imu_channels, config.i_dim, config.imu_dropout
        )
        self.fusion = build_fusion(config.fusion, config.v_dim, config.i_dim)
        self.pose_net = PoseLSTM(
            config.v_dim + config.i_dim, config.lstm_hidden, config.lstm_layers,
            config.lstm_dropout, config.regressor_hidden,
        )  # fmt: skip
        self.policy = Policy(
            config.i_dim, config.lstm_hidden, config.policy_hidden, norm=config.policy_norm,
            standardize=config.policy_standardize, detach_inertial=config.policy_detach_inertial,
            extra_dim=CORRECTION_DIM if config.policy_correction else 0,
        )  # fmt: skip

    # -------------------------------------------------- the step's parts (Figure 2)

    @staticmethod
    def imu_windows(imu: torch.Tensor) -> torch.Tensor:
        """``(B, 10T+1, 6)`` → ``(B, T, 11, 6)``; gap ``t`` owns ``imu[10t : 10t+11]``."""
        return imu.unfold(1, IMU_WINDOW, IMU_WINDOW - 1).transpose(2, 3)

    def inertial_feature(self, windows: torch.Tensor) -> torch.Tensor:
        """The inertial encoder: ``(B, T, 11, 6)`` IMU windows → ``(B, T, i_dim)``."""
        return self.inertial_encoder(windows)

    def policy_logits(
        self,
        inertial: torch.Tensor,
        h: torch.Tensor | None,
        correction: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The policy: ``(B, 2)`` logits (index 0 = use vision) from this gap's inertial
        feature ``(B, i_dim)`` and the LSTM hidden state ``(layers, B, hidden)`` after the
        previous gap (``None``: zeros, before the first), and under ``policy_correction``
        the last visual gap's correction ``(B, 6)`` (``None``: zeros; ignored otherwise)."""
        if h is None:
            h_prev = inertial.new_zeros(inertial.shape[0], self.config.lstm_hidden)
        else:
            h_prev = h[-1]  # last layer, as in the original
        return self.policy(inertial, h_prev, correction if self.tracks_correction else None)

    @property
    def tracks_correction(self) -> bool:
        """Whether the policy reads the last visual gap's correction, so that every visual
        gap also runs its blind branch (one LSTM step and the regressor, no encoder)."""
        return self.config.policy_correction

    @staticmethod
    def next_correction(
        decision: torch.Tensor,
        visual_pose: torch.Tensor,
        blind_pose: torch.Tensor,
        previous: torch.Tensor | None,
    ) -> torch.Tensor:
        """``(B, 6)``: this gap's pose with vision minus without where ``decision`` ``(B,)``
        is 1 (the correction vision made), ``previous`` (zeros at first) elsewhere."""
        delta = (visual_pose - blind_pose).detach().float()
        if previous is None:
            previous = torch.zeros_like(delta)
        return torch.where(decision.detach()[:, None] > 0.5, delta, previous)

    def _blind_correction(self, decision, visual_out, inertial, windows, hc, previous):
        """:meth:`next_correction` after one gap whose LSTM output with the decided visual
        feature is ``visual_out`` ``(B, 1, hidden)``: its blind branch is run from ``hc``."""
        with torch.no_grad():
            zeros = inertial.new_zeros(inertial.shape[0], 1, self.config.v_dim)
            blind_out, _ = self.recur(zeros, inertial, hc)
            visual_pose = self.regress(visual_out.detach(), windows)[:, 0]
            return self.next_correction(
                decision, visual_pose, self.regress(blind_out, windows)[:, 0], previous
            )

    def encode(self, first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
        """The visual encoder on frame pairs: ``(..., 3, h, w)`` normalised frames
        (:func:`vsvio.data.preprocess.normalize`) → ``(..., v_dim)``."""
        pairs = torch.cat([first, second], dim=-3)
        lead = pairs.shape[:-3]
        return self.visual_encoder(pairs.flatten(0, len(lead) - 1)).view(*lead, -1)

    def update(
        self,
        visual: torch.Tensor,
        inertial: torch.Tensor,
        windows: torch.Tensor,
        hc: tuple[torch.Tensor, torch.Tensor] | None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Fusion, the LSTM, the pose regressor and the rotation prior over ``T`` gaps.

        Args:
            visual: ``(B, T, v_dim)`` visual features (zeros where vision was skipped).
            inertial: ``(B, T, i_dim)``.
            windows: ``(B, T, 11, 6)`` the gaps' IMU windows (for the gyro prior).
            hc: LSTM state after the previous gap (``None`` before the first).

        Returns:
            ``(B, T, 6)`` relative poses and the new ``(h, c)``.
        """
        out, hc = self.recur(visual, inertial, hc)
        return self.regress(out, windows), hc

    def recur(
        self,
        visual: torch.Tensor,
        inertial: torch.Tensor,
        hc: tuple[torch.Tensor, torch.Tensor] | None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """The first half of :meth:`update`: fusion and the LSTM → outputs ``(B, T, hidden)``
        and the new ``(h, c)``. Under ``inertial_with_vision=false`` the inertial feature is
        zeroed on the gaps that see a frame pair."""
        if not self.config.inertial_with_vision:
            inertial = inertial * self.blind_gaps(visual).to(inertial.dtype)
        return self.pose_net.run(self.fusion(visual, inertial), hc)

    @staticmethod
    def blind_gaps(visual: torch.Tensor) -> torch.Tensor:
        """``(..., 1)`` True where ``visual`` ``(..., v_dim)`` is a skipped gap's feature.

        A skipped gap's feature is exactly zero (:meth:`encode_pairs`); an encoded one ends
        in a linear layer with a bias, so all its entries are never exactly zero at once."""
        return visual.detach().abs().amax(dim=-1, keepdim=True) == 0

    def regress(self, out: torch.Tensor, windows: torch.Tensor) -> torch.Tensor:
        """The second half of :meth:`update`: LSTM outputs ``(B, T, hidden)`` → poses
        ``(B, T, 6)``; under ``rotation_prior=gyro`` the gyro's rotation of each window
        ``(B, T, 11, 6)`` is added to the regressed angles, scaled by
        ``rotation_residual_scale``."""
        poses = self.pose_net.regress(out)
        if self.config.rotation_prior != "gyro":
            return poses
        prior = gyro_euler(windows).to(poses.dtype)
        raw, scale = poses[..., :3], self.config.rotation_residual_scale
        correction = raw * scale
        if self.config.rotation_residual_full_gradient:  # the value scaled, the gradient not
            correction = correction + (raw - raw.detach()) * (1.0 - scale)
        return torch.cat([correction + prior, poses[..., 3:]], dim=-1)

    # ------------------------------------------------- for engines that compile a copy

    @property
    def visual_columns(self) -> int:
        """How many leading columns of the LSTM's first-layer input only the visual feature
        reaches: ``v_dim`` under concatenation fusion (``[visual, inertial]``), so a skipped
        frame's zero feature never needs them; 0 for the attention fusions, which mix it."""
        return self.config.v_dim if isinstance(self.fusion, CatFusion) else 0

    # ----------------------------------------------------------------------- forward

    def decide(
        self,
        selection: Selection,
        step: int,
        fi: torch.Tensor,
        hc: tuple[torch.Tensor, torch.Tensor] | None,
        temperature: float,
        generator: torch.Generator | None,
        correction: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Decisions ``(B,)`` and probabilities ``(B,)`` for one step, before any vision.

        Args:
            fi: ``(B, i_dim)`` inertial feature of this gap.
            hc: LSTM state after the previous gap (``None`` before the first).
            correction: the last visual gap's correction (``policy_correction`` only).
        """
        logits = None
        if selection.uses_policy and step > 0:
            logits = self.policy_logits(fi, None if hc is None else hc[0], correction)
        return selection.decide(
            step, fi.shape[0], logits=logits, training=self.training, temperature=temperature,
            generator=generator, device=fi.device,
        )  # fmt: skip

    def encode_pairs(
        self, first: torch.Tensor, second: torch.Tensor, decisions: torch.Tensor
    ) -> torch.Tensor:
        """Visual features where ``decisions`` is 1, zeros elsewhere.

        Args:
            first, second: ``(..., 3, h, w)`` the two frames of each gap.
            decisions: ``(...)`` float {0, 1}.

        Returns:
            ``(..., v_dim)``; the encoder runs once, on the selected pairs only.
        """
        if bool(decisions.detach().all()):  # `full`: no gather/scatter copies needed
            return self.encode(first, second)
        index = decisions.detach().nonzero(as_tuple=True)
        out = first.new_zeros((*decisions.shape, self.config.v_dim))
        if index[0].numel():
            features = self.encode(first[index], second[index])
            out = out.index_put(index, features.to(out.dtype))
        return out

    def forward(
        self,
        images: torch.Tensor,
        imu: torch.Tensor,
        selection: str | Selection = "full",
        temperature: float = 1.0,
        state: VIOState | None = None,
        generator: torch.Generator | None = None,
    ) -> VIOOutput:
        """Relative poses for windows of ``T`` frame gaps.

        Args:
            images: ``(B, T+1, 3, h, w)`` float, normalised ``x/255 - 0.5``.
            imu: ``(B, 10T+1, 6)`` float, ``ax ay az`` (m/s²), ``wx wy wz`` (rad/s).
            selection: a selection string (see :mod:`vsvio.model.selection`) or object.
            temperature: Gumbel-Softmax temperature (``learned`` in training mode).
            state: the previous window's :attr:`VIOOutput.state` (``None``: a new sequence).
            generator: random source for sampling strategies.

        Returns:
            :class:`VIOOutput`.
        """
        sel = parse_selection(selection)
        batch, steps = self._check_inputs(images, imu)
        if not temperature > 0:
            raise ModelError(f"the Gumbel-Softmax temperature must be > 0, got {temperature}")
        if state is not None and state.h.shape[1] != batch:
            raise ModelError(f"state is for {state.h.shape[1]} sequences, the input has {batch}")
        start = 0 if state is None else state.step
        hc = None if state is None else (state.h, state.c)
        windows = self.imu_windows(imu)
        fi = self.inertial_feature(windows)
        first, second = images[:, :-1], images[:, 1:]

        if not sel.uses_policy:
            decisions, probs = sel.schedule(start, steps, batch, generator, images.device)
            poses, hc = self.update(self.encode_pairs(first, second, decisions), fi, windows, hc)
            return VIOOutput(poses, decisions, probs, VIOState(hc[0], hc[1], start + steps))

        # learned: the decision at t needs h_{t-1}, so the LSTM goes one gap at a time
        dense = self.training and torch.is_grad_enabled()
        if dense:  # the straight-through gradient needs every feature
            fv_all = self.encode(first, second)
        correction = None if state is None else state.correction
        outs, dec_list, prob_list = [], [], []
        for t in range(steps):
            d, p = self.decide(sel, start + t, fi[:, t], hc, temperature, generator, correction)
            if dense:
                fv = fv_all[:, t] * d[:, None]
            else:
                fv = self.encode_pairs(first[:, t], second[:, t], d)
            o, hc_next = self.recur(fv[:, None], fi[:, t : t + 1], hc)
            if self.tracks_correction:
                gap = slice(t, t + 1)
                correction = self._blind_correction(d, o, fi[:, gap], windows[:, gap], hc,
                                                    correction)  # fmt: skip
            hc = hc_next
            outs.append(o)
            dec_list.append(d)
            prob_list.append(p)
        poses = self.regress(torch.cat(outs, dim=1), windows)
        decisions, probs = torch.stack(dec_list, 1), torch.stack(prob_list, 1)
        state = VIOState(hc[0], hc[1], start + steps, correction)
        return VIOOutput(poses, decisions, probs, state)

    def step(
        self,
        first: torch.Tensor,
        second: torch.Tensor,
        imu_window: torch.Tensor,
        selection: Selection,
        state: VIOState | None = None,
        temperature: float = 1.0,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, VIOState]:
        """One frame gap of ``B`` sequences: decide first, then encode only where chosen.

        Args:
            first, second: ``(B, 3, h, w)`` normalised frames.
            imu_window: ``(B, 11, 6)``.

        Returns:
            ``pose (B, 6)``, ``decision (B,)``, ``prob (B,)`` and the new state.
        """
        start = 0 if state is None else state.step
        hc = None if state is None else (state.h, state.c)
        correction = None if state is None else state.correction
        windows = imu_window[:, None]
        fi = self.inertial_feature(windows)
        d, p = self.decide(selection, start, fi[:, 0], hc, temperature, generator, correction)
        fv = self.encode_pairs(first, second, d)
        out, hc_next = self.recur(fv[:, None], fi, hc)
        if self.tracks_correction and selection.uses_policy:  # only the policy reads it
            correction = self._blind_correction(d, out, fi, windows, hc, correction)
        poses = self.regress(out, windows)
        return poses[:, 0], d, p, VIOState(hc_next[0], hc_next[1], start + 1, correction)

    def _check_inputs(self, images: torch.Tensor, imu: torch.Tensor) -> tuple[int, int]:
        h, w = self.config.image_size
        if images.ndim != 5 or tuple(images.shape[2:]) != (3, h, w) or images.shape[1] < 2:
            raise ModelError(f"images must be (B, T+1, 3, {h}, {w}) with T >= 1, got "
                             f"{tuple(images.shape)}")  # fmt: skip
        batch, steps = images.shape[0], images.shape[1] - 1
        samples = imu_samples(steps + 1)
        if tuple(imu.shape) != (batch, samples, 6):
            raise ModelError(f"imu must be (B, 10T+1, 6) = ({batch}, {samples}, 6) for "
                             f"{steps + 1} frames, got {tuple(imu.shape)}")  # fmt: skip
        return batch, steps

    # ------------------------------------------------------------------- accounting

    def parameter_counts(self) -> dict[str, int]:
        """Parameter count per part (the parts of :data:`vsvio.model.flops.PARTS`), and
        ``"total"``."""
        modules = {
            "inertial_encoder": self.inertial_encoder,
            "policy": self.policy,
            "visual_encoder": self.visual_encoder,
            "fusion": self.fusion,
            "pose_lstm": self.pose_net.rnn,
            "regressor": self.pose_net.regressor,
        }
        parts = {name: sum(p.numel() for p in m.parameters()) for name, m in modules.items()}
        parts["total"] = sum(p.numel() for p in self.parameters())
        return parts


def build_model(
    config: str | ModelConfig = "tiny", device: torch.device | str = "cpu", **overrides: Any
) -> VIO:
    """Build a :class:`VIO` from a preset name or a config, with keyword overrides.

    Example: ``build_model("tiny", fusion="soft", v_dim=128)``.

    Raises:
        ModelError: unknown preset or override, or an invalid size.
    """
    if isinstance(config, str):
        preset, base = config, preset_config(config)
    else:
        from vsvio.model.config import MODEL_PRESETS

        base = config
        preset = next((name for name, cfg in MODEL_PRESETS.items() if cfg == config), "custom")
    cfg = base.replace(**overrides) if overrides else base
    logger.debug("building VIO from %s: %s", preset, cfg)
    with torch.device(device):
        return VIO(cfg, preset=preset)
