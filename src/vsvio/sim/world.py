"""A static procedural world built around a route: road, ground, buildings, poles, trees, cars.

Everything is placed once from a seed, in world coordinates (z up). Structures keep clear of
the road along the whole route (not only where they were placed), so a sharp turn never
runs the road through a house. Objects are vertical boxes (yaw about z) and spheres (tree
canopies), stored as flat arrays for vectorised ray casting.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from vsvio.sim.ground import Ground
from vsvio.sim.road import KERB, PAVEMENT_END, ROAD_HALF_WIDTH, Road, road_from_path
from vsvio.sim.style import Layout, Materials, Style

logger = logging.getLogger(__name__)


class Kind(IntEnum):
    """Material of an object; selects its texture in the renderer."""

    BUILDING = 0
    POLE = 1
    TRUNK = 2
    CAR = 3
    CANOPY = 4
    BUSH = 5


@dataclass(frozen=True)
class World:
    """The static scene.

    Attributes:
        ground: height field ``h(x, y)``.
        road: the road centre line.
        box_centre: ``(B, 2)`` footprint centres (m).
        box_yaw: ``(B,)`` rotation of the box's local x axis about world z (rad).
        box_half: ``(B, 2)`` footprint half sizes along local x, y (m).
        box_z: ``(B, 2)`` bottom and top heights (m).
        box_kind: ``(B,)`` :class:`Kind`.
        box_colour: ``(B, 3)`` albedo in [0, 1].
        sphere_centre: ``(S, 3)`` (m).
        sphere_radius: ``(S,)`` (m).
        sphere_colour: ``(S, 3)``.
        sphere_kind: ``(S,)`` :class:`Kind` (canopy or bush).
        sun: ``(3,)`` unit vector towards the sun.
        seed: texture seed.
        style: the materials, sky and light it is shaded with (and the layout it was built
            with).
    """

    ground: Ground
    road: Road
    box_centre: np.ndarray
    box_yaw: np.ndarray
    box_half: np.ndarray
    box_z: np.ndarray
    box_kind: np.ndarray
    box_colour: np.ndarray
    sphere_centre: np.ndarray
    sphere_radius: np.ndarray
    sphere_colour: np.ndarray
    sphere_kind: np.ndarray
    sun: np.ndarray
    seed: int
    style: Style = field(default_factory=Style)

    @property
    def box_radius(self) -> np.ndarray:
        """``(B,)`` radius of each box's bounding sphere (m)."""
        height = self.box_z[:, 1] - self.box_z[:, 0]
        return np.sqrt(np.sum(self.box_half**2, axis=1) + (0.5 * height) ** 2)

    @property
    def box_middle(self) -> np.ndarray:
        """``(B, 3)`` centre of each box (m)."""
        return np.column_stack([self.box_centre, self.box_z.mean(axis=1)])

    def describe(self) -> dict:
        """Object counts and the sun's direction, for logging and ``sim.yaml``."""
        spheres = (Kind.CANOPY, Kind.BUSH)
        kinds = {k.name.lower(): int(np.sum(self.box_kind == k)) for k in Kind if k not in spheres}
        return {
            "boxes": kinds,
            "canopies": int(np.sum(self.sphere_kind == Kind.CANOPY)),
            "bushes": int(np.sum(self.sphere_kind == Kind.BUSH)),
            "sun_azimuth_deg": float(np.degrees(np.arctan2(self.sun[1], self.sun[0])) % 360.0),
            "sun_elevation_deg": float(np.degrees(np.arcsin(np.clip(self.sun[2], -1.0, 1.0)))),
        }


