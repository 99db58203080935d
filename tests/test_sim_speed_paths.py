"""The simulator's speed-ups of issue 24 (item 5) give, bit for bit, what the
code they replace gave: each is pinned here against that code, kept as the
reference, on inputs drawn by Hypothesis. The behaviour digest (``khepera
bench sim --digest``) checks the whole loop."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples

from fakes.arena import ARENA_NAMES, ROBOT_RADIUS, Segment, load_arena, point_segment_distance
from fakes.teacher import wall_clearance

#: Any worker may run any of these tests (tests/conftest.py).
SPREAD_OVER_WORKERS = True

_WALLS = {name: load_arena(name).varied(7).walls for name in ARENA_NAMES}
_coordinate = st.floats(-500.0, 2500.0, allow_nan=False)


def _reference_wall_clearance(walls, x: float, y: float) -> float:
    """wall_clearance as it was: min of point_segment_distance, less the radius."""
    return min(point_segment_distance(x, y, s) for s in walls) - ROBOT_RADIUS


@settings(max_examples=examples(400), deadline=None)
@given(
    points=st.lists(
        st.tuples(st.sampled_from(ARENA_NAMES), _coordinate, _coordinate), min_size=1, max_size=6
    )
)
def test_the_teachers_wall_clearance_is_the_minimum_over_the_walls_bit_for_bit(points):
    # Arenas in turn: the per-walls terms it keeps must follow the walls asked about.
    for name, x, y in points:
        walls = _WALLS[name]
        assert wall_clearance(walls, x, y) == _reference_wall_clearance(walls, x, y)
        # Any iterable of walls, and a zero-length wall, as before.
        listed = [*walls, Segment(x, y, x, y)]
        assert wall_clearance(listed, x + 1, y) == _reference_wall_clearance(listed, x + 1, y)
        assert math.copysign(1.0, wall_clearance(listed, x, y)) == -1.0  # on the point wall
