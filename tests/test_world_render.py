"""Pictures of the world: the compact text map for the HUD and the PNG."""

from __future__ import annotations

import math

import pytest

from fakes.arena import ARENA_NAMES, Pose, load_arena
from fakes.render import heading_glyph, render_png, text_map
from fakes.world import World
from khepera.errors import ConfigError


def glyph_position(picture: str) -> tuple[int, int]:
    for r, line in enumerate(picture.splitlines()):
        for c, ch in enumerate(line):
            if ch in "><^v":
                return r, c
    raise AssertionError("no robot in the map")


@pytest.mark.parametrize("name", ARENA_NAMES)
@pytest.mark.parametrize("cols,rows", [(60, 24), (30, 12), (100, 10)])
def test_text_map_fits_the_panel_and_shows_walls_and_robot(name, cols, rows):
    world = World(load_arena(name), noise=0)
    lines = world.text_map(cols, rows).splitlines()
    assert 2 <= len(lines) <= rows
    assert all(len(line) == len(lines[0]) <= cols for line in lines)
    picture = "\n".join(lines)
    assert "#" in picture
    assert sum(picture.count(g) for g in "><^v") == 1


def test_heading_glyphs_follow_the_heading():
    assert [heading_glyph(math.radians(a)) for a in (0, 90, 180, 270, -90, 10, 100)] == [
        ">",
        "^",
        "<",
        "v",
        "v",
        ">",
        "^",
    ]
    world = World(load_arena("box"), noise=0)
    world.place_robot(Pose(500, 400, math.pi / 2))
    assert "^" in world.text_map()


def test_the_robot_moves_across_the_map():
    world = World(load_arena("box"), noise=0)
    before = glyph_position(world.text_map())
    world.set_wheel_speeds(20, 20)
    world.advance(3.0)  # 480 mm east
    after = glyph_position(world.text_map())
    assert after[0] == before[0] and after[1] > before[1] + 20


def test_cylinders_show_until_carried():
    world = World(load_arena("ltu"), noise=0)
    assert "o" in world.text_map()
    load = world.arena.region("load")
    world.place_robot(load.point + (load.heading,))
    assert world.load_cylinder()
    assert "o" not in world.text_map()


def test_text_map_refuses_a_tiny_panel():
    world = World(load_arena("box"))
    with pytest.raises(ConfigError, match="cols"):
        text_map(world, cols=3)
    with pytest.raises(ConfigError, match="rows"):
        text_map(world, rows=1.5)


def test_render_png_writes_a_png(tmp_path):
    pytest.importorskip("matplotlib")
    world = World(load_arena("ltu"), noise=0)
    path = []
    world.set_wheel_speeds(10, 10)
    for _ in range(50):
        world.advance(0.1)
        path.append(world.pose)
    out = render_png(world, tmp_path / "ltu.png", path_history=path, rays=True)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    plain = render_png(world, tmp_path / "plain.png", rays=False)
    assert plain.read_bytes() != data  # rays and path are drawn


def test_sensor_rays_end_at_the_wall_they_see():
    world = World(load_arena("box"), noise=0)
    world.place_robot(Pose(35 + 20, 400, math.pi))  # 20 mm from the wall x = 0
    starts, ends = world.sensor_rays()
    front = slice(2 * 5, 4 * 5)  # sensors 2 and 3, five rays each
    assert ends[front, 0] == pytest.approx(0.0, abs=1e-9)
    assert starts[front, 0] == pytest.approx(20.0, abs=1.5)
