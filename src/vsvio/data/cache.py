"""Pre-resized uint8 frame cache: one numpy memmap per (sequence, model input size).

Decoding a 1241×376 PNG costs ~10 ms, which caps a CPU data loader at a few windows per
second. The cache decodes and resizes (with :func:`vsvio.data.preprocess.resize_uint8`,
the one image path) every frame once, into ``NAME-FOLDER-HxW-KEY.npy``, ``(N, 3, h, w)``.

* **Built once, atomically**: written under a temporary name and renamed, so a killed build
  leaves nothing that looks complete, and two ranks racing to build end with one good file.
* **Checked against source changes**: ``KEY`` hashes the image file list, sizes, mtimes and
  the target size; any change yields a new key and a rebuild (older files of the same
  sequence and size are removed).
* **Shared by DataLoader workers**: the memmap is opened lazily in each process and never
  pickled, so workers share the page cache instead of copying arrays.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

import numpy as np

from vsvio.data.sequence import Sequence, read_image
from vsvio.errors import DataError

logger = logging.getLogger(__name__)

CACHE_VERSION = 1  # bump when resize_uint8 changes, so old caches are rebuilt


def source_key(sequence: Sequence, image_size: tuple[int, int]) -> str:
    """Hash of what the cache content depends on (files, sizes, mtimes, target size)."""
    digest = hashlib.sha256()
    digest.update(f"v{CACHE_VERSION} {image_size[0]}x{image_size[1]}\n".encode())
    for path in sequence.image_paths:
        try:
            st = os.stat(path)
        except FileNotFoundError:
            raise DataError(f"{path}: image file is missing") from None
        digest.update(f"{path.resolve()} {st.st_size} {st.st_mtime_ns}\n".encode())
    return digest.hexdigest()[:16]


class FrameCache:
    """Resized frames of one sequence, ``(N, 3, h, w)`` uint8, memory-mapped.

    Args:
        cache_dir: folder for the cache files (created when needed).
        sequence: the source sequence (must have images).
        image_size: ``(h, w)`` model input size.
    """

    def __init__(self, cache_dir: Path, sequence: Sequence, image_size: tuple[int, int]) -> None:
        if not sequence.has_images:
            raise DataError(f"sequence {sequence.name}: has no images to cache")
        self.cache_dir = Path(cache_dir)
        self.sequence = sequence
        self.image_size = (int(image_size[0]), int(image_size[1]))
        h, w = self.image_size
        # the source folder is part of the stem: "00" of two datasets must not evict each other
        folder = str(sequence.image_paths[0].parent.resolve()).encode()
        self._stem = f"{sequence.name}-{hashlib.sha256(folder).hexdigest()[:8]}-{h}x{w}"
        self.path = self.cache_dir / f"{self._stem}-{source_key(sequence, self.image_size)}.npy"
        self._array: np.ndarray | None = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_array"] = None  # each worker maps the file itself
        return state

    @property
    def exists(self) -> bool:
        return self.path.exists()

    def build(self, progress: bool = False) -> Path:
        """Decode and resize every frame into the cache file, unless it is already there."""
        from vsvio.atomic import atomic_path
        from vsvio.data.preprocess import resize_uint8
        from vsvio.progress import ProgressBar

        if self.path.exists():
            return self.path
        n = len(self.sequence)
        h, w = self.image_size
        logger.info("building frame cache %s (%d frames at %dx%d)", self.path, n, h, w)
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            out = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8, shape=(n, 3, h, w))
            with ProgressBar(progress) as bar:
                for i in bar.track(range(n), f"caching {self.sequence.name}", total=n):
                    out[i] = resize_uint8(read_image(self.sequence.image_paths[i]), (h, w)).numpy()
            out.flush()
            del out
        for stale in self.cache_dir.glob(f"{self._stem}-*.npy"):
            if stale != self.path:
                logger.info("removing stale frame cache %s", stale)
                stale.unlink(missing_ok=True)
        return self.path

    def array(self) -> np.ndarray:
        """The read-only ``(N, 3, h, w)`` memmap (built on first use)."""
        if self._array is None:
            self.build()
            try:
                self._array = np.load(self.path, mmap_mode="r")
            except (OSError, ValueError) as exc:
                raise DataError(f"{self.path}: unreadable frame cache ({exc}); delete it") from None
            expected = (len(self.sequence), 3, *self.image_size)
            if self._array.shape != expected or self._array.dtype != np.uint8:
                raise DataError(
                    f"{self.path}: frame cache has shape {self._array.shape}, expected {expected}"
                )
        return self._array

    def frames(self, start: int, stop: int) -> np.ndarray:
        """Frames ``start … stop-1`` as a ``(stop-start, 3, h, w)`` uint8 copy."""
        return np.array(self.array()[start:stop])
