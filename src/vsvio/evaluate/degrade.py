"""Sensor faults for robustness evaluation: a camera that blacks out or blurs, an IMU that
drops samples or drifts.

A fault is written ``MODE[:LEVEL][@FRAMES]`` (``blur:9@200-260``), as ``vsvio evaluate
--degrade`` takes it. The modes and what LEVEL means:

============  ==========================================================  =========
mode          effect on the frames (or IMU samples) it covers            LEVEL
============  ==========================================================  =========
blackout      the frame is black, with probability P                      P = 1
occlusion     random rectangles (grey) cover a share F of the frame       F = 0.3
blur          horizontal motion blur over L pixels of the image as given  L = 9
noise         Gaussian noise of S digital numbers (8-bit)                 S = 20
brightness    the frame is scaled by F (and clipped)                      F = 0.3
freeze        the camera repeats its previous frame, with probability P   P = 1
imu-noise     white noise of S m/s² (accelerometer) and S deg/s (gyro)    S = 0.5
imu-bias      a constant offset of B m/s² and B deg/s on every axis      B = 0.3
imu-drop      each sample is lost with probability P and the last one     P = 0.5
              received is repeated (what a driver delivers)
imu-shift     the IMU lags the camera by K samples (K < 0: leads)         K = 5
============  ==========================================================  =========

``@FRAMES`` limits a fault to frame ranges, ``@200-260`` or ``@10-20,50``, inclusive; an
IMU fault then covers the samples of the gaps that end at those frames (frame ``k`` closes
gap ``k-1 → k``, samples ``10(k-1)+1 … 10k``). Without it a fault covers every frame.

Everything here is pure numpy/scipy: images are ``(H, W, 3)`` uint8, IMU streams
``(M, 6)`` float64 ``ax ay az wx wy wz``. Randomness comes from a generator seeded by
``(seed, fault, sequence, frame)``, so every method of an evaluation meets the same
degraded data for the same seed, and a frame's fault does not depend on the frames before
it. :class:`DegradedSequence` applies faults to a
:class:`~vsvio.data.sequence.Sequence` as it streams.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from vsvio.conventions import IMU_PER_FRAME, IMU_WINDOW
from vsvio.data.sequence import Frame
from vsvio.errors import EvaluationError


@dataclass(frozen=True)
class Mode:
    """One fault mode: what it degrades, its default LEVEL and the LEVELs it accepts."""

    kind: str  # "image" or "imu"
    default: float
    low: float
    high: float
    integer: bool = False
    low_open: bool = True  # LEVEL must be > low (else ≥ low)


MODES: dict[str, Mode] = {
    "blackout": Mode("image", 1.0, 0.0, 1.0),
    "occlusion": Mode("image", 0.3, 0.0, 1.0),
    "blur": Mode("image", 9, 2, 1000, integer=True, low_open=False),
    "noise": Mode("image", 20.0, 0.0, 255.0),
    "brightness": Mode("image", 0.3, 0.0, 10.0, low_open=False),
    "freeze": Mode("image", 1.0, 0.0, 1.0),
    "imu-noise": Mode("imu", 0.5, 0.0, 100.0),
    "imu-bias": Mode("imu", 0.3, -100.0, 100.0),
    "imu-drop": Mode("imu", 0.5, 0.0, 1.0),
    "imu-shift": Mode("imu", 5, -1000, 1000, integer=True, low_open=False),
}

DEG = np.pi / 180.0
_SPEC = re.compile(r"^(?P<mode>[a-z-]+)(?::(?P<level>[^@]+))?(?:@(?P<frames>.+))?$")


@dataclass(frozen=True)
class Fault:
    """A parsed ``MODE[:LEVEL][@FRAMES]``.

    Attributes:
        mode: a key of :data:`MODES`.
        level: the LEVEL (the mode's default when not given).
        frames: inclusive frame ranges ``((a, b), …)``, or ``None`` for every frame.
    """

    mode: str
    level: float
    frames: tuple[tuple[int, int], ...] | None = None

    @property
    def kind(self) -> str:
        return MODES[self.mode].kind

    @property
    def spec(self) -> str:
        """The canonical text, e.g. ``blur:9@200-260`` (the name of its report row)."""
        level = f"{int(self.level)}" if MODES[self.mode].integer else f"{self.level:g}"
        where = ""
        if self.frames is not None:
            where = "@" + ",".join(f"{a}" if a == b else f"{a}-{b}" for a, b in self.frames)
        return f"{self.mode}:{level}{where}"

    def covers(self, frame: int) -> bool:
        """Whether the fault acts on frame ``frame``."""
        return self.frames is None or any(a <= frame <= b for a, b in self.frames)

    def check_length(self, frames: int, sequence: str) -> None:
        """Refuse frame ranges that reach beyond a sequence of ``frames`` frames."""
        if self.frames is not None and max(b for _, b in self.frames) >= frames:
            raise EvaluationError(
                f"--degrade {self.spec}: frames beyond the {frames} frames (0…{frames - 1}) "
                f"of sequence {sequence}"
            )


def parse_fault(text: str) -> Fault:
    """``"blur:9@200-260"`` → :class:`Fault`.

    Raises:
        EvaluationError: naming the text, for an unknown mode (with the near one), a LEVEL
            out of range or not a number, or malformed frame ranges.
    """
    match = _SPEC.match(str(text).strip().lower())
    mode = match.group("mode") if match else str(text).split(":")[0].split("@")[0]
    if match is None or mode not in MODES:
        import difflib

        near = difflib.get_close_matches(mode, list(MODES), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise EvaluationError(
            f"--degrade {text!r}: unknown fault mode {mode!r}{hint} (modes: "
            f"{', '.join(MODES)}; write MODE[:LEVEL][@FRAMES])"
        )
    spec = MODES[mode]
    level = spec.default if match.group("level") is None else _level(text, match["level"], spec)
    frames = None if match.group("frames") is None else _ranges(text, match.group("frames"))
    return Fault(mode, float(level), frames)


def parse_faults(texts: Sequence[str]) -> list[Fault]:
    """Parse several faults; the same fault twice is an error."""
    faults = [parse_fault(t) for t in texts]
    specs = [f.spec for f in faults]
    for spec in specs:
        if specs.count(spec) > 1:
            raise EvaluationError(f"--degrade {spec} is given twice")
    return faults


def _level(text: str, value: str, mode: Mode) -> float:
    try:
        level = float(value)
    except ValueError:
        raise EvaluationError(f"--degrade {text!r}: LEVEL {value!r} is not a number") from None
    if mode.integer and level != int(level):
        raise EvaluationError(f"--degrade {text!r}: LEVEL must be a whole number")
    above = level > mode.low if mode.low_open else level >= mode.low
    if not (np.isfinite(level) and above and level <= mode.high):
        low = f"> {mode.low:g}" if mode.low_open else f"≥ {mode.low:g}"
        raise EvaluationError(
            f"--degrade {text!r}: LEVEL must be {low} and ≤ {mode.high:g}, got {value}"
        )
    if mode.kind == "imu" and level == 0:
        raise EvaluationError(f"--degrade {text!r}: LEVEL 0 changes nothing")
    return level


def _ranges(text: str, value: str) -> tuple[tuple[int, int], ...]:
    ranges = []
    for part in value.split(","):
        bounds = part.strip().split("-")
        try:
            a, b = (int(bounds[0]), int(bounds[-1])) if len(bounds) <= 2 else (None, None)
        except ValueError:
            a = b = None
        if a is None or b is None or a < 0 or b < a:
            raise EvaluationError(
                f"--degrade {text!r}: frames {part!r} must be FIRST-LAST with 0 ≤ FIRST ≤ LAST, "
                "e.g. @200-260 or @10-20,50"
            )
        ranges.append((a, b))
    return tuple(sorted(ranges))


# --- images -------------------------------------------------------------------------------


def blackout(image: np.ndarray) -> np.ndarray:
    """A black frame of ``image``'s shape."""
    return np.zeros_like(image)


def occlude(image: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Cover about ``fraction`` of the frame with three grey rectangles at random places.

    Rectangles may overlap, so the covered share is at most ``fraction``.
    """
    out = image.copy()
    height, width = image.shape[:2]
    for _ in range(3):
        area = fraction * height * width / 3
        aspect = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
        h = int(min(height, max(1, round(np.sqrt(area / aspect)))))
        w = int(min(width, max(1, round(area / h))))
        top, left = int(rng.integers(0, height - h + 1)), int(rng.integers(0, width - w + 1))
        out[top : top + h, left : left + w] = 128
    return out


def motion_blur(image: np.ndarray, length: int) -> np.ndarray:
    """Horizontal motion blur: every pixel averages ``length`` neighbours along its row."""
    from scipy.ndimage import uniform_filter1d

    blurred = uniform_filter1d(image.astype(np.float32), size=int(length), axis=1, mode="nearest")
    return np.clip(np.rint(blurred), 0, 255).astype(np.uint8)


def gaussian_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Add Gaussian noise of ``sigma`` digital numbers to every pixel and channel."""
    noisy = image.astype(np.float32) + rng.normal(0.0, sigma, image.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def scale_brightness(image: np.ndarray, factor: float) -> np.ndarray:
    """Multiply the frame by ``factor`` (an exposure change), clipped to 0…255."""
    return np.clip(np.rint(image.astype(np.float32) * factor), 0, 255).astype(np.uint8)


def degrade_image(
    image: np.ndarray,
    frame: int,
    faults: Sequence[Fault],
    rngs: Sequence[np.random.Generator],
    previous: np.ndarray | None,
) -> np.ndarray:
    """Apply the image faults that cover ``frame``, in the order given.

    Args:
        image: ``(H, W, 3)`` uint8 as the camera gave it.
        frame: its index ``k``.
        faults: every fault (IMU faults are ignored here).
        rngs: one generator per fault for this frame.
        previous: the frame delivered before this one (for ``freeze``), or ``None``.

    Returns:
        The delivered ``(H, W, 3)`` uint8 frame.
    """
    out = image
    for fault, rng in zip(faults, rngs, strict=True):
        if fault.kind != "image" or not fault.covers(frame):
            continue
        if fault.mode == "freeze":
            if previous is not None and rng.random() < fault.level:
                out = previous.copy()
        elif fault.mode == "blackout":
            if rng.random() < fault.level:
                out = blackout(out)
        elif fault.mode == "occlusion":
            out = occlude(out, fault.level, rng)
        elif fault.mode == "blur":
            out = motion_blur(out, int(fault.level))
        elif fault.mode == "noise":
            out = gaussian_noise(out, fault.level, rng)
        elif fault.mode == "brightness":
            out = scale_brightness(out, fault.level)
    return out


# --- the IMU ------------------------------------------------------------------------------


def imu_white_noise(
    imu: np.ndarray, sigma: float, rng: np.random.Generator, mask: np.ndarray
) -> np.ndarray:
    """Add white noise of ``sigma`` m/s² (accelerometer) and ``sigma`` deg/s (gyro)."""
    scale = np.array([sigma] * 3 + [sigma * DEG] * 3)
    noise = rng.standard_normal(imu.shape) * scale
    return imu + noise * mask[:, None]


def imu_bias(imu: np.ndarray, bias: float, mask: np.ndarray) -> np.ndarray:
    """Add ``bias`` m/s² to every accelerometer axis and ``bias`` deg/s to every gyro axis."""
    offset = np.array([bias] * 3 + [bias * DEG] * 3)
    return imu + offset * mask[:, None]


def imu_drop(imu: np.ndarray, p: float, rng: np.random.Generator, mask: np.ndarray) -> np.ndarray:
    """Lose each covered sample with probability ``p``; a lost one repeats the last received.

    Sample 0 is always received (there is nothing before it to repeat).
    """
    lost = (rng.random(len(imu)) < p) & mask
    lost[0] = False
    index = np.arange(len(imu))
    index[lost] = 0
    held = np.maximum.accumulate(index)  # the last received sample at or before each one
    return imu[held]


def imu_shift(imu: np.ndarray, k: int, mask: np.ndarray) -> np.ndarray:
    """Covered samples show the reading ``k`` samples earlier (``k < 0``: later), clamped."""
    source = np.clip(np.arange(len(imu)) - int(k), 0, len(imu) - 1)
    out = imu.copy()
    out[mask] = imu[source[mask]]
    return out


def sample_mask(fault: Fault, samples: int) -> np.ndarray:
    """``(M,)`` bool: the IMU samples an IMU fault covers in a stream of ``M`` samples."""
    if fault.frames is None:
        return np.ones(samples, dtype=bool)
    mask = np.zeros(samples, dtype=bool)
    for a, b in fault.frames:
        first = IMU_PER_FRAME * max(a - 1, 0) + (1 if a > 0 else 0)
        mask[first : IMU_PER_FRAME * b + 1] = True
    return mask


def degrade_imu(
    imu: np.ndarray, faults: Sequence[Fault], rngs: Sequence[np.random.Generator]
) -> np.ndarray:
    """Apply the IMU faults to a whole ``(M, 6)`` stream, in the order given."""
    out = np.asarray(imu, dtype=np.float64)
    for fault, rng in zip(faults, rngs, strict=True):
        if fault.kind != "imu":
            continue
        mask = sample_mask(fault, len(out))
        if fault.mode == "imu-noise":
            out = imu_white_noise(out, fault.level, rng, mask)
        elif fault.mode == "imu-bias":
            out = imu_bias(out, fault.level, mask)
        elif fault.mode == "imu-drop":
            out = imu_drop(out, fault.level, rng, mask)
        elif fault.mode == "imu-shift":
            out = imu_shift(out, int(fault.level), mask)
    return out


# --- a degraded sequence --------------------------------------------------------------------


def fault_rng(seed: int, fault: Fault, sequence: str, frame: int) -> np.random.Generator:
    """The generator of one fault at one frame (``frame = -1``: the IMU stream)."""
    key = zlib.crc32(f"{fault.spec}|{sequence}".encode())
    return np.random.default_rng([int(seed), key, frame + 1])


class DegradedSequence:
    """A :class:`~vsvio.data.sequence.Sequence` as faulty sensors would deliver it.

    Streams like the sequence (``frames()``, ``len``, ``name``, ``poses``, ``timestamps``),
    with the image faults applied frame by frame and the IMU faults to the whole stream.
    Ground truth and timestamps are untouched: the faults are the sensors', not the world's.

    Args:
        sequence: the clean sequence (with images).
        faults: the faults to apply, in order.
        seed: the evaluation seed (the same seed gives the same faults to every method).
    """

    def __init__(self, sequence, faults: Sequence[Fault], seed: int = 0) -> None:
        for fault in faults:
            fault.check_length(len(sequence), sequence.name)
        self.sequence, self.faults, self.seed = sequence, list(faults), int(seed)
        self.name, self.poses, self.timestamps = sequence.name, sequence.poses, sequence.timestamps
        rngs = [fault_rng(seed, f, sequence.name, -1) for f in self.faults]
        self.imu = degrade_imu(sequence.imu, self.faults, rngs)

    def __len__(self) -> int:
        return len(self.sequence)

    def frames(self) -> Iterator[Frame]:
        previous = None
        for frame in self.sequence.frames():
            k = frame.index
            rngs = [fault_rng(self.seed, f, self.name, k) for f in self.faults]
            image = degrade_image(frame.image, k, self.faults, rngs, previous)
            previous = image
            start = IMU_PER_FRAME * (k - 1)
            imu = None if k == 0 else self.imu[start : start + IMU_WINDOW]
            yield Frame(k, image, imu, frame.timestamp, frame.pose)
