"""The policy taught by each gap's measured gain of vision (``train.loss.policy_target=gain``).

The paper trains the policy through the straight-through Gumbel estimate of one sampled
branch per gap. Here, with the paper's trained policy flat along a drive (docs/policy.md P1-P3),
training measures what vision is worth instead: at every gap it runs the step both ways from
the state the policy's own decisions reached, and labels the gap "vision" where vision lowers
that gap's pose error more than on all but ``target_usage`` of the batch's gaps. The policy
learns that label with a binary cross-entropy, as a student of the greedy oracle that
``vsvio evaluate``'s privileged ``oracle:U`` runs (the states come from the student, the
labels from the teacher, as in DAgger). The pose network trains on the branch that was taken,
as in the paper.

This costs the LSTM, the regressor and the visual encoder on every gap, as the paper's own
training does. With ``train.loss.branches=both`` the pose network also learns from each gap's
untaken branch, and a fixed schedule (``regular:N``, ``random:P``) may take the policy's place
as the decider, so that a baseline is trained on both branches alike (docs/policy.md P8).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from vsvio.model.selection import Learned, Selection, fire
from vsvio.model.vio import VIOOutput, VIOState


@dataclass
class TaughtOutput:
    """One window under the teacher.

    Attributes:
        out: the window as the policy's decisions ran it (poses, decisions, probabilities,
            state), for the pose loss.
        labels: ``(B, T)`` float {0, 1}, the teacher's decision of each gap.
        gains: ``(B, T)`` how much vision lowered each gap's error (could be < 0).
        taught: ``(B, T)`` bool, the gaps the policy decided (not a sequence's forced first).
        untaken: ``(B, T, 6)`` each gap's pose from the branch the decision did not take
            (from the same state; its state is dropped), for ``train.loss.branches=both``.
        charge: the fire rule's charge after the window (``None`` under Bernoulli decisions).
    """

    out: VIOOutput
    labels: torch.Tensor
    gains: torch.Tensor
    taught: torch.Tensor
    untaken: torch.Tensor
    charge: torch.Tensor | None = None


def gap_error(pred: torch.Tensor, target: torch.Tensor, angle_weight: float) -> torch.Tensor:
    """``(..., 6)`` → ``(...)``: the loss's pose error of each gap on its own."""
    diff = (pred.float() - target.float()) ** 2
    return diff[..., 3:].mean(-1) + angle_weight * diff[..., :3].mean(-1)


def teacher_labels(gains: torch.Tensor, taught: torch.Tensor, usage: float) -> torch.Tensor:
    """Vision on the ``usage`` share of taught gaps where it gains most; 0 elsewhere.

    Args:
        gains: ``(B, T)``; taught: ``(B, T)`` bool; usage: share in (0, 1).
    """
    values = gains[taught]
    if values.numel() == 0:
        return torch.zeros_like(gains)
    threshold = torch.quantile(values.float(), 1.0 - usage)
    return ((gains > threshold) & taught).to(gains.dtype)


def taught_forward(
    model,
    images: torch.Tensor,
    imu: torch.Tensor,
    target: torch.Tensor,
    state: VIOState | None,
    angle_weight: float,
    usage: float,
    horizon: int = 1,
    generator: torch.Generator | None = None,
    charge: torch.Tensor | None = None,
    schedule: Selection | None = None,
) -> TaughtOutput:
    """Run a training window with both branches of every gap (see the module's docstring).

    Args:
        model: a :class:`~vsvio.model.vio.VIO` in training mode (not a DDP wrapper).
        images: ``(B, T+1, 3, h, w)`` normalised frames; imu: ``(B, 10T+1, 6)``.
        target: ``(B, T, 6)`` ground-truth relative poses.
        state: the state the window starts from (``None``: a fresh sequence, whose first gap
            is forced to use vision and is not taught).
        angle_weight: the loss's angle weight, so that the gain is measured as the loss is.
        usage: the share of taught gaps the teacher gives vision.
        horizon: gaps over which a gap's gain is measured: the gap itself and, with both
            branches continued without vision, the ``horizon - 1`` after it (fewer at the
            window's end; the gain is the mean over those measured). Vision also corrects
            the state that the following blind gaps start from, which one gap misses.
        generator: random source of the policy's Bernoulli decisions.
        charge: ``(B,)`` decide by :func:`fire` from this charge instead of sampling
            (``None``: Bernoulli samples of p, the paper's inference).
        schedule: decide by this fixed selection (``regular:N``, ``random:P``) instead of the
            policy, for a baseline trained on both branches; its gains (and labels) are then
            not measured: zeros.
    """
    _, steps = model._check_inputs(images, imu)
    start = 0 if state is None else state.step
    hc = None if state is None else (state.h, state.c)
    # the last visual gap's correction, for a policy that reads it: both branches are here
    correction = None if state is None else state.correction
    windows = model.imu_windows(imu)
    fi = model.inertial_feature(windows)
    fv_all = model.encode(images[:, :-1], images[:, 1:])
    blind = torch.zeros_like(fv_all[:, :1])
    selection = Learned()
    poses, untaken, decisions, probs, gains, taught = [], [], [], [], [], []
    for t in range(steps):
        forced = start + t == 0
        if schedule is not None:  # a fixed schedule decides (and forces the first gap)
            d, p = model.decide(schedule, start + t, fi[:, t], hc, 1.0, generator)
        else:
            # the policy's probability (with its gradient); the decision is its own sample,
            # so that the states the teacher labels are those the policy reaches streaming
            _, p = model.decide(selection, start + t, fi[:, t], hc, 1.0, generator, correction)
            if forced:
                d = torch.ones_like(p)
            elif charge is not None:
                d, charge = fire(charge, p.detach())
            else:
                d = torch.bernoulli(p.detach(), generator=generator)
        branches = []
        for fv in (fv_all[:, t : t + 1], blind):
            pose, branch_hc = model.update(fv, fi[:, t : t + 1], windows[:, t : t + 1], hc)
            branches.append((pose[:, 0], branch_hc))
        (pose_v, hc_v), (pose_b, hc_b) = branches
        if model.tracks_correction:
            correction = model.next_correction(d, pose_v, pose_b, correction)
        if schedule is None:  # a fixed schedule learns nothing from the gains
            with torch.no_grad():
                gains.append(_gain(model, fi, windows, target, t, horizon, angle_weight,
                                   (pose_v, hc_v), (pose_b, hc_b)))  # fmt: skip
        else:
            gains.append(torch.zeros_like(d))
        use = d[:, None]
        poses.append(use * pose_v + (1 - use) * pose_b)
        untaken.append((1 - use) * pose_v + use * pose_b)
        hc = tuple(use[None] * v + (1 - use[None]) * b for v, b in zip(hc_v, hc_b, strict=True))
        decisions.append(d)
        probs.append(p)
        taught.append(torch.full_like(d, not forced, dtype=torch.bool))
    gain = torch.stack(gains, 1)
    taught_mask = torch.stack(taught, 1)
    out = VIOOutput(torch.stack(poses, 1), torch.stack(decisions, 1), torch.stack(probs, 1),
                    VIOState(hc[0], hc[1], start + steps, correction))  # fmt: skip
    labels = teacher_labels(gain, taught_mask, usage)
    return TaughtOutput(out, labels, gain, taught_mask, torch.stack(untaken, 1), charge)


def _gain(model, fi, windows, target, t, horizon, angle_weight, vision, blind) -> torch.Tensor:
    """``(B,)`` the mean error of the blind branch minus that of the vision branch, over gap
    ``t`` and the blind gaps after it up to the horizon."""
    (pose_v, hc_v), (pose_b, hc_b) = vision, blind
    gain = gap_error(pose_b, target[:, t], angle_weight) - gap_error(
        pose_v, target[:, t], angle_weight
    )
    later = range(t + 1, min(t + horizon, target.shape[1]))
    zeros = fi.new_zeros(fi.shape[0], 1, model.config.v_dim)
    for j in later:
        errors = []
        for hc in (hc_b, hc_v):
            pose, hc_next = model.update(zeros, fi[:, j : j + 1], windows[:, j : j + 1], hc)
            errors.append((gap_error(pose[:, 0], target[:, j], angle_weight), hc_next))
        (e_b, hc_b), (e_v, hc_v) = errors
        gain = gain + e_b - e_v
    return gain / (1 + len(later))


def policy_loss(taught: TaughtOutput) -> torch.Tensor:
    """Binary cross-entropy of the policy's probability against the teacher's label."""
    mask = taught.taught
    if not bool(mask.any()):
        return taught.out.probs.sum() * 0.0
    p = taught.out.probs[mask].float().clamp(1e-6, 1 - 1e-6)
    return F.binary_cross_entropy(p, taught.labels[mask].float())
