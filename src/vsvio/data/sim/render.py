"""Vectorised ray casting of a :class:`~vsvio.data.sim.world.World` through a pinhole camera.

One frame: rays of all pixels (camera z component 1, so the ray parameter *is* the z-depth)
are cast against the ground height field by Newton iterations, then against the objects near
the camera. Objects are culled with a k-d tree, projected to a pixel rectangle and tested
only on the rays inside it, front to back, skipping any object already hidden behind what
is drawn there. Shading is Lambertian under a sun, with world-coordinate textures
(:mod:`vsvio.data.sim.texture`), distance haze and a sky with clouds on a fixed world plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from vsvio.data.sim import texture as tx
from vsvio.data.sim.world import KERB, PAVEMENT_END, Kind, World

NEAR = 0.1  # m, nearest z-depth drawn
CLOUD_HEIGHT = 600.0  # m above the camera's world origin
SKY = -1
GROUND = -2
DEPTH_BANDS = (0.0, 8.0, 20.0, 45.0, np.inf)  # m, object passes from near to far
_HORIZON = np.array([0.78, 0.82, 0.86])
_ZENITH = np.array([0.33, 0.5, 0.82])


@dataclass(frozen=True)
class RenderOptions:
    """What a frame looks like beyond its geometry.

    Attributes:
        max_depth: farthest z-depth drawn (m); the ground beyond is sky.
        cull_radius: objects farther than this from the camera are not tested (m).
        haze_distance: distance at which haze has covered 63 % of a surface (m).
    """

    max_depth: float = 600.0
    cull_radius: float = 220.0
    haze_distance: float = 150.0


class Renderer:
    """Renders RGB and depth images of one world with one camera matrix.

    Args:
        world: the scene.
        camera_matrix: ``(3, 3)`` intrinsics (pixel centres at integer coordinates).
        resolution: ``(H, W)`` pixels.
        options: rendering options.
    """

    def __init__(
        self,
        world: World,
        camera_matrix: np.ndarray,
        resolution: tuple[int, int],
        options: RenderOptions | None = None,
    ) -> None:
        self.world = world
        self.k = np.asarray(camera_matrix, dtype=np.float64)
        self.height, self.width = (int(v) for v in resolution)
        self.options = options or RenderOptions()
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        pixels = np.stack([u, v, np.ones_like(u)], axis=-1)
        self.rays_cam = pixels @ np.linalg.inv(self.k).T  # (H, W, 3), z = 1
        self.focal = float(np.sqrt(self.k[0, 0] * self.k[1, 1]))
        self.box_tree = cKDTree(world.box_middle) if len(world.box_kind) else None
        self.sphere_tree = cKDTree(world.sphere_centre) if len(world.sphere_radius) else None
        self._box_radius = world.box_radius

    def render(
        self,
        camera_pose: np.ndarray,
        exposure: float = 1.0,
        noise_sigma: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render one frame.

        Args:
            camera_pose: ``(4, 4)`` ``T_world_cam`` (camera x right, y down, z forward).
            exposure: brightness gain (1 = nominal).
            noise_sigma: Gaussian sensor noise, in 8-bit digital numbers.
            rng: generator for the sensor noise (needed when ``noise_sigma > 0``).

        Returns:
            ``(rgb (H, W, 3) uint8, depth (H, W) float32)``; depth is the camera z in metres,
            0 where the ray meets the sky.
        """
        pose = np.asarray(camera_pose, dtype=np.float64)
        rot, origin = pose[:3, :3], pose[:3, 3]
        rays = self.rays_cam @ rot.T  # (H, W, 3) world directions
        depth = np.full((self.height, self.width), np.inf)
        label = np.full((self.height, self.width), SKY, dtype=np.int64)
        face = np.zeros((self.height, self.width), dtype=np.int64)

        self._cast_ground(origin, rays, depth, label)
        self._cast_objects(rot, origin, rays, depth, label, face)
        colour = self._shade(origin, rays, depth, label, face)

        colour *= exposure
        image = colour * 255.0
        if noise_sigma > 0:
            if rng is None:
                raise ValueError("noise_sigma > 0 needs an rng")
            image += noise_sigma * rng.standard_normal(image.shape)
        rgb = np.clip(np.rint(image), 0, 255).astype(np.uint8)
        out_depth = np.where(label == SKY, 0.0, depth).astype(np.float32)
        return rgb, out_depth

    # -- geometry ---------------------------------------------------------------------------

    def _cast_ground(
        self, origin: np.ndarray, rays: np.ndarray, depth: np.ndarray, label: np.ndarray
    ) -> None:
        ground = self.world.ground
        d = rays.reshape(-1, 3)
        h0 = float(ground.height(origin[None, :2])[0])
        g0 = ground.gradient(origin[None, :2])[0]
        # First guess: the tangent plane of the ground below the camera.
        denom = d[:, :2] @ g0 - d[:, 2]
        candidates = np.flatnonzero(denom > 1e-4)
        if candidates.size == 0:
            return
        dc = d[candidates]
        t = (origin[2] - h0) / denom[candidates]
        t = np.clip(t, NEAR, self.options.max_depth * 2.0)
        for _ in range(3):  # Newton on f(t) = z_ray(t) - h(xy_ray(t)); the ground is gentle
            xy = origin[:2] + t[:, None] * dc[:, :2]
            h, g = ground.height_and_gradient(xy)
            f = origin[2] + t * dc[:, 2] - h
            slope = dc[:, 2] - g[:, 0] * dc[:, 0] - g[:, 1] * dc[:, 1]
            t = t - f / np.where(np.abs(slope) > 1e-9, slope, -1e-9)
            t = np.clip(t, NEAR, self.options.max_depth * 2.0)
        xy = origin[:2] + t[:, None] * dc[:, :2]
        residual = np.abs(origin[2] + t * dc[:, 2] - ground.height(xy))
        ok = (residual < 0.01) & (t > NEAR) & (t < self.options.max_depth)
        hit = candidates[ok]
        depth.reshape(-1)[hit] = t[ok]
        label.reshape(-1)[hit] = GROUND

    def _visible(self, tree: cKDTree | None, origin: np.ndarray) -> np.ndarray:
        if tree is None:
            return np.zeros(0, dtype=np.int64)
        return np.asarray(tree.query_ball_point(origin, self.options.cull_radius), dtype=np.int64)

    def _rectangles(
        self, corners: np.ndarray, rot: np.ndarray, origin: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel rectangles ``(n, 4)`` [r0, r1, c0, c1) of ``(n, 8, 3)`` world corner sets."""
        cam = (corners - origin) @ rot  # (n, 8, 3) camera coordinates
        z = cam[..., 2]
        zmin = z.min(axis=1)
        zmax = z.max(axis=1)
        safe = np.maximum(z, NEAR)
        u = self.k[0, 0] * cam[..., 0] / safe + self.k[0, 2]
        v = self.k[1, 1] * cam[..., 1] / safe + self.k[1, 2]
        straddles = zmin < NEAR
        c0 = np.where(straddles, 0, np.floor(u.min(axis=1)))
        c1 = np.where(straddles, self.width, np.ceil(u.max(axis=1)) + 1)
        r0 = np.where(straddles, 0, np.floor(v.min(axis=1)))
        r1 = np.where(straddles, self.height, np.ceil(v.max(axis=1)) + 1)
        rect = np.stack(
            [
                np.clip(r0, 0, self.height),
                np.clip(r1, 0, self.height),
                np.clip(c0, 0, self.width),
                np.clip(c1, 0, self.width),
            ],
            axis=1,
        ).astype(np.int64)
        visible = (zmax > NEAR) & (rect[:, 1] > rect[:, 0]) & (rect[:, 3] > rect[:, 2])
        return rect, np.maximum(zmin, NEAR), visible

    def _cast_objects(
        self,
        rot: np.ndarray,
        origin: np.ndarray,
        rays: np.ndarray,
        depth: np.ndarray,
        label: np.ndarray,
        face: np.ndarray,
    ) -> None:
        """Intersect the rays with every nearby object and keep the nearest hits.

        Each object is tested only on the pixels of its projected rectangle; all
        (pixel, object) pairs of a frame are tested in one vectorised pass, which is much
        faster in numpy than a loop over objects, and a scatter-min resolves the z-buffer.
        """
        world = self.world
        n_boxes = len(world.box_kind)
        flat_depth = depth.reshape(-1)
        flat_rays = rays.reshape(-1, 3)

        rects, zmins, indices = [], [], []
        boxes = self._visible(self.box_tree, origin)
        if boxes.size:
            c, s = np.cos(world.box_yaw[boxes]), np.sin(world.box_yaw[boxes])
            hx, hy = world.box_half[boxes, 0], world.box_half[boxes, 1]
            signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (0, 1)])
            lx = signs[None, :, 0] * hx[:, None]
            ly = signs[None, :, 1] * hy[:, None]
            corners = np.stack(
                [
                    world.box_centre[boxes, 0, None] + c[:, None] * lx - s[:, None] * ly,
                    world.box_centre[boxes, 1, None] + s[:, None] * lx + c[:, None] * ly,
                    world.box_z[boxes][np.arange(len(boxes))[:, None], signs[None, :, 2]],
                ],
                axis=-1,
            )
            rect, zmin, ok = self._rectangles(corners, rot, origin)
            rects.append(rect[ok])
            zmins.append(zmin[ok])
            indices.append(boxes[ok])
        spheres = self._visible(self.sphere_tree, origin)
        if spheres.size:
            centre = world.sphere_centre[spheres]
            radius = world.sphere_radius[spheres]
            cube = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
            corners = centre[:, None, :] + cube[None] * radius[:, None, None]
            rect, zmin, ok = self._rectangles(corners, rot, origin)
            rects.append(rect[ok])
            zmins.append(zmin[ok])
            indices.append(n_boxes + spheres[ok])
        if not rects:
            return
        rect = np.concatenate(rects)
        zmin = np.concatenate(zmins)
        index = np.concatenate(indices)
        # Near objects first: what they cover is then skipped by the farther ones with a
        # cheap depth comparison before the full intersection test.
        for lo, hi in zip(DEPTH_BANDS[:-1], DEPTH_BANDS[1:], strict=True):
            band = np.flatnonzero((zmin >= lo) & (zmin < hi))
            if band.size == 0:
                continue
            obj, pix = self._pairs(rect[band])
            keep = zmin[band][obj] < flat_depth[pix]
            obj, pix = band[obj[keep]], pix[keep]
            is_box = index[obj] < n_boxes
            for selected, boxes_here in (
                (np.flatnonzero(is_box), True),
                (np.flatnonzero(~is_box), False),
            ):
                if selected.size == 0:
                    continue
                which = index[obj[selected]]
                where = pix[selected]
                if boxes_here:
                    t, code = self._hit_boxes(which, origin, flat_rays[where])
                else:
                    t = self._hit_spheres(which - n_boxes, origin, flat_rays[where])
                    code = None
                self._scatter(
                    t, where, which, code, flat_depth, label.reshape(-1), face.reshape(-1)
                )

    def _pairs(self, rect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All (object, flat pixel) pairs covered by ``(n, 4)`` rectangles [r0, r1, c0, c1)."""
        heights = rect[:, 1] - rect[:, 0]
        widths = rect[:, 3] - rect[:, 2]
        areas = heights * widths
        obj = np.repeat(np.arange(len(rect)), areas)
        start = np.cumsum(areas) - areas
        offset = np.arange(int(areas.sum())) - start[obj]
        row = rect[obj, 0] + offset // widths[obj]
        col = rect[obj, 2] + offset % widths[obj]
        return obj, row * self.width + col

    @staticmethod
    def _scatter(
        t: np.ndarray,
        pix: np.ndarray,
        index: np.ndarray,
        code: np.ndarray | None,
        depth: np.ndarray,
        label: np.ndarray,
        face: np.ndarray,
    ) -> None:
        """z-buffer update: for each pixel keep the nearest of its hits and the current depth."""
        closer = t < depth[pix]
        if not closer.any():
            return
        t, pix, index = t[closer], pix[closer], index[closer]
        np.minimum.at(depth, pix, t)
        won = t == depth[pix]  # exact ties (shared faces) keep whichever is written last
        label[pix[won]] = index[won]
        if code is not None:
            face[pix[won]] = code[closer][won]

    def _hit_boxes(
        self, index: np.ndarray, origin: np.ndarray, rays: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Slab tests of rays ``(n, 3)`` against boxes ``index (n,)`` in each box's frame.

        Returns:
            z-depths ``(n,)`` (inf = miss) and the entry face code ``2·axis + (d_axis > 0)``:
            the face whose outward normal is ``−sign(d_axis)`` along local ``axis``
            (0 = x, 1 = y, 2 = z).
        """
        world = self.world
        # Per-object terms once, then cheap gathers per pair (index repeats a lot). The pairs
        # come grouped by object (see _pairs), so runs give the unique objects without a sort.
        starts = np.flatnonzero(np.concatenate([[True], index[1:] != index[:-1]]))
        objects = index[starts]
        inverse = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(index))))
        yaw = world.box_yaw[objects]
        c, s = np.cos(yaw), np.sin(yaw)
        rel = origin[:2] - world.box_centre[objects]
        half = world.box_half[objects]
        # Slab planes relative to the ray origin, in the box frame: (lo - o, hi - o) per axis.
        ox = c * rel[:, 0] + s * rel[:, 1]
        oy = -s * rel[:, 0] + c * rel[:, 1]
        planes = np.stack(
            [
                -half[:, 0] - ox,
                half[:, 0] - ox,
                -half[:, 1] - oy,
                half[:, 1] - oy,
                world.box_z[objects, 0] - origin[2],
                world.box_z[objects, 1] - origin[2],
            ],
            axis=1,
        ).astype(np.float32)[inverse]
        cp = c.astype(np.float32)[inverse]
        sp = s.astype(np.float32)[inverse]
        r = rays.astype(np.float32)
        d = (cp * r[:, 0] + sp * r[:, 1], cp * r[:, 1] - sp * r[:, 0], r[:, 2])
        n = len(index)
        t_near = np.full(n, -np.inf, dtype=np.float32)
        t_far = np.full(n, np.inf, dtype=np.float32)
        code = np.zeros(n, dtype=np.int64)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for axis in range(3):
                inv = np.float32(1.0) / d[axis]
                t1 = planes[:, 2 * axis] * inv
                t2 = planes[:, 2 * axis + 1] * inv
                enter = np.minimum(t1, t2)
                better = enter > t_near
                t_near = np.where(better, enter, t_near)
                code[better] = 2 * axis + (d[axis][better] > 0)
                t_far = np.minimum(t_far, np.maximum(t1, t2))
        hit = (t_near <= t_far) & (t_near > NEAR)
        return np.where(hit, t_near.astype(np.float64), np.inf), code

    def _hit_spheres(self, index: np.ndarray, origin: np.ndarray, rays: np.ndarray) -> np.ndarray:
        oc = origin - self.world.sphere_centre[index]
        radius = self.world.sphere_radius[index]
        a = np.einsum("ij,ij->i", rays, rays)
        b = np.einsum("ij,ij->i", rays, oc)
        disc = b * b - a * (np.einsum("ij,ij->i", oc, oc) - radius * radius)
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        return np.where((disc > 0) & (t > NEAR), t, np.inf)

    # -- shading ----------------------------------------------------------------------------

    def _shade(
        self,
        origin: np.ndarray,
        rays: np.ndarray,
        depth: np.ndarray,
        label: np.ndarray,
        face: np.ndarray,
    ) -> np.ndarray:
        world = self.world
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
            out[ground] = self._ground_albedo(p, fp) * self._light(normal)[:, None]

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
            leaves = tx.fbm(
                p[:, 0] + 0.6 * p[:, 2],
                p[:, 1] - 0.8 * p[:, 2],
                fp,
                1.6,
                5,
                world.seed + 11,
                gain=0.75,
            )
            albedo = world.sphere_colour[idx] * (0.35 + 1.3 * leaves)[:, None]
            out[spheres] = albedo * self._light(normal)[:, None]

        hit = np.flatnonzero(lab != SKY)
        if hit.size:
            distance = z[hit] * np.linalg.norm(d[hit], axis=1)
            haze = np.exp(-distance / self.options.haze_distance)[:, None]
            out[hit] = out[hit] * haze + _HORIZON * (1.0 - haze)
        return out.reshape(self.height, self.width, 3)

    def _footprint(self, z: np.ndarray, unit: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Size (m) of one pixel on the surface: grows with depth and grazing incidence."""
        cos = np.abs(np.sum(unit * normal, axis=1))
        return z / self.focal / np.maximum(cos, 0.15)

    def _light(self, normal: np.ndarray) -> np.ndarray:
        return 0.45 + 0.55 * np.clip(normal @ self.world.sun, 0.0, 1.0)

    def _sky(self, origin: np.ndarray, unit: np.ndarray) -> np.ndarray:
        elevation = np.clip(unit[:, 2], -1.0, 1.0)
        blend = np.clip(elevation * 3.0, 0.0, 1.0)[:, None]
        colour = _HORIZON * (1.0 - blend) + _ZENITH * blend
        up = unit[:, 2] > 0.02
        if up.any():
            # Clouds live on a fixed world plane, so they move correctly with the camera.
            t = (CLOUD_HEIGHT - origin[2]) / unit[up, 2]
            xy = origin[:2] + t[:, None] * unit[up, :2]
            fp = t * 0.004
            cloud = tx.fbm(xy[:, 0], xy[:, 1], fp, 400.0, 5, self.world.seed + 3)
            cover = np.clip((cloud - 0.5) * 3.0, 0.0, 1.0)[:, None]
            fade = np.clip(unit[up, 2] * 8.0, 0.0, 1.0)[:, None]
            colour[up] = colour[up] * (1 - cover * fade) + 0.95 * cover * fade
        return colour

    def _ground_albedo(self, p: np.ndarray, fp: np.ndarray) -> np.ndarray:
        """Road (asphalt, lane lines), pavement (tiles) and open ground, blended at the kerbs.

        Each material is evaluated only where it shows, which halves the shading time.
        """
        seed = self.world.seed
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
            asphalt = 0.2 + 0.2 * tx.fbm(x[road], y[road], r_fp, 3.0, 7, seed + 1)
            dashes = tx.band(r_lat, 0.075, r_fp) * tx.band(np.mod(s[road], 9.0) - 1.5, 1.5, r_fp)
            edges = tx.band(alat[road] - 3.45, 0.07, r_fp)
            asphalt = asphalt + (0.85 - asphalt) * np.clip(dashes + edges, 0.0, 1.0)
            weight = ((1 - to_pave[road]) * (1 - to_grass[road]))[:, None]
            colour[road] += weight * asphalt[:, None] * np.array([1.0, 1.0, 1.02])

        pave = np.flatnonzero((to_pave > 0) & (to_grass < 1))
        if pave.size:
            p_fp = fp[pave]
            tiles = 1.0 - 0.35 * np.maximum(
                tx.grid_lines(s[pave], 0.9, 0.03, p_fp), tx.grid_lines(lat[pave], 0.9, 0.03, p_fp)
            )
            value = (0.42 + 0.25 * tx.fbm(x[pave], y[pave], p_fp, 1.5, 5, seed + 2)) * tiles
            weight = (to_pave[pave] * (1 - to_grass[pave]))[:, None]
            colour[pave] += weight * value[:, None] * np.array([1.0, 0.97, 0.92])

        grass = np.flatnonzero(to_grass > 0)
        if grass.size:
            g_x, g_y, g_fp = x[grass], y[grass], fp[grass]
            mix = tx.fbm(g_x, g_y, g_fp, 25.0, 3, seed + 4)[:, None]
            detail = (0.55 + 0.9 * tx.fbm(g_x, g_y, g_fp, 2.0, 6, seed + 5, gain=0.7))[:, None]
            rgb = np.array([0.22, 0.38, 0.13]) * (1 - mix) + np.array([0.45, 0.38, 0.27]) * mix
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
        albedo = base * (0.75 + 0.5 * tx.fbm(u, v, fp, 2.0, 6, seed + 6))[:, None]

        building = (kind == Kind.BUILDING) & (axis != 2)
        if building.any():
            b = np.flatnonzero(building)
            period = 2.8 + 1.6 * ((idx[b] * 0.6180339887) % 1.0)
            floor = 3.2
            fu = np.mod(u[b], period) - 0.5 * period
            fv = np.mod(v[b], floor) - 0.55 * floor
            win = tx.band(fu, 0.28 * period, fp[b]) * tx.band(fv, 0.25 * floor, fp[b])
            win *= np.clip(period / (3.0 * fp[b]), 0.0, 1.0) * (v[b] > 1.2)
            glass = 0.12 + 0.25 * tx.fbm(u[b] * 0.5, v[b], fp[b], 4.0, 3, seed + 7)
            albedo[b] = (
                albedo[b] * (1 - win[:, None]) + (glass[:, None] * [0.8, 0.9, 1.0]) * win[:, None]
            )
        roof = (kind == Kind.BUILDING) & (axis == 2)
        albedo[roof] *= 0.5
        car = np.flatnonzero(kind == Kind.CAR)
        if car.size:
            rise = height[car] - 0.3  # the box starts 0.3 m below the ground
            tyres = np.clip(0.45 - rise, 0.0, 1.0) * 2.0
            glass = (rise > 0.95) & (rise < 1.35) & (axis[car] != 2)
            shade = np.where(glass, 0.15, 1.0) * (1.0 - 0.8 * np.clip(tyres, 0.0, 1.0))
            albedo[car] = albedo[car] * shade[:, None]
        return albedo * self._light(normal)[:, None]