def build_world(
    path_xy: np.ndarray, ground: Ground, seed: int, style: Style | None = None
) -> World:
    """Place structures along both sides of the road around a car path.

    Args:
        path_xy: ``(n, 2)`` the car's path on the ground (m).
        ground: the height field.
        seed: placement and texture seed.
        style: layout densities, materials, sky and light; nominal when ``None``.
    """
    style = style or Style()
    rng = np.random.default_rng([seed, 7])
    road = road_from_path(path_xy, ground)
    placer = _Placer(road, ground, rng, style.layout, style.materials)
    for side in (-1.0, 1.0):
        placer.buildings(side, near=PAVEMENT_END + 0.5, far_row=False)
        placer.buildings(side, near=30.0, far_row=True)
        placer.street_furniture(side)
    placer.parked_cars()
    # Vegetation that the nominal layout lacks draws from its own stream, so that the nominal
    # world stays what it was.
    placer.rng = np.random.default_rng([seed, 8])
    for side in (-1.0, 1.0):
        placer.bushes(side)
        placer.field_trees(side)
    placer.rng = rng
    world = placer.finish(seed, style)
    logger.debug("built a world: %s", world.describe())
    return world


class _Placer:
    """Collects objects while keeping each clear of the road everywhere."""

    def __init__(
        self,
        road: Road,
        ground: Ground,
        rng: np.random.Generator,
        layout: Layout,
        materials: Materials,
    ) -> None:
        self.road = road
        self.ground = ground
        self.rng = rng
        self.layout = layout
        self.materials = materials
        self.boxes: list[tuple] = []
        self.spheres: list[tuple] = []

    def _frame(self, s: float) -> tuple[np.ndarray, np.ndarray, float]:
        i = int(np.clip(np.searchsorted(self.road.arclength, s), 0, len(self.road.points) - 1))
        tangent = self.road.tangents[i]
        return self.road.points[i], tangent, float(np.arctan2(tangent[1], tangent[0]))

    def _clear(self, centre: np.ndarray, yaw: float, half: np.ndarray, clearance: float) -> bool:
        c, s = np.cos(yaw), np.sin(yaw)
        axes = np.array([[c, s], [-s, c]])
        grid = np.array([[i, j] for i in (-1.0, 0.0, 1.0) for j in (-1.0, 0.0, 1.0)])
        corners = centre + (grid * half) @ axes
        distance, _ = self.road.tree.query(corners)
        return bool(np.all(distance >= clearance))

    def add_box(
        self,
        centre: np.ndarray,
        yaw: float,
        half: np.ndarray,
        height: float,
        kind: Kind,
        colour: np.ndarray,
        clearance: float,
        bottom: float = -1.0,
    ) -> bool:
        if not self._clear(centre, yaw, half, clearance):
            return False
        c, s = np.cos(yaw), np.sin(yaw)
        corners = centre + np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * half @ np.array(
            [[c, s], [-s, c]]
        )
        base = float(np.min(self.ground.height(corners)))
        top = float(self.ground.height(centre[None])[0]) + height
        self.boxes.append((centre, yaw, half, (base + bottom, top), int(kind), colour))
        return True

    def buildings(self, side: float, near: float, far_row: bool) -> None:
        rng, layout = self.rng, self.layout
        s = float(self.road.arclength[0])
        end = float(self.road.arclength[-1])
        while s < end:
            length = rng.uniform(15.0, 45.0) if far_row else rng.uniform(8.0, 30.0)
            gap = rng.uniform(5.0, 40.0) if far_row else rng.uniform(1.0, 10.0)
            if not far_row and rng.random() < layout.open_lot:
                gap += rng.uniform(15.0, 40.0)  # an open lot
            gap *= layout.building_gap_scale
            skip = layout.building_skip_far if far_row else layout.building_skip_near
            if rng.random() < skip:
                s += length + gap
                continue
            depth = rng.uniform(10.0, 30.0) if far_row else rng.uniform(8.0, 20.0)
            height = rng.uniform(8.0, 30.0) if far_row else rng.uniform(4.0, 22.0)
            height *= layout.building_height_scale
            setback = rng.uniform(0.0, 50.0) if far_row else rng.uniform(0.0, 8.0)
            point, tangent, yaw = self._frame(s + 0.5 * length)
            left = np.array([-tangent[1], tangent[0]])
            centre = point + side * (near + setback + 0.5 * depth) * left
            colour = self._building_colour(rng.uniform(0.35, 0.85), rng.uniform(-0.12, 0.12, 3))
            self.add_box(
                centre,
                yaw,
                np.array([0.5 * length, 0.5 * depth]),
                height,
                Kind.BUILDING,
                colour,
                clearance=PAVEMENT_END,
            )
            s += length + gap

    def _building_colour(self, tone: float, jitter: np.ndarray) -> np.ndarray:
        """Albedo from a tone in [0.35, 0.85) and a jitter in [-0.12, 0.12)³."""
        materials = self.materials
        # Nominal: the factor is exactly 1, and the colour what it was before the styles.
        tint = jitter * (materials.building_tint / 0.12) * np.array([1.0, 0.6, 1.0])
        if not materials.building_palette:
            return np.clip(tone + tint, 0.05, 0.95)
        # The tone picks a palette colour and, within its share, a brightness of ±20 %.
        share = (tone - 0.35) / 0.5 * len(materials.building_palette)
        base = np.asarray(
            materials.building_palette[min(int(share), len(materials.building_palette) - 1)]
        )
        return np.clip(base * (0.8 + 0.4 * (share % 1.0)) + tint, 0.05, 0.95)

    def street_furniture(self, side: float) -> None:
        rng, layout, materials = self.rng, self.layout, self.materials
        end = float(self.road.arclength[-1])
        s = float(self.road.arclength[0]) + rng.uniform(0.0, 20.0)
        while s < end:  # lamp posts
            point, tangent, yaw = self._frame(s)
            left = np.array([-tangent[1], tangent[0]])
            centre = point + side * (KERB + 0.5) * left
            grey = np.full(3, rng.uniform(0.3, 0.6))
            self.add_box(
                centre, yaw, np.array([0.1, 0.1]), rng.uniform(5.0, 8.0), Kind.POLE, grey, KERB
            )
            s += rng.uniform(18.0, 40.0) * layout.pole_spacing_scale
        s = float(self.road.arclength[0]) + rng.uniform(0.0, 10.0)
        while s < end:  # trees: a trunk and a canopy
            if rng.random() < layout.tree_probability:
                point, tangent, yaw = self._frame(s)
                left = np.array([-tangent[1], tangent[0]])
                centre = point + side * (KERB + 1.6) * left
                trunk = rng.uniform(2.0, 3.5)
                brown = np.array(materials.trunk) * rng.uniform(0.7, 1.2)
                placed = self.add_box(
                    centre, yaw, np.array([0.15, 0.15]), trunk, Kind.TRUNK, brown, KERB
                )
                radius = rng.uniform(1.2, 2.6) * layout.canopy_scale
                if placed and self._clear(centre, yaw, np.full(2, radius * 0.7), KERB - 1.0):
                    z = float(self.ground.height(centre[None])[0]) + trunk + 0.7 * radius
                    green = np.array(materials.foliage) * rng.uniform(0.6, 1.3)
                    self.spheres.append(
                        (np.array([*centre, z]), radius, np.clip(green, 0, 1), int(Kind.CANOPY))
                    )
            s += rng.uniform(7.0, 25.0) * layout.tree_spacing_scale

    def bushes(self, side: float) -> None:
        """Low shrubs on the verge, partly sunk into the ground."""
        rng = self.rng
        start, end = float(self.road.arclength[0]), float(self.road.arclength[-1])
        count = rng.poisson(self.layout.bushes_per_100m * (end - start) / 100.0)
        for s in np.sort(rng.uniform(start, end, count)):
            point, tangent, _ = self._frame(float(s))
            left = np.array([-tangent[1], tangent[0]])
            radius = rng.uniform(0.4, 1.3)
            centre = point + side * (PAVEMENT_END + radius + rng.uniform(0.3, 10.0)) * left
            if not self._clear(centre, 0.0, np.full(2, radius), PAVEMENT_END):
                continue
            z = float(self.ground.height(centre[None])[0]) + 0.4 * radius
            green = np.array(self.materials.foliage) * rng.uniform(0.6, 1.2)
            self.spheres.append(
                (np.array([*centre, z]), radius, np.clip(green, 0, 1), int(Kind.BUSH))
            )

    def field_trees(self, side: float) -> None:
        """Trees scattered over the open land, 12–80 m from the road."""
        rng = self.rng
        start, end = float(self.road.arclength[0]), float(self.road.arclength[-1])
        count = rng.poisson(self.layout.field_trees_per_100m * (end - start) / 100.0)
        for s in np.sort(rng.uniform(start, end, count)):
            point, tangent, yaw = self._frame(float(s))
            left = np.array([-tangent[1], tangent[0]])
            centre = point + side * rng.uniform(12.0, 80.0) * left
            trunk = rng.uniform(2.0, 5.0)
            radius = rng.uniform(1.5, 4.0) * self.layout.canopy_scale
            brown = np.array(self.materials.trunk) * rng.uniform(0.7, 1.2)
            green = np.array(self.materials.foliage) * rng.uniform(0.6, 1.3)
            if not self.add_box(
                centre, yaw, np.array([0.2, 0.2]), trunk, Kind.TRUNK, brown, PAVEMENT_END + radius
            ):
                continue
            z = float(self.ground.height(centre[None])[0]) + trunk + 0.7 * radius
            self.spheres.append(
                (np.array([*centre, z]), radius, np.clip(green, 0, 1), int(Kind.CANOPY))
            )

    def parked_cars(self) -> None:
        rng = self.rng
        end = float(self.road.arclength[-1])
        s = float(self.road.arclength[0]) + rng.uniform(0.0, 15.0)
        while s < end:
            side = 1.0 if rng.random() < 0.5 else -1.0
            point, tangent, yaw = self._frame(s)
            left = np.array([-tangent[1], tangent[0]])
            centre = point + side * (ROAD_HALF_WIDTH + 1.2) * left
            colour = np.clip(rng.uniform(0.05, 0.9, 3), 0.0, 1.0)
            self.add_box(
                centre,
                yaw,
                np.array([rng.uniform(1.9, 2.4), 0.9]),
                rng.uniform(1.4, 1.9),
                Kind.CAR,
                colour,
                clearance=ROAD_HALF_WIDTH + 0.2,
                bottom=-0.3,
            )
            step = rng.uniform(6.0, 30.0) if rng.random() < 0.7 else rng.uniform(30.0, 90.0)
            s += step * self.layout.car_spacing_scale

    def finish(self, seed: int, style: Style) -> World:
        rng = self.rng
        light = style.light
        if light.sun_azimuth_deg is None or light.sun_elevation_deg is None:
            azimuth = rng.uniform(0.0, 2.0 * np.pi)
            elevation = rng.uniform(np.radians(30.0), np.radians(60.0))
        else:
            azimuth = np.radians(light.sun_azimuth_deg)
            elevation = np.radians(light.sun_elevation_deg)
        sun = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        boxes = self.boxes
        spheres = self.spheres
        return World(
            ground=self.ground,
            road=self.road,
            box_centre=np.array([b[0] for b in boxes]).reshape(-1, 2),
            box_yaw=np.array([b[1] for b in boxes], dtype=np.float64),
            box_half=np.array([b[2] for b in boxes]).reshape(-1, 2),
            box_z=np.array([b[3] for b in boxes], dtype=np.float64).reshape(-1, 2),
            box_kind=np.array([b[4] for b in boxes], dtype=np.int64),
            box_colour=np.array([b[5] for b in boxes]).reshape(-1, 3),
            sphere_centre=np.array([p[0] for p in spheres]).reshape(-1, 3),
            sphere_radius=np.array([p[1] for p in spheres], dtype=np.float64),
            sphere_colour=np.array([p[2] for p in spheres]).reshape(-1, 3),
            sphere_kind=np.array([p[3] for p in spheres], dtype=np.int64),
            sun=sun,
            seed=int(seed),
            style=style,
        )
