"""Vectorised ray casting of a :class:`~vsvio.sim.world.World` through a pinhole camera.

One frame: rays of all pixels (camera z component 1, so the ray parameter *is* the z-depth)
are cast against the ground height field by Newton iterations, then against the objects near
the camera. Objects are culled with a k-d tree and projected to a pixel rectangle; all
(pixel, object) pairs of a frame are tested in a few vectorised passes, from near to far,
and a pair already hidden behind what is drawn there skips the full test.
:mod:`vsvio.sim.shade` colours the result, and the world's camera style
(:class:`~vsvio.sim.style.Camera`) turns the light into 8-bit pixels: blur, vignetting,
white balance, exposure, response curve and sensor noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from vsvio.sim.shade import GROUND, SKY, Shader
from vsvio.sim.world import World

NEAR = 0.1  # m, nearest z-depth drawn
MIN_BLUR = 0.2  # px: a narrower Gaussian blur would not change an 8-bit image
DEPTH_BANDS = (0.0, 8.0, 20.0, 45.0, np.inf)  # m, object passes from near to far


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
        focal = float(np.sqrt(self.k[0, 0] * self.k[1, 1]))
        self.shader = Shader(world, focal, self.options.haze_distance)
        self.box_tree = cKDTree(world.box_middle) if len(world.box_kind) else None
        self.sphere_tree = cKDTree(world.sphere_centre) if len(world.sphere_radius) else None
        self._box_radius = world.box_radius
        self.camera = world.style.camera
        self._blur = self.camera.blur_mrad * 1e-3 * focal  # px
        self._vignette = None
        if self.camera.vignetting > 0:
            r2 = (u - self.k[0, 2]) ** 2 + (v - self.k[1, 2]) ** 2
            self._vignette = (1.0 - self.camera.vignetting * r2 / r2.max())[..., None]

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
            exposure: brightness gain of this frame (1 = nominal).
            noise_sigma: Gaussian read noise, in 8-bit digital numbers; the camera's shot
                noise is added only when this is positive.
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
        colour = self.shader.shade(origin, rays, depth, label, face)
        colour = self._optics(colour)

        colour *= exposure
        if self.camera.gamma != 1.0:
            colour = np.maximum(colour, 0.0) ** (1.0 / self.camera.gamma)
        image = colour * 255.0
        if noise_sigma > 0:
            if rng is None:
                raise ValueError("noise_sigma > 0 needs an rng")
            sigma = noise_sigma
            if self.camera.shot_noise > 0:
                sigma = np.sqrt(noise_sigma**2 + self.camera.shot_noise * np.maximum(image, 0.0))
            image += sigma * rng.standard_normal(image.shape)
        rgb = np.clip(np.rint(image), 0, 255).astype(np.uint8)
        out_depth = np.where(label == SKY, 0.0, depth).astype(np.float32)
        return rgb, out_depth

    def _optics(self, colour: np.ndarray) -> np.ndarray:
        """Lens blur, vignetting and white balance of ``(H, W, 3)`` linear colour."""
        camera = self.camera
        if self._blur >= MIN_BLUR:
            colour = ndimage.gaussian_filter(colour, (self._blur, self._blur, 0), mode="nearest")
        if self._vignette is not None:
            colour = colour * self._vignette
        if camera.white_balance != (1.0, 1.0, 1.0):
            colour = colour * np.array(camera.white_balance)
        return colour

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
