"""What differs between simulated worlds: layout, materials, sky, light, camera and motion.

A learned encoder memorises whatever never changes between its training worlds: the one
asphalt grey, the one sky, the one sun height, the one speed profile. So every sequence draws
a :class:`Style` from its own seed (:func:`vsvio.sim.diversity.draw_style`), and
``sim.yaml`` records it (:meth:`Style.describe`; :meth:`Style.from_dict` reads it back).
``Style()`` is the nominal look, the simulator's fixed look before these draws existed: with
it (``--no-diversity``) a seed gives the same drive, world and images as then.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

Colour = tuple[float, float, float]


@dataclass(frozen=True)
class Layout:
    """How densely the roadside is built and planted.

    Attributes:
        building_skip_near: probability that a plot of the row along the pavement stays empty.
        building_skip_far: the same for the second row, 30 m and more from the road.
        open_lot: probability of a wide gap (15–40 m) after a near-row plot.
        building_gap_scale: factor on the gaps between buildings.
        building_height_scale: factor on building heights.
        tree_probability: probability that a roadside tree slot holds a tree.
        tree_spacing_scale: factor on the distance between tree slots.
        canopy_scale: factor on canopy radii.
        pole_spacing_scale: factor on the distance between lamp posts.
        car_spacing_scale: factor on the distance between parked cars.
        bushes_per_100m: low shrubs on the verge beyond the pavement, per 100 m and side.
        field_trees_per_100m: trees in the open land 12–80 m from the road, per 100 m and side.
    """

    building_skip_near: float = 0.12
    building_skip_far: float = 0.35
    open_lot: float = 0.15
    building_gap_scale: float = 1.0
    building_height_scale: float = 1.0
    tree_probability: float = 0.6
    tree_spacing_scale: float = 1.0
    canopy_scale: float = 1.0
    pole_spacing_scale: float = 1.0
    car_spacing_scale: float = 1.0
    bushes_per_100m: float = 0.0
    field_trees_per_100m: float = 0.0


@dataclass(frozen=True)
class Materials:
    """Colours (linear RGB albedo in [0, 1]) and texture parameters of every surface.

    ``*_scale`` is a texture's coarsest feature size (m); ``*_base + *_contrast·noise`` (noise
    in [0, 1]) is a texture's brightness factor. An empty ``building_palette`` keeps the
    nominal grey tones with a small tint; otherwise each building takes one of its colours.
    """

    building_palette: tuple[Colour, ...] = ()
    building_tint: float = 0.12
    facade_base: float = 0.75
    facade_contrast: float = 0.5
    facade_scale: float = 2.0
    floor_height: float = 3.2
    window_width: float = 0.28
    window_height: float = 0.25
    glass: Colour = (0.8, 0.9, 1.0)
    roof: float = 0.5
    asphalt_base: float = 0.2
    asphalt_contrast: float = 0.2
    asphalt_scale: float = 3.0
    asphalt_tint: Colour = (1.0, 1.0, 1.02)
    marking: float = 0.85
    dash_period: float = 9.0
    dash_length: float = 3.0
    edge_lines: bool = True
    pavement_base: float = 0.42
    pavement_contrast: float = 0.25
    pavement_scale: float = 1.5
    pavement_tile: float = 0.9
    pavement_tint: Colour = (1.0, 0.97, 0.92)
    grass: Colour = (0.22, 0.38, 0.13)
    soil: Colour = (0.45, 0.38, 0.27)
    grass_mix_scale: float = 25.0
    grass_base: float = 0.55
    grass_contrast: float = 0.9
    grass_scale: float = 2.0
    foliage: Colour = (0.2, 0.45, 0.15)
    leaf_base: float = 0.35
    leaf_contrast: float = 1.3
    leaf_scale: float = 1.6
    trunk: Colour = (0.35, 0.25, 0.15)


@dataclass(frozen=True)
class Sky:
    """Sky colours, clouds and haze.

    Attributes:
        horizon: sky radiance (RGB, 1 = white at the nominal exposure) at the horizon, also
            the colour of the haze.
        zenith: sky radiance overhead.
        cloud_threshold: noise level above which clouds form (lower: more cloud).
        cloud_scale: largest cloud size (m, on a plane 600 m up).
        cloud_brightness: cloud radiance (as the sky colours).
        haze_scale: factor on the render options' haze distance.
    """

    horizon: Colour = (0.78, 0.82, 0.86)
    zenith: Colour = (0.33, 0.5, 0.82)
    cloud_threshold: float = 0.5
    cloud_scale: float = 400.0
    cloud_brightness: float = 0.95
    haze_scale: float = 1.0


@dataclass(frozen=True)
class Light:
    """Sun and ambient light.

    Attributes:
        sun_azimuth_deg, sun_elevation_deg: the sun's direction; ``None`` draws it with the
            world's layout (nominal: azimuth 0–360°, elevation 30–60°).
        sun: RGB light on a surface facing the sun (added to the ambient light).
        ambient: RGB light on every surface (sky light; there are no cast shadows).
    """

    sun_azimuth_deg: float | None = None
    sun_elevation_deg: float | None = None
    sun: Colour = (0.55, 0.55, 0.55)
    ambient: Colour = (0.45, 0.45, 0.45)


@dataclass(frozen=True)
class Camera:
    """Photometric camera model (the geometry, intrinsics and extrinsics, stays fixed).

    Attributes:
        exposure: base gain of the sequence.
        exposure_spread: standard deviation of the log-exposure drift (with noise on).
        exposure_correlation: per-frame correlation of that drift (AR(1)).
        read_noise_dn: Gaussian read noise, 8-bit digital numbers (with noise on).
        shot_noise: signal-dependent noise variance, DN² per DN of signal (with noise on).
        blur_mrad: Gaussian lens blur, standard deviation in milliradians (so the same at
            every resolution).
        vignetting: darkening at the image corners (0 = none, 0.3 = 30 %), quadratic in
            the distance from the centre.
        white_balance: RGB gains.
        gamma: response ``I = E^(1/gamma)``.
    """

    exposure: float = 1.0
    exposure_spread: float = 0.12
    exposure_correlation: float = 0.95
    read_noise_dn: float = 2.0
    shot_noise: float = 0.0
    blur_mrad: float = 0.0
    vignetting: float = 0.0
    white_balance: Colour = (1.0, 1.0, 1.0)
    gamma: float = 1.0

    def noiseless(self) -> Camera:
        """This camera without sensor noise, exposure drift and vignetting: what stays is the
        same for every pixel and frame, so brightness constancy holds exactly."""
        return dataclasses.replace(
            self, exposure_spread=0.0, read_noise_dn=0.0, shot_noise=0.0, vignetting=0.0
        )


@dataclass(frozen=True)
class Motion:
    """How a random drive is planned (see :func:`vsvio.sim.drives.plan_drive`).

    Ranges are ``(low, high)``, drawn uniformly for every manoeuvre; speeds in m/s,
    accelerations in m/s², durations in s, radii in m.

    Attributes:
        start_standing: probability that the drive starts at rest.
        start_speed: speed of a drive that starts moving.
        restart_speed: speed reached when pulling away from a stop.
        speed_range: targets of a speed change.
        manoeuvres: probabilities of cruise, speed change, stop and turn.
        cruise_s: duration of a cruise.
        curve_share: fraction of cruises along a gentle curve.
        curve_radius: radius of a gentle curve.
        accel, brake: peak acceleration and deceleration.
        stop_s: time standing at a stop.
        turn_speed: speed through a turn.
        turn_radius: radius of a turn (the yaw rate stays at most 0.7 rad/s).
        turn_angle_deg: heading change of a turn.
        max_grade: steepest road grade (rise per metre).
    """

    start_standing: float = 0.3
    start_speed: tuple[float, float] = (4.0, 12.0)
    restart_speed: tuple[float, float] = (5.0, 12.0)
    speed_range: tuple[float, float] = (3.0, 15.0)
    manoeuvres: tuple[float, float, float, float] = (0.4, 0.3, 0.1, 0.2)
    cruise_s: tuple[float, float] = (2.0, 8.0)
    curve_share: float = 0.5
    curve_radius: tuple[float, float] = (80.0, 400.0)
    accel: tuple[float, float] = (0.8, 2.5)
    brake: tuple[float, float] = (1.0, 3.0)
    stop_s: tuple[float, float] = (1.0, 5.0)
    turn_speed: tuple[float, float] = (3.5, 6.0)
    turn_radius: tuple[float, float] = (8.0, 15.0)
    turn_angle_deg: tuple[float, float] = (90.0, 90.0)
    max_grade: float = 0.04


@dataclass(frozen=True)
class Style:
    """Everything a sequence draws besides its drive and its object placement."""

    layout: Layout = field(default_factory=Layout)
    materials: Materials = field(default_factory=Materials)
    sky: Sky = field(default_factory=Sky)
    light: Light = field(default_factory=Light)
    camera: Camera = field(default_factory=Camera)
    motion: Motion = field(default_factory=Motion)

    def describe(self) -> dict[str, dict[str, Any]]:
        """Plain data for ``sim.yaml`` (floats kept exact, tuples as lists)."""
        return {f.name: _plain(dataclasses.asdict(getattr(self, f.name))) for f in _fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, dict[str, Any] | None]) -> Style:
        """Inverse of :meth:`describe`; a part recorded as ``None`` (the motion of a drive
        along a pose file) reads as nominal."""
        nominal = cls()
        parts = {}
        for f in _fields(cls):
            kind = type(getattr(nominal, f.name))
            values = data.get(f.name) or {}
            parts[f.name] = kind(**{k: _tuples(v) for k, v in values.items()})
        return cls(**parts)


def _fields(obj: object) -> tuple[dataclasses.Field, ...]:
    return dataclasses.fields(obj)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value
