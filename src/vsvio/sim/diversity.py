"""The ranges every :class:`~vsvio.sim.style.Style` parameter is drawn from.

The draws are coupled where the real world is (an urban world is built up densely, an
overcast sky dims the sun and greys the sky, a low sun is warmer), and the camera's base
exposure compensates the light roughly, as an auto-exposure would, so that no world is nearly
black or white.
"""

from __future__ import annotations

import colorsys

import numpy as np

from vsvio.sim.style import Camera, Colour, Layout, Light, Materials, Motion, Sky, Style

#: Brightness of a surface at 60° to the sun in the nominal light (ambient + sun·cos 60°).
NOMINAL_LEVEL = 0.45 + 0.55 * 0.5


def draw_style(rng: np.random.Generator) -> Style:
    """A random style: each world, light, camera and motion parameter from its own range."""
    urban = float(rng.uniform())  # 0: open country … 1: dense town
    overcast = float(rng.uniform() ** 1.5)
    light = _draw_light(rng, overcast)
    # The sky is as bright as the light it sheds: with the exposure compensating the light,
    # it stays about as bright in the image as in the nominal look (not burnt out white).
    level = float(np.mean(light.ambient) + 0.5 * np.mean(light.sun)) / NOMINAL_LEVEL
    return Style(
        layout=_draw_layout(rng, urban),
        materials=_draw_materials(rng),
        sky=_draw_sky(rng, overcast, light.sun_elevation_deg or 45.0, level),
        light=light,
        camera=_draw_camera(rng, level),
        motion=_draw_motion(rng),
    )


def _draw_layout(rng: np.random.Generator, urban: float) -> Layout:
    rural = 1.0 - urban
    return Layout(
        building_skip_near=_f(0.03 + 0.9 * rural**1.5),
        building_skip_far=_f(0.1 + 0.85 * rural),
        open_lot=_f(0.05 + 0.3 * rural),
        building_gap_scale=_f((0.7 + 0.8 * rural) * np.exp(rng.normal(0.0, 0.3))),
        building_height_scale=_f((0.5 + 1.1 * urban) * np.exp(rng.normal(0.0, 0.2))),
        tree_probability=_f(rng.uniform(0.05, 0.95)),
        tree_spacing_scale=_log_uniform(rng, 0.5, 2.0),
        canopy_scale=_f(rng.uniform(0.7, 1.5)),
        pole_spacing_scale=_log_uniform(rng, 0.6, 3.0),
        car_spacing_scale=_log_uniform(rng, 0.5, 4.0),
        bushes_per_100m=_f(rng.uniform(0.0, 12.0) * (1.0 - 0.5 * urban)),
        field_trees_per_100m=_f(rng.uniform(0.0, 6.0) * rural),
    )


