"""IR proximity and ambient light models: the documented response curve,
readings against walls and cylinders, floors, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fakes import sensors
from fakes.arena import Pose, load_arena
from fakes.sensors import (
    FLOOR_RANGE,
    SENSOR_POSES,
    ir_response,
    prepare_walls,
    ray_hits,
    sensor_floors,
)
from fakes.world import World

R = World.robot_radius


def box(seed: int = 0, noise: float = 0.0) -> World:
    return World(load_arena("box"), seed=seed, noise=noise)


def facing_left_wall(world: World, sensor: int, gap: float) -> tuple[int, ...]:
    """Readings with ``sensor`` aimed at the box's wall x = 0 and the robot's
    rim ``gap`` mm from it."""
    theta = math.pi - math.radians(SENSOR_POSES[sensor][2])
    world.place_robot(Pose(R + gap, 400, theta))
    return world.proximity()


# --- response curve --------------------------------------------------------


def test_response_curve_passes_through_the_documented_points():
    for distance, value in [
        (10, 1000),
        (20, 450),
        (30, 275),
        (40, 190),
        (50, 150),
        (60, 125),
        (80, 100),
        (100, 80),
    ]:
        assert ir_response(distance) == pytest.approx(value)


def test_response_saturates_at_contact_and_vanishes_beyond_range():
    assert ir_response(0.0) == pytest.approx(1023)
    assert ir_response(sensors.IR_RANGE + 1) == 0
    assert ir_response(np.inf) == 0


@given(a=st.floats(0, 200), b=st.floats(0, 200))
def test_response_never_rises_with_distance(a, b):
    near, far = min(a, b), max(a, b)
    assert ir_response(near) >= ir_response(far)


def test_interpolates_between_points():
    assert ir_response(15.0) == pytest.approx((1000 + 450) / 2)
    assert ir_response(70.0) == pytest.approx((125 + 100) / 2)


# --- ray casting -------------------------------------------------------------


def test_ray_hits_a_wall_at_the_hand_computed_range():
    walls = prepare_walls(np.array([[100.0, -50.0, 100.0, 50.0]]))
    origins = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 60.0]])
    directions = np.array([[1.0, 0.0], [math.cos(0.3), math.sin(0.3)], [-1.0, 0.0], [1.0, 0.0]])
    hits = ray_hits(origins, directions, walls, np.zeros((0, 3)))
    assert hits[0] == pytest.approx(100.0)
    assert hits[1] == pytest.approx(100.0 / math.cos(0.3))
    assert hits[2] == math.inf  # pointing away
    assert hits[3] == math.inf  # passes beyond the wall's end


def test_a_ray_parallel_to_a_wall_misses_it():
    walls = prepare_walls(np.array([[0.0, 10.0, 100.0, 10.0]]))
    hits = ray_hits(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), walls, np.zeros((0, 3)))
    assert hits[0] == math.inf


def test_ray_hits_the_near_side_of_a_circle_and_the_nearest_obstacle_wins():
    walls = prepare_walls(np.array([[100.0, -50.0, 100.0, 50.0]]))
    circles = np.array([[60.0, 0.0, 10.0]])
    origins = np.zeros((2, 2))
    directions = np.array([[1.0, 0.0], [0.0, 1.0]])
    hits = ray_hits(origins, directions, walls, circles)
    assert hits[0] == pytest.approx(50.0)
    assert hits[1] == math.inf


# --- readings in the world ----------------------------------------------------


@pytest.mark.parametrize("sensor", range(8))
def test_a_robot_20_mm_from_a_wall_reads_about_450_on_the_sensor_facing_it(sensor):
    clean = facing_left_wall(box(), sensor, 20.0)[sensor]
    assert 400 <= clean <= 480
    noisy = facing_left_wall(box(seed=3, noise=1.0), sensor, 20.0)[sensor]
    assert abs(noisy - clean) < 60  # 6 sigma of the documented noise at 450


def test_front_sensors_facing_a_wall_and_the_back_ones_seeing_nothing():
    world = box()
    values = facing_left_wall(world, 2, 20.0)
    assert min(values[2], values[3]) > 400
    assert values[6:] == world.proximity()[6:] == tuple(sensor_floors(0)[6:])


@pytest.mark.parametrize("sensor", [0, 2, 5, 6])
def test_closer_walls_read_higher(sensor):
    world = box()
    readings = [
        facing_left_wall(world, sensor, gap)[sensor] for gap in (0.5, 5, 10, 20, 40, 60, 90)
    ]
    assert readings == sorted(readings, reverse=True)
    assert readings[0] > 1000
    assert readings[-1] < 120


def test_nothing_in_range_reads_the_per_sensor_floor():
    world = box(seed=7)
    world.place_robot(Pose(500, 300, 0.4))
    assert world.proximity() == sensor_floors(7)
    assert all(FLOOR_RANGE[0] <= f <= FLOOR_RANGE[1] for f in sensor_floors(7))
    assert sensor_floors(7) != sensor_floors(8)


def test_a_cylinder_in_front_is_seen():
    world = box()
    c = world.cylinders[0]
    world.place_robot(Pose(c.x - c.radius - R - 20, c.y, 0.0))
    values = world.proximity()
    assert 350 < min(values[2], values[3]) <= max(values[2], values[3]) < 480
    assert values[0] == sensor_floors(0)[0]


def test_values_are_integers_in_range():
    world = box(seed=1, noise=5.0)  # heavy noise to push the clipping
    world.place_robot(Pose(R + 0.1, R + 0.1, math.radians(-135)))
    for _ in range(30):
        world.advance(0.02)
        for v in world.proximity() + world.ambient():
            assert isinstance(v, int) and 0 <= v <= 1023


# --- noise ---------------------------------------------------------------------


def readings(seed: int, noise: float = 1.0, refreshes: int = 20) -> list[tuple[int, ...]]:
    world = World(load_arena("ltu"), seed=seed, noise=noise)
    out = []
    for _ in range(refreshes):
        world.advance(0.02)
        out.append(world.proximity() + world.ambient())
    return out


def test_noise_is_reproducible_for_a_seed():
    assert readings(5) == readings(5)


def test_noise_differs_across_seeds_and_refreshes():
    a, b = readings(5), readings(6)
    assert a != b
    assert len(set(a)) == len(a)


def test_zero_noise_is_exactly_the_model():
    clean = readings(5, noise=0.0)
    assert len(set(clean)) == 1  # the robot stands still


def test_ir_noise_has_the_documented_spread():
    # At the floor (value ~20..60) sigma is 2 + 2 % of the value: ~2.4..3.2.
    world = World(load_arena("box"), seed=11, noise=1.0)
    world.place_robot(Pose(500, 300, 0.0))
    samples = []
    for _ in range(400):
        world.advance(0.02)
        samples.append(world.proximity())
    spread = np.std(np.array(samples, dtype=float), axis=0)
    assert np.all(spread > 1.5) and np.all(spread < 4.5)
    assert np.mean(samples, axis=0) == pytest.approx(sensor_floors(11), abs=1.0)


# --- ambient ---------------------------------------------------------------------


def test_ambient_is_about_500_in_the_dark_within_5_percent():
    world = World(load_arena("ltu"), seed=2)  # no lights in the ltu arena
    for _ in range(50):
        world.advance(0.02)
        assert all(475 <= v <= 525 for v in world.ambient())
    assert World(load_arena("ltu"), noise=0).ambient() == (500,) * 8


def test_ambient_drops_near_a_light_on_the_sensors_facing_it():
    world = box()
    lamp = world.arena.lights[0]
    world.place_robot(Pose(lamp.x - 100, lamp.y - 100, math.atan2(100, 100)))
    values = world.ambient()
    assert max(values[2], values[3]) < 300  # facing the lamp: bright
    assert values[6] == values[7] == 500  # the back sees no light
    far = box()
    far.place_robot(Pose(100, 100, math.atan2(lamp.y - 100, lamp.x - 100)))
    assert far.ambient()[2] > values[2]  # farther: darker
    assert all(v >= sensors.AMBIENT_BRIGHT for v in values)
