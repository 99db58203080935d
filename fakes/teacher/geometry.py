"""The teacher's view of the arena: clearances and rays to the walls (mm), the
corridor's centre line as a :class:`Route` of :class:`Polyline` s, and the depth
of a point inside a region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, cast

from khepera.errors import ConfigError

from fakes.arena import ROBOT_RADIUS, Region, Segment

if TYPE_CHECKING:
    pass


# Where the ltu corridor's centre line is sampled, nominal mm (fakes/arenas/
# ltu.json): the vertical arm at x=790 between y=180 and 1200, the lower
# horizontal arm at y=90 between x=400 and 700. The teacher centres each
# sample between the walls it actually finds, so varied walls are followed.
_VERTICAL_SAMPLES = ((790.0, 300.0), (790.0, 900.0))


_HORIZONTAL_SAMPLES = ((480.0, 90.0), (640.0, 90.0))


#: Where the corridor enters the unloading room, nominal x (mm).
_ROOM_ENTRANCE_X = 400.0


#: The corridor demonstrations' ends: just below the loading region (y, mm)
#: and just outside the unloading room (x, mm).
_CORRIDOR_TOP_Y = 930.0


_CORRIDOR_ROOM_X = 420.0


def _wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.remainder(angle, math.tau)


# --- geometry a person sees ---------------------------------------------------


def wall_clearance(walls: Iterable[Segment], x: float, y: float) -> float:
    """Gap between the robot's rim at (x, y) and the nearest wall, mm."""
    best = None
    # point_segment_distance of each wall (and min's choice, the first of
    # the least), its per-wall terms kept for the last walls seen: the
    # teacher and the judge ask several times per stage of one arena.
    for x1, y1, ex, ey, ee in _wall_terms(walls):
        if ee == 0:
            t = 0.0
        else:
            t = max(0.0, min(1.0, ((x - x1) * ex + (y - y1) * ey) / ee))
        d = math.hypot(x - (x1 + t * ex), y - (y1 + t * ey))
        if best is None or d < best:
            best = d
    if best is None:
        raise ValueError("wall_clearance() of no walls")
    return best - ROBOT_RADIUS


_terms_of: tuple[object, list[tuple[float, float, float, float, float]]] = (None, [])


def _wall_terms(walls: Iterable[Segment]) -> list[tuple[float, float, float, float, float]]:
    """(x1, y1, ex, ey, ee) of each wall, as point_segment_distance computes
    them, for the last tuple of walls asked about (by identity: an arena's
    walls are a tuple that never changes); other iterables every time."""
    global _terms_of
    if _terms_of[0] is walls:
        return _terms_of[1]
    terms = []
    for s in walls:
        ex, ey = s.x2 - s.x1, s.y2 - s.y1
        terms.append((s.x1, s.y1, ex, ey, ex * ex + ey * ey))
    if isinstance(walls, tuple):
        _terms_of = (walls, terms)
    return terms


def ray_distance(walls: Iterable[Segment], x: float, y: float, angle: float) -> float:
    """Distance from (x, y) along ``angle`` to the first wall, mm (inf if none)."""
    dx, dy = math.cos(angle), math.sin(angle)
    best = math.inf
    for s in walls:
        ex, ey = s.x2 - s.x1, s.y2 - s.y1
        denominator = dx * ey - dy * ex
        if abs(denominator) < 1e-12:
            continue
        wx, wy = s.x1 - x, s.y1 - y
        t = (wx * ey - wy * ex) / denominator  # along the ray
        u = (wx * dy - wy * dx) / denominator  # along the wall, 0..1
        if t >= 0 and -1e-9 <= u <= 1 + 1e-9:
            best = min(best, t)
    return best


def _centred(walls: Sequence[Segment], x: float, y: float, across: float) -> tuple[float, float]:
    """(x, y) moved along ``across`` to midway between the walls on either side."""
    ahead = ray_distance(walls, x, y, across)
    behind = ray_distance(walls, x, y, across + math.pi)
    if not (math.isfinite(ahead) and math.isfinite(behind)):
        raise ConfigError(
            f"the teacher found no corridor walls on both sides of "
            f"({x:g}, {y:g}) mm; is this the ltu arena?"
        )
    shift = (ahead - behind) / 2
    return (x + shift * math.cos(across), y + shift * math.sin(across))


def _intersection(a1, a2, b1, b2) -> tuple[float, float]:
    """Where the line through a1, a2 meets the line through b1, b2."""
    (x1, y1), (x2, y2), (x3, y3), (x4, y4) = a1, a2, b1, b2
    d = (x1 - x2) * (y3 - y4) - (y1 - y2) * (x3 - x4)
    if abs(d) < 1e-9:
        raise ConfigError("the ltu corridor's two arms are parallel; cannot find the turn.")
    p = x1 * y2 - y1 * x2
    q = x3 * y4 - y3 * x4
    return ((p * (x3 - x4) - (x1 - x2) * q) / d, (p * (y3 - y4) - (y1 - y2) * q) / d)


