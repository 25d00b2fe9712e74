"""The road of a simulated world: its centre line along the route, and where a point lies on it.

The road follows the car's path, offset to the left so that the car keeps to the right lane.
:meth:`Road.locate` answers "how far along, how far to the side" for every shaded pixel
through a cache of pre-computed tiles; :meth:`Road.locate_exact` is the k-d tree answer.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from vsvio.sim.ground import Ground

ROAD_CENTRE_OFFSET = 1.75  # m to the left of the car's path: the car keeps to the right lane
ROAD_HALF_WIDTH = 3.6  # m, two lanes; edge lines at ±3.5 m
KERB = 5.8  # m from the centre line: asphalt (parking strip) ends, the pavement begins
PAVEMENT_END = 8.5  # m from the centre line
ROUTE_STEP = 0.5  # m between route samples
TILE_CELL = 0.25  # m, road-coordinate table cell
TILE_CELLS = 128  # cells per tile side (32 m tiles)
FAR = 20.0  # m from the centre line beyond which the ground is open land
MAX_TILES = 400  # cached road tiles (about 130 kB each)


@dataclass(frozen=True)
class Road:
    """The road centre line, sampled every :data:`ROUTE_STEP` metres.

    Attributes:
        points: ``(M, 2)`` centre-line points (m).
        tangents: ``(M, 2)`` unit tangents.
        arclength: ``(M,)`` distance along the centre line (m).
        heights: ``(M,)`` ground height at each point (m).
    """

    points: np.ndarray
    tangents: np.ndarray
    arclength: np.ndarray
    heights: np.ndarray

    tree: cKDTree = field(init=False, repr=False, compare=False)
    _tiles: OrderedDict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tree", cKDTree(self.points))
        object.__setattr__(self, "_tiles", OrderedDict())

    def locate_exact(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length, signed lateral offset (left positive) and distance to the centre line.

        Args:
            xy: ``(n, 2)`` world points (m).

        Returns:
            ``(s, lateral, distance)``, each ``(n,)`` in metres.
        """
        distance, index = self.tree.query(xy)
        delta = xy - self.points[index]
        tangent = self.tangents[index]
        along = np.sum(delta * tangent, axis=1)
        lateral = tangent[:, 0] * delta[:, 1] - tangent[:, 1] * delta[:, 0]
        return self.arclength[index] + along, lateral, distance

    def locate(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length and lateral offset of ``(n, 2)`` points, from cached road tiles.

        Every frame shades thousands of ground points, and a k-d tree query per point per
        frame would dominate rendering, so ``(s, lateral)`` is tabulated once per
        :data:`TILE` m tile near the road (0.25 m cells) and interpolated bilinearly. Points
        more than :data:`FAR` m from the road get ``lateral = FAR`` (open ground).

        Returns:
            ``(s, lateral)``, each ``(n,)`` in metres.
        """
        xy = np.asarray(xy, dtype=np.float64)
        cell = xy / TILE_CELL
        base = np.floor(cell).astype(np.int64)
        frac = cell - base
        tile = np.floor_divide(base, TILE_CELLS)
        key = tile[:, 0] * 1_000_003 + tile[:, 1]
        s = np.zeros(len(xy))
        lateral = np.full(len(xy), FAR)
        for k in np.unique(key):
            sel = np.flatnonzero(key == k)
            tx, ty = tile[sel[0]]
            table = self._tile(int(tx), int(ty))
            if table is None:
                continue
            local = base[sel] - np.array([tx, ty]) * TILE_CELLS
            i, j = local[:, 0], local[:, 1]
            fx, fy = frac[sel, 0, None], frac[sel, 1, None]
            value = (
                table[i, j] * (1 - fx) * (1 - fy)
                + table[i + 1, j] * fx * (1 - fy)
                + table[i, j + 1] * (1 - fx) * fy
                + table[i + 1, j + 1] * fx * fy
            )
            s[sel] = value[:, 0]
            lateral[sel] = value[:, 1]
        return s, lateral

    def _tile(self, tx: int, ty: int) -> np.ndarray | None:
        key = (tx, ty)
        if key in self._tiles:
            self._tiles.move_to_end(key)
            return self._tiles[key]
        size = TILE_CELL * TILE_CELLS
        centre = (np.array([tx, ty]) + 0.5) * size
        if self.tree.query(centre)[0] > FAR + size:
            table = None  # the whole tile is open ground
        else:
            grid = np.arange(TILE_CELLS + 1) * TILE_CELL
            gx, gy = np.meshgrid(tx * size + grid, ty * size + grid, indexing="ij")
            pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
            s, lateral, distance = self.locate_exact(pts)
            far = distance > FAR
            lateral = np.where(far, FAR, lateral)
            table = np.stack([s, lateral], axis=1).astype(np.float32)
            table = table.reshape(TILE_CELLS + 1, TILE_CELLS + 1, 2)
        self._tiles[key] = table
        if len(self._tiles) > MAX_TILES:  # frames come in route order: drop the stalest
            self._tiles.popitem(last=False)
        return table


def road_from_path(path_xy: np.ndarray, ground: Ground) -> Road:
    """The road centre line beside a car path (``(n, 2)`` m), resampled every 0.5 m."""
    path_xy = np.asarray(path_xy, dtype=np.float64)
    steps = np.linalg.norm(np.diff(path_xy, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 1e-6])  # drop the standing still samples
    path_xy = path_xy[keep]
    if len(path_xy) < 2:
        # A car that never moves still gets a road: a short stretch along its heading is
        # unknown here, so lay it along world x.
        path_xy = np.array([path_xy[0], path_xy[0] + [1.0, 0.0]])
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path_xy, axis=0), axis=1))])
    # Extend the route 150 m at both ends so that the scene does not end in view.
    head = (path_xy[1] - path_xy[0]) / max(length[1], 1e-9)
    tail = (path_xy[-1] - path_xy[-2]) / max(length[-1] - length[-2], 1e-9)
    s = np.arange(-150.0, length[-1] + 150.0 + ROUTE_STEP, ROUTE_STEP)
    inside = np.stack([np.interp(s, length, path_xy[:, 0]), np.interp(s, length, path_xy[:, 1])], 1)
    before = path_xy[0] + np.minimum(s, 0.0)[:, None] * head
    after = path_xy[-1] + np.maximum(s - length[-1], 0.0)[:, None] * tail
    points = np.where((s < 0)[:, None], before, np.where((s > length[-1])[:, None], after, inside))
    tangents = np.gradient(points, axis=0)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
    left = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)
    centre = points + ROAD_CENTRE_OFFSET * left
    arclength = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centre, axis=0), axis=1))])
    return Road(centre, tangents, arclength, ground.height(centre))
