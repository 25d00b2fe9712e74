"""Ground height fields ``h(x, y)`` (world frame, z up, metres) shared by drives and renderer.

The car rides on the same surface the renderer intersects, so road grade, pitch and roll
and the rendered ground agree exactly. Two kinds:

* :class:`WaveGround`: a few long plane waves, smooth (C∞) with grades of a few per cent;
  used by the random drives.
* :class:`GridGround`: a smoothed height grid fitted to a given route (real trajectories),
  bilinearly interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class WaveGround:
    """``h(x, y) = Σ a_i sin(k_i · (x, y) + φ_i)``.

    Attributes:
        amplitudes: ``(K,)`` metres.
        wavevectors: ``(K, 2)`` rad/m.
        phases: ``(K,)`` rad.
    """

    amplitudes: np.ndarray
    wavevectors: np.ndarray
    phases: np.ndarray

    @classmethod
    def random(cls, rng: np.random.Generator, max_grade: float = 0.04) -> WaveGround:
        """Three waves of 250–900 m wavelength whose grades sum to at most ``max_grade``."""
        count = 3
        wavelength = rng.uniform(250.0, 900.0, count)
        direction = rng.uniform(0.0, 2.0 * np.pi, count)
        grade = rng.dirichlet(np.ones(count)) * max_grade * rng.uniform(0.3, 1.0)
        k = 2.0 * np.pi / wavelength
        return cls(
            amplitudes=grade / k,  # a·|k| is the wave's steepest grade
            wavevectors=np.stack([np.cos(direction), np.sin(direction)], axis=1) * k[:, None],
            phases=rng.uniform(0.0, 2.0 * np.pi, count),
        )

    @classmethod
    def flat(cls) -> WaveGround:
        """The plane ``z = 0``."""
        return cls(np.zeros(0), np.zeros((0, 2)), np.zeros(0))

    def height(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` points → ``(...,)`` heights in metres."""
        xy = np.asarray(xy, dtype=np.float64)
        arg = xy @ self.wavevectors.T + self.phases
        return np.sin(arg) @ self.amplitudes

    def gradient(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` points → ``(..., 2)`` ``(∂h/∂x, ∂h/∂y)``."""
        xy = np.asarray(xy, dtype=np.float64)
        arg = xy @ self.wavevectors.T + self.phases
        return (np.cos(arg) * self.amplitudes) @ self.wavevectors

    def height_and_gradient(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both at once (the renderer's Newton steps need both): ``(...,)``, ``(..., 2)``."""
        xy = np.asarray(xy, dtype=np.float64)
        arg = xy @ self.wavevectors.T + self.phases
        return np.sin(arg) @ self.amplitudes, (np.cos(arg) * self.amplitudes) @ self.wavevectors

    def describe(self) -> dict:
        """Plain-data description for ``sim.yaml``."""
        return {
            "kind": "waves",
            "amplitudes_m": self.amplitudes.round(6).tolist(),
            "wavevectors_rad_per_m": self.wavevectors.round(8).tolist(),
            "phases_rad": self.phases.round(6).tolist(),
        }


@dataclass(frozen=True)
class GridGround:
    """A height grid, bilinearly interpolated; constant continuation outside the grid.

    Attributes:
        origin: ``(2,)`` world ``(x, y)`` of cell ``[0, 0]`` (m).
        cell: grid spacing (m).
        heights: ``(nx, ny)`` metres.
    """

    origin: np.ndarray
    cell: float
    heights: np.ndarray

    @classmethod
    def from_route(
        cls, points: np.ndarray, margin: float = 200.0, cell: float = 2.0, smooth: float = 6.0
    ) -> GridGround:
        """Fit a ground to ``(M, 3)`` road points: nearest-point heights, Gaussian-smoothed.

        Args:
            points: ``(M, 3)`` world points on the road surface.
            margin: how far the grid extends beyond the route (m).
            cell: grid spacing (m).
            smooth: Gaussian smoothing radius (m); it keeps the slopes gentle away from the
                road while a linear grade along the road passes through unchanged.
        """
        points = np.asarray(points, dtype=np.float64)
        lo = points[:, :2].min(axis=0) - margin
        hi = points[:, :2].max(axis=0) + margin
        shape = np.ceil((hi - lo) / cell).astype(int) + 1
        gx, gy = np.meshgrid(
            lo[0] + cell * np.arange(shape[0]), lo[1] + cell * np.arange(shape[1]), indexing="ij"
        )
        _, nearest = cKDTree(points[:, :2]).query(np.stack([gx, gy], axis=-1))
        heights = ndimage.gaussian_filter(points[nearest, 2], smooth / cell, mode="nearest")
        return cls(origin=lo, cell=float(cell), heights=heights)

    def _coords(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        return np.moveaxis((xy - self.origin) / self.cell, -1, 0)

    def height(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` points → ``(...,)`` heights in metres."""
        return ndimage.map_coordinates(self.heights, self._coords(xy), order=1, mode="nearest")

    def gradient(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` points → ``(..., 2)`` bilinear-surface slopes (central differences)."""
        xy = np.asarray(xy, dtype=np.float64)
        step = 0.25 * self.cell
        dx = np.array([step, 0.0])
        dy = np.array([0.0, step])
        gx = (self.height(xy + dx) - self.height(xy - dx)) / (2 * step)
        gy = (self.height(xy + dy) - self.height(xy - dy)) / (2 * step)
        return np.stack([gx, gy], axis=-1)

    def height_and_gradient(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both at once: ``(...,)``, ``(..., 2)``."""
        return self.height(xy), self.gradient(xy)

    def describe(self) -> dict:
        """Plain-data description for ``sim.yaml``."""
        return {
            "kind": "grid",
            "origin_m": self.origin.round(6).tolist(),
            "cell_m": self.cell,
            "shape": list(self.heights.shape),
        }


Ground = WaveGround | GridGround