class Polyline:
    """A path to follow: points in mm, with arc-length projection."""

    def __init__(self, points: Sequence[tuple[float, float]]):
        self.points = [(float(x), float(y)) for x, y in points]
        if len(self.points) < 2:
            raise ValueError("a path needs at least two points")
        self._starts = [0.0]
        for (ax, ay), (bx, by) in zip(self.points, self.points[1:]):
            self._starts.append(self._starts[-1] + math.hypot(bx - ax, by - ay))

    @property
    def length(self) -> float:
        return self._starts[-1]

    def project(self, x: float, y: float) -> float:
        """Arc length (mm) of the path point nearest to (x, y)."""
        best, best_s = math.inf, 0.0
        for i, ((ax, ay), (bx, by)) in enumerate(zip(self.points, self.points[1:])):
            ex, ey = bx - ax, by - ay
            ee = ex * ex + ey * ey
            t = 0.0 if ee == 0 else max(0.0, min(1.0, ((x - ax) * ex + (y - ay) * ey) / ee))
            d = math.hypot(x - ax - t * ex, y - ay - t * ey)
            if d < best:
                best, best_s = d, self._starts[i] + t * math.sqrt(ee)
        return best_s

    def point_at(self, s: float) -> tuple[float, float]:
        """The point at arc length ``s`` mm; beyond the end the last segment
        is extended, so a look-ahead never falls short."""
        last = len(self.points) - 2
        for i in range(last + 1):
            if s <= self._starts[i + 1] or i == last:
                (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
                seg = self._starts[i + 1] - self._starts[i]
                t = (max(s, 0.0) - self._starts[i]) / seg if seg else 0.0
                return (ax + t * (bx - ax), ay + t * (by - ay))
        raise AssertionError("unreachable")

    def heading_at(self, s: float) -> float:
        """Direction of the path at arc length ``s``, rad."""
        (ax, ay), (bx, by) = self.point_at(s - 1.0), self.point_at(s + 1.0)
        return math.atan2(by - ay, bx - ax)

    def sub(self, s0: float, s1: float) -> Polyline:
        """The part between arc lengths s0 < s1."""
        inner = [p for p, s in zip(self.points, self._starts) if s0 < s < s1]
        return Polyline([self.point_at(s0), *inner, self.point_at(s1)])


@dataclass(frozen=True)
class Route:
    """The ltu corridor as the teacher reads it from the actual walls.

    ``vertical``: two points on the centre line of the vertical arm;
    ``horizontal``: two on that of the lower arm; ``turn``: where the two
    centre lines meet; ``entrance``: the lower centre line at the unloading
    room's edge. Everything in mm.
    """

    vertical: tuple[tuple[float, float], tuple[float, float]]
    horizontal: tuple[tuple[float, float], tuple[float, float]]
    turn: tuple[float, float]
    entrance: tuple[float, float]

    @classmethod
    def from_walls(cls, walls: Sequence[Segment]) -> Route:
        # Two points per arm, as there are two samples of each.
        Line = tuple[tuple[float, float], tuple[float, float]]
        vertical = cast(Line, tuple(_centred(walls, x, y, 0.0) for x, y in _VERTICAL_SAMPLES))
        horizontal = cast(
            Line, tuple(_centred(walls, x, y, math.pi / 2) for x, y in _HORIZONTAL_SAMPLES)
        )
        turn = _intersection(*vertical, *horizontal)
        return cls(vertical, horizontal, turn, cls._on(horizontal, x=_ROOM_ENTRANCE_X))

    @staticmethod
    def _on(line, *, x: float | None = None, y: float | None = None) -> tuple[float, float]:
        (x1, y1), (x2, y2) = line
        if y is not None:
            return (x1 + (y - y1) * (x2 - x1) / (y2 - y1), y)
        assert x is not None, "a point on the line is asked for by its x or its y"
        return (x, y1 + (x - x1) * (y2 - y1) / (x2 - x1))

    def vertical_at(self, y: float) -> tuple[float, float]:
        """The vertical arm's centre line at height y."""
        return self._on(self.vertical, y=y)

    def horizontal_at(self, x: float) -> tuple[float, float]:
        """The lower arm's centre line at x (also extended into the room)."""
        return self._on(self.horizontal, x=x)

    def down(self, top_y: float, end_x: float) -> Polyline:
        """From the vertical arm at ``top_y`` through the turn to ``end_x``."""
        return Polyline([self.vertical_at(top_y), self.turn, self.horizontal_at(end_x)])


def region_depth(region: Region, x: float, y: float) -> float:
    """How far (x, y) is inside ``region``'s rectangles, mm; negative: how
    far outside the nearest one."""
    best = -math.inf
    for x0, y0, x1, y1 in region.rects:
        inside = min(x - x0, x1 - x, y - y0, y1 - y)
        if inside >= 0:
            best = max(best, inside)
        else:
            dx, dy = max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)
            best = max(best, -math.hypot(dx, dy))
    return best