def _draw_materials(rng: np.random.Generator) -> Materials:
    hue = rng.uniform()
    palette = tuple(
        _hsv(
            (hue + rng.normal(0.0, 0.08)) if rng.random() < 0.7 else rng.uniform(),
            rng.uniform(0.05, 0.5),
            rng.uniform(0.35, 0.9),
        )
        for _ in range(int(rng.integers(2, 7)))
    )
    facade = rng.uniform(0.2, 0.8)
    period = rng.uniform(6.0, 15.0)
    autumn = rng.random() < 0.15
    leaf = rng.uniform(0.8, 1.5)
    grass = rng.uniform(0.5, 1.2)
    return Materials(
        building_palette=palette,
        building_tint=_f(rng.uniform(0.02, 0.15)),
        facade_base=_f(1.0 - 0.5 * facade),
        facade_contrast=_f(facade),
        facade_scale=_log_uniform(rng, 0.8, 4.0),
        floor_height=_f(rng.uniform(2.8, 4.2)),
        window_width=_f(rng.uniform(0.15, 0.42)),
        window_height=_f(rng.uniform(0.15, 0.4)),
        glass=_colour(np.array([0.8, 0.9, 1.0]) * rng.uniform(0.6, 1.1)),
        roof=_f(rng.uniform(0.35, 0.8)),
        asphalt_base=_f(rng.uniform(0.1, 0.32)),
        asphalt_contrast=_f(rng.uniform(0.08, 0.3)),
        asphalt_scale=_log_uniform(rng, 1.5, 6.0),
        asphalt_tint=_colour(1.0 + rng.normal(0.0, 0.03, 3)),
        marking=_f(rng.uniform(0.6, 0.95)),
        dash_period=_f(period),
        dash_length=_f(rng.uniform(1.5, 0.5 * period)),
        edge_lines=bool(rng.random() < 0.75),
        pavement_base=_f(rng.uniform(0.3, 0.6)),
        pavement_contrast=_f(rng.uniform(0.1, 0.35)),
        pavement_scale=_f(rng.uniform(0.8, 3.0)),
        pavement_tile=_f(rng.uniform(0.3, 1.5)),
        pavement_tint=_colour(1.0 + rng.normal(0.0, 0.05, 3)),
        grass=_hsv(rng.uniform(0.18, 0.33), rng.uniform(0.35, 0.75), rng.uniform(0.25, 0.5)),
        soil=_hsv(rng.uniform(0.06, 0.14), rng.uniform(0.25, 0.6), rng.uniform(0.3, 0.55)),
        grass_mix_scale=_log_uniform(rng, 8.0, 60.0),
        grass_base=_f(1.0 - 0.5 * grass),
        grass_contrast=_f(grass),
        grass_scale=_f(rng.uniform(1.0, 4.0)),
        foliage=_hsv(
            rng.uniform(0.03, 0.12) if autumn else rng.uniform(0.18, 0.38),
            rng.uniform(0.4, 0.8),
            rng.uniform(0.3, 0.55),
        ),
        leaf_base=_f(1.0 - 0.5 * leaf),
        leaf_contrast=_f(leaf),
        leaf_scale=_f(rng.uniform(0.8, 3.0)),
        trunk=_colour(np.array([0.35, 0.25, 0.15]) * rng.uniform(0.6, 1.3)),
    )


def _draw_sky(
    rng: np.random.Generator, overcast: float, sun_elevation_deg: float, level: float
) -> Sky:
    # Low sun: a warmer horizon. Overcast: a paler, greyer zenith and more cloud.
    warm = np.clip((30.0 - sun_elevation_deg) / 20.0, 0.0, 1.0) * rng.uniform(0.3, 1.0)
    horizon = np.array(
        _hsv(rng.uniform(0.52, 0.62), rng.uniform(0.02, 0.15), rng.uniform(0.6, 0.9))
    )
    horizon = horizon * (1.0 - warm * np.array([0.0, 0.12, 0.3]))
    zenith = np.array(
        _hsv(
            rng.uniform(0.55, 0.64),
            rng.uniform(0.35, 0.7) * (1.0 - overcast),
            rng.uniform(0.6, 0.9),
        )
    )
    return Sky(
        horizon=_colour(horizon * level, 3.0),
        zenith=_colour(zenith * level, 3.0),
        cloud_threshold=_f(0.75 - 0.6 * overcast + rng.uniform(-0.05, 0.05)),
        cloud_scale=_log_uniform(rng, 150.0, 800.0),
        cloud_brightness=_f(rng.uniform(0.75, 1.0) * level),
        haze_scale=_log_uniform(rng, 0.5, 3.0),
    )


def _draw_light(rng: np.random.Generator, overcast: float) -> Light:
    elevation = rng.uniform(10.0, 75.0)
    warm = np.clip((30.0 - elevation) / 20.0, 0.0, 1.0) * rng.uniform(0.5, 1.0)
    sun = rng.uniform(0.4, 0.75) * (1.0 - 0.7 * overcast)
    ambient = rng.uniform(0.3, 0.55) + 0.15 * overcast
    return Light(
        sun_azimuth_deg=_f(rng.uniform(0.0, 360.0)),
        sun_elevation_deg=_f(elevation),
        sun=_colour(sun * (1.0 - warm * np.array([0.0, 0.15, 0.4]))),
        ambient=_colour(ambient * (1.0 + rng.uniform(0.0, 0.12) * np.array([-1.0, 0.0, 1.0]))),
    )


