"""One recording in memory-light form: image paths, aligned IMU, timestamps, optional GT.

A :class:`Sequence` holds everything except the pixels; images are decoded on demand with
Pillow (:func:`read_image`), so a 4 500-frame KITTI drive costs a few megabytes until a
window or a streaming loop asks for a frame.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsvio.conventions import IMU_PER_FRAME, imu_samples
from vsvio.errors import DataError

logger = logging.getLogger(__name__)


def grey16_to_uint8(array: np.ndarray) -> np.ndarray:
    """16-bit grey (e.g. TUM-VI frames, ROS ``mono16``) → uint8 by keeping the high byte.

    A fixed mapping, not a per-image stretch, so that brightness keeps its meaning from
    frame to frame.
    """
    return (np.clip(np.asarray(array), 0, 65535).astype(np.uint16) >> 8).astype(np.uint8)


def read_image(path: Path) -> np.ndarray:
    """Decode one image file completely.

    Args:
        path: a PNG (or any format Pillow reads): RGB, RGBA, 8-bit grey, or 16-bit grey
            (scaled to 8 bits by :func:`grey16_to_uint8`).

    Returns:
        ``(H, W, 3)`` uint8; grey is repeated to three channels.

    Raises:
        DataError: naming the file when it is missing, truncated or not 8-bit.
    """
    from PIL import Image

    try:
        with Image.open(path) as img:
            img.load()  # forces a full decode: a truncated PNG fails here, not later
            if img.mode in ("I;16", "I;16B", "I;16L", "I"):
                img = Image.fromarray(grey16_to_uint8(np.array(img)))
            if img.mode in ("L", "P", "RGBA", "LA"):
                img = img.convert("RGB" if img.mode != "L" else "L")
            if img.mode not in ("RGB", "L"):
                raise DataError(f"{path}: unsupported image mode {img.mode!r} (want RGB or 8-bit)")
            array = np.array(img, dtype=np.uint8)  # a writable copy (torch needs one)
    except FileNotFoundError:
        raise DataError(f"{path}: image file is missing") from None
    except DataError:
        raise
    except (OSError, SyntaxError, ValueError) as exc:
        raise DataError(f"{path}: cannot decode image ({exc})") from None
    if array.ndim == 2:
        array = np.repeat(array[:, :, None], 3, axis=2)
    return array


def image_size(path: Path) -> tuple[int, int]:
    """``(H, W)`` of an image from its header only (no decode)."""
    from PIL import Image

    try:
        with Image.open(path) as img:
            width, height = img.size
    except FileNotFoundError:
        raise DataError(f"{path}: image file is missing") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise DataError(f"{path}: cannot read image header ({exc})") from None
    return height, width


@dataclass
class Frame:
    """One step of a sequence, as streaming inference consumes it.

    Attributes:
        index: frame number k.
        image: ``(H, W, 3)`` uint8.
        imu: ``(11, 6)`` samples of the gap ``k-1 → k`` (endpoints included); ``None`` for
            frame 0.
        timestamp: seconds.
        pose: ``(4, 4)`` camera→world ground truth, or ``None``.
    """

    index: int
    image: np.ndarray
    imu: np.ndarray | None
    timestamp: float
    pose: np.ndarray | None


@dataclass
class Sequence:
    """One recording.

    Attributes:
        name: sequence name, e.g. ``"00"``.
        image_paths: N image files; may be empty for IMU/pose-only data (then N comes from
            ``timestamps`` and :meth:`load_image` is unavailable).
        imu: ``(10(N-1)+1, 6)`` float64, ``ax ay az`` (m/s²) then ``wx wy wz`` (rad/s).
        timestamps: ``(N,)`` seconds.
        poses: ``(N, 4, 4)`` camera→world, or ``None`` without ground truth.
        calib: calibration matrices, e.g. ``{"P2": (3, 4)}``; may be empty.
        times_measured: ``False`` when the timestamps are assumed (IMU/pose-only data
            without a ``times.txt``); nothing derived from them is then reported as measured.
    """

    name: str
    image_paths: list[Path]
    imu: np.ndarray
    timestamps: np.ndarray
    poses: np.ndarray | None = None
    calib: dict[str, np.ndarray] = field(default_factory=dict)
    times_measured: bool = True

    def __post_init__(self) -> None:
        self.image_paths = [Path(p) for p in self.image_paths]
        self.imu = np.asarray(self.imu, dtype=np.float64)
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64).reshape(-1)
        n = len(self.timestamps)
        if self.image_paths and len(self.image_paths) != n:
            raise DataError(
                f"sequence {self.name}: {len(self.image_paths)} images but {n} timestamps"
            )
        if n < 2:
            raise DataError(f"sequence {self.name}: needs at least 2 frames, has {n}")
        expected = imu_samples(n)
        if self.imu.ndim != 2 or self.imu.shape != (expected, 6):
            raise DataError(
                f"sequence {self.name}: IMU has shape {self.imu.shape}, expected "
                f"({expected}, 6) for {n} frames"
            )
        if self.poses is not None:
            self.poses = np.asarray(self.poses, dtype=np.float64)
            if self.poses.shape != (n, 4, 4):
                raise DataError(
                    f"sequence {self.name}: poses have shape {self.poses.shape}, "
                    f"expected ({n}, 4, 4)"
                )

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def has_images(self) -> bool:
        return bool(self.image_paths)

    @property
    def has_gt(self) -> bool:
        return self.poses is not None

    def load_image(self, i: int) -> np.ndarray:
        """Frame ``i`` as ``(H, W, 3)`` uint8 (grey repeated to 3 channels)."""
        if not self.image_paths:
            raise DataError(f"sequence {self.name}: has no images (IMU/pose-only data)")
        return read_image(self.image_paths[i])

    def imu_window(self, gap: int) -> np.ndarray:
        """The ``(11, 6)`` IMU samples of frame gap ``gap → gap+1``."""
        if not 0 <= gap < len(self) - 1:
            raise IndexError(f"gap {gap} out of range for {len(self)} frames")
        start = IMU_PER_FRAME * gap
        return self.imu[start : start + IMU_PER_FRAME + 1]

    def frames(self) -> Iterator[Frame]:
        """Stream the frames with the IMU of the gap that ends at each of them."""
        for k in range(len(self)):
            yield Frame(
                index=k,
                image=self.load_image(k),
                imu=None if k == 0 else self.imu_window(k - 1),
                timestamp=float(self.timestamps[k]),
                pose=None if self.poses is None else self.poses[k],
            )

    def relative_poses(self) -> np.ndarray:
        """``(N-1, 6)`` relative GT pose vectors ``[rx, ry, rz, tx, ty, tz]``."""
        from vsvio.geometry import relative_poses

        if self.poses is None:
            raise DataError(f"sequence {self.name}: has no ground-truth poses")
        return relative_poses(self.poses)

    def path_length(self) -> float | None:
        """Length of the GT path in metres, or ``None`` without GT."""
        from vsvio.geometry import path_length

        return None if self.poses is None else float(path_length(self.poses)[-1])


class SequenceSet:
    """What every dataset class shares: named :class:`Sequence` objects under one root.

    Subclasses fill ``self.root`` and ``self.sequences`` (ordered by name as given).
    """

    root: Path
    sequences: dict[str, Sequence]

    def __getitem__(self, name: str) -> Sequence:
        try:
            return self.sequences[name]
        except KeyError:
            raise DataError(
                f"{self.root}: no sequence {name!r} (have {list(self.sequences)})"
            ) from None

    def __iter__(self) -> Iterator[Sequence]:
        return iter(self.sequences.values())

    def __len__(self) -> int:
        return len(self.sequences)

    def verify_images(self) -> None:
        """Decode every image of every sequence; raise :class:`DataError` on the first bad one."""
        for seq in self.sequences.values():
            for path in seq.image_paths:
                read_image(path)
