"""Diversity: styles are drawn per sequence, recorded exactly in sim.yaml, and change what the
world, the light, the camera and the drive look like."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml
from PIL import Image

from vsvio.sim import simulate
from vsvio.sim.diversity import draw_style
from vsvio.sim.drives import MAX_YAW_RATE, random_drive
from vsvio.sim.ground import WaveGround
from vsvio.sim.pipeline import STYLE_STREAM
from vsvio.sim.style import Layout, Style
from vsvio.sim.world import Kind, build_world


def _leaves(value):
    """Every number and flag of a described style, palettes (of random length) aside."""
    if isinstance(value, dict):
        return [x for k, v in value.items() if k != "building_palette" for x in _leaves(v)]
    if isinstance(value, list):
        return [x for v in value for x in _leaves(v)]
    return [value]


def _draw(seed: int, index: int = 0) -> Style:
    return draw_style(np.random.default_rng([seed, index, STYLE_STREAM]))


def test_describe_round_trips_exactly_through_yaml():
    for style in (Style(), _draw(3), _draw(4, 2)):
        text = yaml.safe_dump(style.describe())
        assert Style.from_dict(yaml.safe_load(text)) == style


def test_draws_differ_between_seeds_and_span_their_ranges():
    a, b = _leaves(_draw(0).describe()), _leaves(_draw(1).describe())
    assert len(a) == len(b) > 100
    assert np.mean([x != y for x, y in zip(a, b, strict=True)]) > 0.9
    styles = [_draw(seed) for seed in range(24)]
    elevation = [s.light.sun_elevation_deg for s in styles]
    assert min(elevation) < 25 and max(elevation) > 60
    skip = [s.layout.building_skip_near for s in styles]
    assert min(skip) < 0.1 and max(skip) > 0.5  # dense towns and open country
    assert len({s.materials.building_palette for s in styles}) == 24
    assert {s.materials.edge_lines for s in styles} == {True, False}
    assert len({s.motion.speed_range[1] for s in styles}) == 24
    assert _draw(5) == _draw(5)  # deterministic


def test_layout_densities_change_the_world():
    rng = np.random.default_rng(0)
    traj, _, ground = random_drive(150, rng)
    route = traj.route()
    empty = Style(layout=Layout(building_skip_near=1.0, building_skip_far=1.0))
    green = Style(layout=Layout(tree_probability=1.0, bushes_per_100m=20.0))
    nominal = build_world(route, ground, seed=1)
    bare = build_world(route, ground, seed=1, style=empty)
    lush = build_world(route, ground, seed=1, style=green)
    assert nominal.describe()["boxes"]["building"] > 10
    assert bare.describe()["boxes"]["building"] == 0
    assert lush.describe()["canopies"] > nominal.describe()["canopies"]
    assert lush.describe()["bushes"] > 20 and nominal.describe()["bushes"] == 0
    assert np.all(lush.sphere_kind[lush.sphere_kind != Kind.CANOPY] == Kind.BUSH)


@pytest.mark.parametrize("seed", [0, 1])
def test_drawn_motion_stays_car_like(seed):
    motion = _draw(seed).motion
    traj, plan, ground = random_drive(800, np.random.default_rng(seed), motion=motion)
    t = np.arange(0.0, traj.duration, 0.01)
    speed, yaw_rate = plan.evaluate(t)
    assert speed.min() >= 0.0 and speed.max() <= motion.speed_range[1] + 1e-9 <= 20.0 + 1e-9
    assert np.abs(yaw_rate).max() <= MAX_YAW_RATE + 1e-9
    accel, _ = plan.evaluate(t, order=1)
    assert np.abs(accel).max() <= max(motion.accel[1], motion.brake[1]) * 1.01
    assert isinstance(ground, WaveGround)
    grade = np.linalg.norm(ground.gradient(traj.position(t)[:, :2]), axis=1)
    assert grade.max() <= motion.max_grade + 1e-9


def test_sim_yaml_holds_the_drawn_style_and_images_differ(tmp_path):
    kwargs = dict(frames=3, resolution=(32, 104))
    simulate(tmp_path / "a", names=["00", "01"], seed=21, diversity=True, **kwargs)
    simulate(tmp_path / "b", seed=22, diversity=True, **kwargs)
    simulate(tmp_path / "p", seed=21, **kwargs)  # the default: the nominal look
    config = yaml.safe_load((tmp_path / "a" / "sim.yaml").read_text())
    assert config["diversity"] is True
    for index, name in enumerate(["00", "01"]):
        record = config["sequences"][name]["style"]
        assert Style.from_dict(record) == _draw(21, index)
    plain = yaml.safe_load((tmp_path / "p" / "sim.yaml").read_text())
    assert plain["diversity"] is False
    assert Style.from_dict(plain["sequences"]["00"]["style"]) == Style()
    world = config["sequences"]["00"]["world"]
    assert world["sun_elevation_deg"] == pytest.approx(_draw(21).light.sun_elevation_deg)

    def frames(root, name):
        folder = root / "sequences" / name / "image_2"
        return [np.asarray(Image.open(p), dtype=np.float64) for p in sorted(folder.iterdir())]

    a, b = frames(tmp_path / "a", "00"), frames(tmp_path / "b", "00")
    # different worlds and looks: tens of digital numbers apart, per pixel and in colour
    assert np.abs(a[0] - b[0]).mean() > 20
    colour_a = np.mean([f.reshape(-1, 3).mean(0) for f in a], axis=0)
    colour_b = np.mean([f.reshape(-1, 3).mean(0) for f in b], axis=0)
    assert np.abs(colour_a - colour_b).max() > 5
    for frame in a + b + frames(tmp_path / "a", "01"):
        grey = frame.mean(axis=2)
        # never a near-uniform frame: texture for optical flow everywhere
        assert grey.std() > 12 and np.abs(np.diff(grey, axis=1)).mean() > 2


def test_noise_off_keeps_brightness_constancy():
    style = dataclasses.replace(_draw(9), camera=_draw(9).camera.noiseless())
    assert style.camera.vignetting == 0 and style.camera.read_noise_dn == 0
    assert style.camera.gamma == _draw(9).camera.gamma  # global response curves stay