def _draw_camera(rng: np.random.Generator, level: float) -> Camera:
    # An auto-exposure keeps a surface at 60° to the sun about as bright as in the nominal
    # light (``level`` is the light relative to it), give or take a quarter of a stop.
    balance = 1.0 + rng.normal(0.0, 0.04, 3)
    return Camera(
        exposure=_f(np.exp(rng.normal(0.0, 0.15)) / level),
        exposure_spread=_f(rng.uniform(0.03, 0.2)),
        exposure_correlation=_f(rng.uniform(0.85, 0.98)),
        read_noise_dn=_f(rng.uniform(0.5, 4.0)),
        shot_noise=_f(rng.uniform(0.0, 0.15)),
        blur_mrad=_f(0.0 if rng.random() < 0.4 else rng.uniform(0.3, 2.5)),
        vignetting=_f(rng.uniform(0.0, 0.4)),
        white_balance=_colour(balance / balance.mean()),
        gamma=_f(rng.uniform(0.85, 1.2)),
    )


def _draw_motion(rng: np.random.Generator) -> Motion:
    top = rng.uniform(8.0, 20.0)
    turn_low = rng.uniform(2.5, 4.0)
    return Motion(
        start_standing=_f(rng.uniform(0.1, 0.5)),
        start_speed=(4.0, _f(min(12.0, top))),
        restart_speed=(_f(min(5.0, top - 1.0)), _f(min(12.0, top))),
        speed_range=(_f(rng.uniform(2.0, 5.0)), _f(top)),
        manoeuvres=tuple(_f(p) for p in rng.dirichlet(8.0 * np.array([0.4, 0.3, 0.1, 0.2]))),
        cruise_s=_range(rng, (1.0, 3.0), (3.0, 10.0)),
        curve_share=_f(rng.uniform(0.2, 0.8)),
        curve_radius=(_f(rng.uniform(40.0, 120.0)), _f(rng.uniform(200.0, 600.0))),
        accel=(_f(rng.uniform(0.5, 1.0)), _f(rng.uniform(1.5, 3.0))),
        brake=(_f(rng.uniform(0.8, 1.5)), _f(rng.uniform(2.0, 3.5))),
        stop_s=(_f(rng.uniform(0.5, 2.0)), _f(rng.uniform(3.0, 10.0))),
        turn_speed=(_f(turn_low), _f(turn_low + rng.uniform(1.5, 3.0))),
        turn_radius=(_f(rng.uniform(6.0, 10.0)), _f(rng.uniform(12.0, 25.0))),
        turn_angle_deg=(_f(rng.uniform(45.0, 90.0)), _f(rng.uniform(90.0, 125.0))),
        max_grade=_f(rng.uniform(0.0, 0.08)),
    )


# -- helpers -----------------------------------------------------------------------------------


def _f(value: float) -> float:
    return float(value)


def _colour(rgb: np.ndarray, high: float = 1.0) -> Colour:
    r, g, b = (float(v) for v in np.clip(rgb, 0.0, high))
    return (r, g, b)


def _hsv(h: float, s: float, v: float) -> Colour:
    return _colour(np.array(colorsys.hsv_to_rgb(float(h) % 1.0, float(s), float(v))))


def _log_uniform(rng: np.random.Generator, low: float, high: float) -> float:
    return float(np.exp(rng.uniform(np.log(low), np.log(high))))


def _range(
    rng: np.random.Generator, low: tuple[float, float], span: tuple[float, float]
) -> tuple[float, float]:
    start = rng.uniform(*low)
    return (_f(start), _f(start + rng.uniform(*span)))
