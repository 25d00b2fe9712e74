"""Shading of ray-cast frames: materials, Lambertian sun light, haze and sky.

Colours, texture scales, the sky and the light come from the world's
:class:`~vsvio.sim.style.Style`. Every texture is a function of the surface point (world
coordinates, or an object's own face coordinates), so that features move exactly with the
geometry; see :mod:`vsvio.sim.texture`.
"""

from __future__ import annotations

import numpy as np

import vsvio.sim.texture as tx
from vsvio.sim.road import KERB, PAVEMENT_END
from vsvio.sim.world import Kind, World

CLOUD_HEIGHT = 600.0  # m above the camera's world origin
SKY = -1
GROUND = -2


class Shader:
    """Colours the pixels of one world.

    Args:
        world: the scene.
        focal: the camera's focal length in pixels (sets the pixel footprint).
        haze_distance: distance at which haze covers 63 % of a surface (m), before the
            sky's ``haze_scale``.
    """

    def __init__(self, world: World, focal: float, haze_distance: float) -> None:
        self.world = world
        self.focal = float(focal)
        style = world.style
        self.materials = style.materials
        self.sky = style.sky
        self.haze_distance = float(haze_distance) * style.sky.haze_scale
        self.horizon = np.array(style.sky.horizon)
        self.zenith = np.array(style.sky.zenith)
        self.ambient = np.array(style.light.ambient)
        self.sun = np.array(style.light.sun)

    def shade(
        self,
        origin: np.ndarray,
        rays: np.ndarray,
        depth: np.ndarray,
        label: np.ndarray,
        face: np.ndarray,
    ) -> np.ndarray:
        """Colour of every pixel from the cast: ``(H, W, 3)`` linear values in about [0, 1].

        Args:
            origin: ``(3,)`` camera centre (world, m).
            rays: ``(H, W, 3)`` world ray directions (camera z component 1).
            depth: ``(H, W)`` ray parameter of the hit (= z-depth, m).
            label: ``(H, W)`` :data:`SKY`, :data:`GROUND` or an object index (boxes first,
                then spheres).
            face: ``(H, W)`` box face codes (see ``Renderer._hit_boxes``).
        """
        world = self.world
        height, width = label.shape
        d = rays.reshape(-1, 3)
        lab = label.reshape(-1)
        z = depth.reshape(-1)
        out = np.empty((len(lab), 3))
        unit = d / np.linalg.norm(d, axis=1, keepdims=True)

        sky = np.flatnonzero(lab == SKY)
        out[sky] = self._sky(origin, unit[sky])

        ground = np.flatnonzero(lab == GROUND)
        if ground.size:
            p = origin + z[ground, None] * d[ground]
            g = world.ground.gradient(p[:, :2])
            normal = np.column_stack([-g, np.ones(len(g))])
            normal /= np.linalg.norm(normal, axis=1, keepdims=True)
            fp = self._footprint(z[ground], unit[ground], normal)
            out[ground] = self._ground_albedo(p, fp) * self._light(normal)

        n_boxes = len(world.box_kind)
        boxes = np.flatnonzero((lab >= 0) & (lab < n_boxes))
        if boxes.size:
            out[boxes] = self._shade_boxes(
                origin, d[boxes], unit[boxes], z[boxes], lab[boxes], face.reshape(-1)[boxes]
            )
        spheres = np.flatnonzero(lab >= n_boxes)
        if spheres.size:
            idx = lab[spheres] - n_boxes
            p = origin + z[spheres, None] * d[spheres]
            normal = (p - world.sphere_centre[idx]) / world.sphere_radius[idx, None]
            fp = self._footprint(z[spheres], unit[spheres], normal)
            m = self.materials
            leaves = tx.fbm(
                p[:, 0] + 0.6 * p[:, 2],
                p[:, 1] - 0.8 * p[:, 2],
                fp,
                m.leaf_scale,
                5,
                world.seed + 11,
                gain=0.75,
            )
            albedo = world.sphere_colour[idx] * (m.leaf_base + m.leaf_contrast * leaves)[:, None]
            out[spheres] = albedo * self._light(normal)

        hit = np.flatnonzero(lab != SKY)
        if hit.size:
            distance = z[hit] * np.linalg.norm(d[hit], axis=1)
            haze = np.exp(-distance / self.haze_distance)[:, None]
            out[hit] = out[hit] * haze + self.horizon * (1.0 - haze)
        return out.reshape(height, width, 3)

    def _footprint(self, z: np.ndarray, unit: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Size (m) of one pixel on the surface: grows with depth and grazing incidence."""
        cos = np.abs(np.sum(unit * normal, axis=1))
        return z / self.focal / np.maximum(cos, 0.15)

    def _light(self, normal: np.ndarray) -> np.ndarray:
        """``(n, 3)`` RGB light on surfaces of ``(n, 3)`` normals: ambient plus Lambertian sun."""
        return self.ambient + self.sun * np.clip(normal @ self.world.sun, 0.0, 1.0)[:, None]

    def _sky(self, origin: np.ndarray, unit: np.ndarray) -> np.ndarray:
        elevation = np.clip(unit[:, 2], -1.0, 1.0)
        blend = np.clip(elevation * 3.0, 0.0, 1.0)[:, None]
        colour = self.horizon * (1.0 - blend) + self.zenith * blend
        up = unit[:, 2] > 0.02
        if up.any():
            # Clouds live on a fixed world plane, so they move correctly with the camera.
            t = (CLOUD_HEIGHT - origin[2]) / unit[up, 2]
            xy = origin[:2] + t[:, None] * unit[up, :2]
            fp = t * 0.004
            sky = self.sky
            cloud = tx.fbm(xy[:, 0], xy[:, 1], fp, sky.cloud_scale, 5, self.world.seed + 3)
            cover = np.clip((cloud - sky.cloud_threshold) * 3.0, 0.0, 1.0)[:, None]
            fade = np.clip(unit[up, 2] * 8.0, 0.0, 1.0)[:, None]
            colour[up] = colour[up] * (1 - cover * fade) + sky.cloud_brightness * cover * fade
        return colour

    def _ground_albedo(self, p: np.ndarray, fp: np.ndarray) -> np.ndarray:
        """Road (asphalt, lane lines), pavement (tiles) and open ground, blended at the kerbs.

        Each material is evaluated only where it shows, which halves the shading time.
        """
        seed = self.world.seed
        m = self.materials
        s, lat = self.world.road.locate(p[:, :2])
        alat = np.abs(lat)
        x, y = p[:, 0], p[:, 1]
        soft = np.maximum(fp, 0.05)
        to_pave = np.clip((alat - KERB) / soft + 0.5, 0.0, 1.0)
        to_grass = np.clip((alat - PAVEMENT_END) / soft + 0.5, 0.0, 1.0)
        colour = np.zeros((len(p), 3))

        road = np.flatnonzero((to_pave < 1) & (to_grass < 1))
        if road.size:
            r_lat, r_fp = lat[road], fp[road]
            grain = tx.fbm(x[road], y[road], r_fp, m.asphalt_scale, 7, seed + 1)
            asphalt = m.asphalt_base + m.asphalt_contrast * grain
            half = 0.5 * m.dash_length
            dashes = tx.band(r_lat, 0.075, r_fp) * tx.band(
                np.mod(s[road], m.dash_period) - half, half, r_fp
            )
            if m.edge_lines:
                dashes = dashes + tx.band(alat[road] - 3.45, 0.07, r_fp)
            asphalt = asphalt + (m.marking - asphalt) * np.clip(dashes, 0.0, 1.0)
            weight = ((1 - to_pave[road]) * (1 - to_grass[road]))[:, None]
            colour[road] += weight * asphalt[:, None] * np.array(m.asphalt_tint)

        pave = np.flatnonzero((to_pave > 0) & (to_grass < 1))
        if pave.size:
            p_fp = fp[pave]
            tile = m.pavement_tile
            tiles = 1.0 - 0.35 * np.maximum(
                tx.grid_lines(s[pave], tile, 0.03, p_fp), tx.grid_lines(lat[pave], tile, 0.03, p_fp)
            )
            grain = tx.fbm(x[pave], y[pave], p_fp, m.pavement_scale, 5, seed + 2)
            value = (m.pavement_base + m.pavement_contrast * grain) * tiles
            weight = (to_pave[pave] * (1 - to_grass[pave]))[:, None]
            colour[pave] += weight * value[:, None] * np.array(m.pavement_tint)

        grass = np.flatnonzero(to_grass > 0)
        if grass.size:
            g_x, g_y, g_fp = x[grass], y[grass], fp[grass]
            mix = tx.fbm(g_x, g_y, g_fp, m.grass_mix_scale, 3, seed + 4)[:, None]
            grain = tx.fbm(g_x, g_y, g_fp, m.grass_scale, 6, seed + 5, gain=0.7)
            detail = (m.grass_base + m.grass_contrast * grain)[:, None]
            rgb = np.array(m.grass) * (1 - mix) + np.array(m.soil) * mix
            colour[grass] += to_grass[grass, None] * rgb * detail
        return colour

    def _shade_boxes(
        self,
        origin: np.ndarray,
        d: np.ndarray,
        unit: np.ndarray,
        z: np.ndarray,
        idx: np.ndarray,
        face: np.ndarray,
    ) -> np.ndarray:
        world = self.world
        p = origin + z[:, None] * d
        yaw = world.box_yaw[idx]
        c, s = np.cos(yaw), np.sin(yaw)
        rel = p[:, :2] - world.box_centre[idx]
        lx = c * rel[:, 0] + s * rel[:, 1]
        ly = -s * rel[:, 0] + c * rel[:, 1]
        axis = face // 2
        sign = np.where(face % 2 == 1, -1.0, 1.0)  # outward normal opposes the ray
        local_n = np.zeros((len(idx), 3))
        local_n[np.arange(len(idx)), axis] = sign
        normal = np.column_stack(
            [
                c * local_n[:, 0] - s * local_n[:, 1],
                s * local_n[:, 0] + c * local_n[:, 1],
                local_n[:, 2],
            ]
        )
        fp = self._footprint(z, unit, normal)
        # Surface coordinates: along the face and up it; the roof uses the footprint plane.
        # Each object gets its own stretch of texture plane by an offset of 1000 m per index.
        offset = 1000.0 * idx
        u = np.where(axis == 0, ly, lx) + offset
        height = p[:, 2] - world.box_z[idx, 0]
        v = np.where(axis == 2, ly, height)
        kind = world.box_kind[idx]
        base = world.box_colour[idx]
        seed = world.seed
        m = self.materials
        grain = tx.fbm(u, v, fp, m.facade_scale, 6, seed + 6)
        albedo = base * (m.facade_base + m.facade_contrast * grain)[:, None]

        building = (kind == Kind.BUILDING) & (axis != 2)
        if building.any():
            b = np.flatnonzero(building)
            period = 2.8 + 1.6 * ((idx[b] * 0.6180339887) % 1.0)
            floor = m.floor_height
            fu = np.mod(u[b], period) - 0.5 * period
            fv = np.mod(v[b], floor) - 0.55 * floor
            win = tx.band(fu, m.window_width * period, fp[b]) * tx.band(
                fv, m.window_height * floor, fp[b]
            )
            win *= np.clip(period / (3.0 * fp[b]), 0.0, 1.0) * (v[b] > 1.2)
            glass = 0.12 + 0.25 * tx.fbm(u[b] * 0.5, v[b], fp[b], 4.0, 3, seed + 7)
            albedo[b] = (
                albedo[b] * (1 - win[:, None]) + (glass[:, None] * list(m.glass)) * win[:, None]
            )
        roof = (kind == Kind.BUILDING) & (axis == 2)
        albedo[roof] *= m.roof
        car = np.flatnonzero(kind == Kind.CAR)
        if car.size:
            rise = height[car] - 0.3  # the box starts 0.3 m below the ground
            tyres = np.clip(0.45 - rise, 0.0, 1.0) * 2.0
            glass = (rise > 0.95) & (rise < 1.35) & (axis[car] != 2)
            shade = np.where(glass, 0.15, 1.0) * (1.0 - 0.8 * np.clip(tyres, 0.0, 1.0))
            albedo[car] = albedo[car] * shade[:, None]
        return albedo * self._light(normal)
