"""Visual-modality selection strategies, parsed from strings such as ``regular:5``.

=================  ======================================================================
string             decision for step ``s`` (``s`` counts frame gaps from the sequence start)
=================  ======================================================================
``learned``        the policy: Gumbel-Softmax straight-through in training mode, a
                   Bernoulli sample of its probability ``p`` otherwise
``learned:THRESH`` the policy, deterministic: vision iff ``p >= THRESH``
``learned:fire``   the policy through integrate-and-fire: a charge (random start) grows by
                   ``p`` each gap, and vision fires when it reaches 1, which takes 1 off
``learned:fire:G`` the same with the charge growing by ``min(G·p, 1)``: a usage dial,
                   about G times the usage at G·p ≤ 1, turned at inference
``full``           always vision
``imu-only``       vision only at the first step
``random:P``       vision with probability ``P``
``regular:N``      vision at steps 0, N, 2N, …
``regular:N:K``    vision at step 0 and at steps K, K+N, K+2N, … (phase K in [0, N))
``regular:N:any``  the same at a phase drawn per sequence from the seed: over seeds, the
                   mean of the N phases (``vsvio evaluate``'s matched regular baseline)
``oracle:U``       privileged, ``vsvio evaluate`` only: vision where it lowers the gap's
                   error against the ground truth the most, at usage U
                   (:mod:`vsvio.evaluate.oracle`); it cannot decide here
=================  ======================================================================

Every strategy uses vision at step 0 (the LSTM has no memory yet). Decisions are float
``{0, 1}`` tensors, ``1`` = the visual encoder runs. Random strategies draw from an explicit
``torch.Generator`` so evaluation over seeds is reproducible. They draw ``(B,)`` values per
step after step 0, in step order, so a batched forward and a streaming run with the same seed
take the same decisions.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import torch

from vsvio.errors import ModelError
from vsvio.model.policy import VISION, gumbel_softmax_st, vision_probability


@dataclass(frozen=True)
class Selection(ABC):
    """Base class: a rule mapping a step (and the policy's logits) to decisions."""

    uses_policy: ClassVar[bool] = False
    #: Whether it reads the ground truth (evaluation only; no model step can run it).
    privileged: ClassVar[bool] = False

    @property
    @abstractmethod
    def spec(self) -> str:
        """The string this strategy parses from."""

    @property
    def deterministic(self) -> bool:
        """Whether every seed gives the same decisions (only sampling strategies do not)."""
        return True

    def decide(
        self,
        step: int,
        batch: int,
        *,
        logits: torch.Tensor | None = None,
        training: bool = False,
        temperature: float = 1.0,
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Decisions for one step of ``batch`` sequences.

        Args:
            step: index of the frame gap since the start of the sequence.
            batch: number of sequences ``B``.
            logits: ``(B, 2)`` policy logits (learned strategies, ``step > 0`` only).
            training: whether the model is in training mode.
            temperature: Gumbel-Softmax temperature (learned, training mode).
            generator: random source for sampling strategies.
            device: where to put the outputs.

        Returns:
            ``decisions (B,)`` float in {0, 1} (differentiable under Gumbel) and
            ``probs (B,)`` the probability of using vision.
        """
        if step == 0:
            ones = torch.ones(batch, device=device)
            return ones, ones.clone()
        return self._decide(step, batch, logits, training, temperature, generator, device)

    @abstractmethod
    def _decide(self, step, batch, logits, training, temperature, generator, device):
        """:meth:`decide` for ``step > 0``."""

    def schedule(
        self,
        start: int,
        steps: int,
        batch: int,
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Decisions and probabilities ``(B, steps)`` for steps ``start … start+steps-1``.

        Only for strategies that do not use the policy (they can decide ahead).
        """
        if self.uses_policy:
            raise ModelError(f"selection {self.spec!r} depends on the LSTM state; no schedule")
        pairs = [self.decide(start + t, batch, generator=generator, device=device) for t in
                 range(steps)]  # fmt: skip
        if not pairs:
            empty = torch.zeros(batch, 0, device=device)
            return empty, empty.clone()
        return torch.stack([d for d, _ in pairs], 1), torch.stack([p for _, p in pairs], 1)


@dataclass(frozen=True)
class Full(Selection):
    """Vision on every step."""

    @property
    def spec(self) -> str:
        return "full"

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        ones = torch.ones(batch, device=device)
        return ones, ones.clone()


@dataclass(frozen=True)
class ImuOnly(Selection):
    """Vision only at step 0."""

    @property
    def spec(self) -> str:
        return "imu-only"

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        zeros = torch.zeros(batch, device=device)
        return zeros, zeros.clone()


@dataclass(frozen=True)
class Regular(Selection):
    """Vision at steps ``phase``, ``phase + N``, … (and at step 0, as every strategy).

    One phase is one draw of where the visual gaps fall on a drive; a baseline averaged over
    the N phases does not hang on whether that one draw lands on the drive's hard gaps.
    """

    every: int
    phase: int = 0

    @property
    def spec(self) -> str:
        return f"regular:{self.every}" + (f":{self.phase}" if self.phase else "")

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        value = 1.0 if (step - self.phase) % self.every == 0 else 0.0
        full = torch.full((batch,), value, device=device)
        return full, full.clone()


@dataclass(frozen=True, eq=False)
class CarriedState(Selection):
    """A sampling strategy that carries a draw from one gap of a sequence to the next.

    One object serves one run at a time (as a parsed selection does): step 0 of a new
    sequence clears the state, and the first decision after it draws again from the run's
    generator, so a batched forward and a streaming run with the same seed agree. Two
    objects are equal when they parse from the same string.
    """

    _state: list = field(default_factory=lambda: [None], repr=False, compare=False, kw_only=True)

    @property
    def deterministic(self) -> bool:
        return False

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other.spec == self.spec

    def __hash__(self) -> int:
        return hash((type(self), self.spec))

    def decide(self, step, batch, **kwargs):
        if step == 0:
            self._state[0] = None
        return super().decide(step, batch, **kwargs)


@dataclass(frozen=True, eq=False)
class RegularAnyPhase(CarriedState):
    """:class:`Regular` at a phase drawn uniformly from ``[0, N)`` for each sequence.

    A matched baseline at one phase is scored on one draw of where its visual gaps fall,
    and on KITTI-sim's drives the phases of ``regular:5`` differ by up to a point of t_rel
    on one set of weights (docs/generalization.md E44). Over evaluation seeds this one is
    the mean over phases, sampled as :class:`Random` and the learned policy are. The state
    it carries is each sequence's phase.
    """

    every: int

    @property
    def spec(self) -> str:
        return f"regular:{self.every}:any"

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        phase = self._state[0]
        if phase is None or phase.shape != (batch,):
            where = generator.device if generator is not None else "cpu"
            phase = torch.randint(self.every, (batch,), generator=generator, device=where)
            self._state[0] = phase = phase.to(device)
        full = ((step - phase) % self.every == 0).float()
        return full, full.clone()


@dataclass(frozen=True)
class Random(Selection):
    """Vision with probability P, independently per sequence and step."""

    p: float

    @property
    def spec(self) -> str:
        return f"random:{self.p:g}"

    @property
    def deterministic(self) -> bool:
        return False

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        draw = torch.rand(batch, generator=generator, device=device)
        return (draw < self.p).float(), torch.full((batch,), self.p, device=device)


@dataclass(frozen=True)
class Learned(Selection):
    """The policy network; ``threshold`` makes it deterministic (``p >= threshold``)."""

    threshold: float | None = None
    uses_policy: ClassVar[bool] = True

    @property
    def spec(self) -> str:
        return "learned" if self.threshold is None else f"learned:{self.threshold:g}"

    @property
    def deterministic(self) -> bool:
        return self.threshold is not None

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        if logits is None:
            raise ModelError(f"selection {self.spec!r} needs the policy's logits after step 0")
        probs = vision_probability(logits)
        if self.threshold is not None:
            return (probs >= self.threshold).to(probs.dtype), probs
        if training:
            return gumbel_softmax_st(logits, temperature, generator)[:, VISION], probs
        return torch.bernoulli(probs, generator=generator), probs


def fire(charge: torch.Tensor, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Integrate-and-fire on the policy's probability: ``(decisions, new charge)``, ``(B,)``.

    The charge grows by p at every gap; vision fires when it reaches 1, which takes 1 off.
    Over a drive the usage is the mean of p, as with Bernoulli sampling, but the spacing is
    regular where p is steady (``regular:5`` at a flat p of 0.2) and tightens where p rises.
    A pose network trained on such gaps can count on them, as one trained on ``regular:N``
    does, which independent samples do not allow (docs/policy.md P4, P5).
    """
    charge = charge + p
    d = (charge >= 1.0).to(p.dtype)
    return d, charge - d


@dataclass(frozen=True, eq=False)
class LearnedFire(CarriedState):
    """The policy's p through :func:`fire`; the charge starts at a random phase.

    ``gain`` scales p before it is integrated (at most 1 a gap), so a taught policy can be
    run at another usage than it was trained for, with the same timing, and compared with
    a baseline at that baseline's usage. The probabilities it returns are the policy's own.
    The state it carries is each sequence's charge.
    """

    gain: float = 1.0
    uses_policy: ClassVar[bool] = True

    @property
    def spec(self) -> str:
        return "learned:fire" if self.gain == 1.0 else f"learned:fire:{self.gain:g}"

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        if logits is None:
            raise ModelError(f"selection {self.spec!r} needs the policy's logits after step 0")
        probs = vision_probability(logits)
        charge = self._state[0]
        if charge is None or charge.shape != probs.shape:
            charge = torch.rand(probs.shape, generator=generator).to(probs.device)
        rate = (self.gain * probs.detach().float()).clamp(max=1.0)
        decisions, self._state[0] = fire(charge, rate)
        return decisions.to(probs.dtype), probs


@dataclass(frozen=True)
class Oracle(Selection):
    """Greedy and privileged: at each gap, vision where it lowers that gap's error against
    the ground truth by more than a threshold fitted to usage ``usage`` (a share in (0, 1]).

    It needs the ground truth and both branches of every step, so only
    :func:`vsvio.evaluate.oracle.run_oracle` runs it; a model step refuses it.
    """

    usage: float
    privileged: ClassVar[bool] = True

    @property
    def spec(self) -> str:
        return f"oracle:{self.usage:g}"

    def _decide(self, step, batch, logits, training, temperature, generator, device):
        raise ModelError(privileged_refusal(self.spec))


def privileged_refusal(spec: str) -> str:
    """Why a privileged selection cannot run outside ``vsvio evaluate``."""
    return (f"selection {spec!r} needs the ground truth and is evaluation-only: use it in "
            f"vsvio evaluate --method NAME=CHECKPOINT:{spec}")  # fmt: skip


def _number(text: str, kind: type, spec: str) -> float | int:
    try:
        return kind(text)
    except ValueError:
        raise ModelError(f"selection {spec!r}: {text!r} is not a valid {kind.__name__}") from None


def _learned(arg: str | None, spec: str) -> Selection:
    if arg is None:
        return Learned()
    if arg == "fire":
        return LearnedFire()
    if arg.startswith("fire:"):
        gain = _number(arg.removeprefix("fire:"), float, spec)
        if not 0.0 < gain < float("inf"):
            raise ModelError(f"selection {spec!r}: GAIN must be a positive number")
        return LearnedFire(float(gain))
    threshold = _number(arg, float, spec)
    if not 0.0 <= threshold <= 1.0:
        raise ModelError(f"selection {spec!r}: THRESH must be in [0, 1]")
    return Learned(float(threshold))


def _random(arg: str | None, spec: str) -> Selection:
    if arg is None:
        raise ModelError(f"selection {spec!r}: write random:P with P in [0, 1]")
    p = _number(arg, float, spec)
    if not 0.0 <= p <= 1.0:
        raise ModelError(f"selection {spec!r}: P must be in [0, 1]")
    return Random(float(p))


def _regular(arg: str | None, spec: str) -> Selection:
    if arg is None:
        raise ModelError(f"selection {spec!r}: write regular:N with N >= 1")
    every, _, phase = arg.partition(":")
    n = _number(every, int, spec)
    if n < 1:
        raise ModelError(f"selection {spec!r}: N must be >= 1")
    if phase == "any":  # every gap of regular:1 looks: one phase, nothing to draw
        return RegularAnyPhase(int(n)) if n > 1 else Regular(1)
    k = _number(phase, int, spec) if phase else 0
    if not 0 <= k < n:
        raise ModelError(f"selection {spec!r}: the phase K must be in [0, N), or any")
    return Regular(int(n), int(k))


def _oracle(arg: str | None, spec: str) -> Selection:
    if arg is None:
        raise ModelError(f"selection {spec!r}: write oracle:U with U in (0, 1]")
    usage = _number(arg, float, spec)
    if not 0.0 < usage <= 1.0:
        raise ModelError(f"selection {spec!r}: U must be in (0, 1]")
    return Oracle(float(usage))


def _no_arg(factory: Callable[[], Selection]) -> Callable[[str | None, str], Selection]:
    def parse(arg: str | None, spec: str) -> Selection:
        if arg is not None:
            raise ModelError(f"selection {spec!r} takes no ':' argument")
        return factory()

    return parse


#: Registry: the name before ``:`` → (parser, usage shown in errors and ``--help``).
SELECTIONS: dict[str, tuple[Callable[[str | None, str], Selection], str]] = {
    "learned": (_learned, "learned | learned:fire[:GAIN] | learned:THRESH"),
    "full": (_no_arg(Full), "full"),
    "imu-only": (_no_arg(ImuOnly), "imu-only"),
    "random": (_random, "random:P"),
    "regular": (_regular, "regular:N[:K|:any]"),
    "oracle": (_oracle, "oracle:U (vsvio evaluate only)"),
}

SELECTION_CHOICES = ", ".join(usage for _, usage in SELECTIONS.values())


def parse_selection(spec: str | Selection) -> Selection:
    """``"regular:5"`` → :class:`Regular` (a :class:`Selection` passes through).

    Raises:
        ModelError: unknown name or bad argument, with the list of choices.
    """
    if isinstance(spec, Selection):
        return spec
    if not isinstance(spec, str):
        raise ModelError(f"selection must be a string, got {type(spec).__name__}")
    name, sep, arg = spec.strip().partition(":")
    if name not in SELECTIONS:
        import difflib

        near = difflib.get_close_matches(name, list(SELECTIONS), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0] + sep + arg!r}?" if near else ""
        raise ModelError(f"unknown selection {spec!r}{hint} (choose one of {SELECTION_CHOICES})")
    parser, _ = SELECTIONS[name]
    return parser(arg if sep else None, spec)


#: The least vision share a matched baseline gets. Every strategy uses vision on the first
#: gap, so a measured usage is never 0; the floor keeps ``regular:N`` finite for a method
#: that almost never looks.
MIN_MATCHED_SHARE = 0.01


def matched_selections(usage: float) -> dict[str, str]:
    """The fixed schedules that use vision as often as a measured usage (the paper's Table 3).

    Args:
        usage: visual usage in % (share of frame gaps whose encoder ran).

    Returns:
        ``{"random": "random:P", "regular": "regular:N", "oracle": "oracle:P"}`` with
        ``P = usage/100`` clamped to ``[MIN_MATCHED_SHARE, 1]`` and ``N = round(1/P)``.
    """
    share = min(1.0, max(MIN_MATCHED_SHARE, float(usage) / 100.0))
    return {
        "random": f"random:{share:.4f}",
        "regular": f"regular:{max(1, round(1.0 / share))}",
        "oracle": f"oracle:{share:.4f}",
    }


def own_selection(meta: dict | None) -> str:
    """The selection a checkpoint's ``meta`` records (how its model was trained to decide:
    ``learned:fire`` for the taught policy, ``full`` for a full-modality baseline), else
    ``learned``; ``vsvio run`` and ``evaluate`` use it when no selection is given."""
    recorded = (meta or {}).get("selection")
    try:
        return parse_selection(recorded).spec if isinstance(recorded, str) else "learned"
    except ModelError:
        return "learned"
