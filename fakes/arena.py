"""Arenas of the simulated world: walls, cylinders, start pose, named regions.

An arena is data (a JSON file, format in docs/arenas.md): the built-ins
``box``, ``corridor``, ``lamp`` and ``ltu`` ship in ``fakes/arenas/``, and users can
draw their own. Loading validates everything and refuses a bad file with a
:class:`khepera.errors.ConfigError` that names the file, the place in it and
the problem. This module is pure: the only I/O is reading the file in
:func:`load_arena`.

Coordinates: millimetres, x to the right, y up; headings in radians
counter-clockwise from +x (degrees in the JSON files, for people).
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from khepera.body import BODY_DIAMETER_MM
from khepera.errors import ConfigError

#: Version of the arena file format this code reads.
ARENA_FORMAT_VERSION = 1
#: Built-in arenas, shipped as ``fakes/arenas/<name>.json``.
ARENA_NAMES = ("box", "corridor", "lamp", "ltu")
#: The Khepera II body is a 70 mm disc (:mod:`khepera.body`); arenas are
#: validated against it so the start pose is never inside or touching a wall.
ROBOT_RADIUS = BODY_DIAMETER_MM / 2
#: How many draws :meth:`Arena.varied` makes before giving up on a variation
#: that keeps the arena valid.
_VARIATION_ATTEMPTS = 200


class Pose(NamedTuple):
    """A robot pose: ``x``, ``y`` in mm, ``theta`` in rad (CCW from +x)."""

    x: float
    y: float
    theta: float


class Segment(NamedTuple):
    """A wall segment from (x1, y1) to (x2, y2), mm; zero thickness."""

    x1: float
    y1: float
    x2: float
    y2: float

    @property
    def length(self) -> float:
        return math.hypot(self.x2 - self.x1, self.y2 - self.y1)


class Cylinder(NamedTuple):
    """A cylinder (the paper's wood block): centre ``x``, ``y`` and
    ``radius`` in mm; ``carried`` is True while it rides on the robot."""

    x: float
    y: float
    radius: float
    carried: bool = False

    @property
    def position(self) -> tuple[float, float]:
        return (self.x, self.y)


class Light(NamedTuple):
    """A light source at (x, y) mm; ``intensity`` is the brightness it gives
    a sensor facing it at 0 mm, half of it at 100 mm (see :mod:`fakes.sensors`)."""

    x: float
    y: float
    intensity: float


@dataclass(frozen=True)
class Region:
    """A named place for teachers: a union of rectangles, a point, or both.

    ``rects`` are (xmin, ymin, xmax, ymax) in mm; ``point`` is (x, y) mm;
    ``heading`` (rad) is the heading a teacher should have there, or None.
    """

    name: str
    rects: tuple[tuple[float, float, float, float], ...] = ()
    point: tuple[float, float] | None = None
    heading: float | None = None

    def contains(self, x: float, y: float) -> bool:
        """True when (x, y) mm lies in one of the rectangles."""
        return any(x0 <= x <= x1 and y0 <= y <= y1 for x0, y0, x1, y1 in self.rects)

    @property
    def center(self) -> tuple[float, float]:
        """The point if there is one, else the centre of the first rectangle."""
        if self.point is not None:
            return self.point
        x0, y0, x1, y1 = self.rects[0]
        return ((x0 + x1) / 2, (y0 + y1) / 2)


@dataclass(frozen=True)
class Variation:
    """How much :meth:`Arena.varied` may move things, mm and degrees.

    Every wall vertex moves independently by up to ``wall_jitter`` in x and
    in y (polylines stay connected, corridors change width and tilt a
    little); the start position by up to ``start_shift`` in x and y and its
    heading by up to ``start_turn_deg``; each cylinder by up to
    ``cylinder_shift`` in x and y.
    """

    wall_jitter: float = 10.0
    start_shift: float = 20.0
    start_turn_deg: float = 10.0
    cylinder_shift: float = 10.0


@dataclass(frozen=True)
class Arena:
    """A validated arena. Build one with :func:`load_arena` or
    :func:`arena_from_dict`; ``walls`` is derived from ``polylines``.

    Attributes:
        name: the arena's name.
        polylines: the walls as drawn, each a tuple of >= 2 (x, y) mm points;
            consecutive points form a segment.
        walls: every wall segment, in drawing order.
        cylinders: the movable cylinders at the start.
        start: the robot's start pose.
        regions: named places for teachers (see :meth:`region`).
        lights: light sources for the ambient sensors (may be empty).
        variation: the limits of :meth:`varied`.
        description: free text.
        source: where the arena came from (a file path or ``built-in NAME``),
            for error messages.
        variant: the seed of :meth:`varied` that made this arena, or None.
    """

    name: str
    polylines: tuple[tuple[tuple[float, float], ...], ...]
    cylinders: tuple[Cylinder, ...]
    start: Pose
    regions: tuple[Region, ...] = ()
    lights: tuple[Light, ...] = ()
    variation: Variation = Variation()
    description: str = ""
    source: str = "<memory>"
    variant: int | None = None
    walls: tuple[Segment, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        segments = tuple(
            Segment(a[0], a[1], b[0], b[1])
            for line in self.polylines
            for a, b in zip(line, line[1:])
        )
        object.__setattr__(self, "walls", segments)

    @property
    def region_names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.regions)

    def region(self, name: str) -> Region:
        """The region called ``name``; ConfigError listing the known ones."""
        for r in self.regions:
            if r.name == name:
                return r
        known = ", ".join(self.region_names) or "none"
        raise ConfigError(f"arena {self.name!r} has no region {name!r} (known: {known}).")

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) mm of the walls, cylinders and start."""
        xs = [p[0] for line in self.polylines for p in line] + [self.start.x]
        ys = [p[1] for line in self.polylines for p in line] + [self.start.y]
        for c in self.cylinders:
            xs += [c.x - c.radius, c.x + c.radius]
            ys += [c.y - c.radius, c.y + c.radius]
        return (min(xs), min(ys), max(xs), max(ys))

    def varied(self, seed: int) -> Arena:
        """A seeded variation: wall vertices, start pose and cylinders moved
        within :attr:`variation` (a vertex shared by several walls moves as
        one) (as the paper: "the starting positions and
        exact placement of the walls varied"). The same seed gives the same
        arena; the result is validated like a loaded file, and the start and
        cylinders never move across a wall. Regions stay put.
        """
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ConfigError(f"arena variation seed must be an integer, got {seed!r}.")
        rng = random.Random(f"khepera-arena:{self.name}:{seed}")
        v = self.variation
        last_problem = ""
        for _ in range(_VARIATION_ATTEMPTS):

            def jitter(amount: float) -> float:
                return rng.uniform(-amount, amount)

            # One offset per distinct vertex, so a closed polyline (first point
            # repeated last) and walls drawn to meet at a point stay closed.
            moved: dict[tuple[float, float], tuple[float, float]] = {}
            for line in self.polylines:
                for p in line:
                    if p not in moved:
                        moved[p] = (p[0] + jitter(v.wall_jitter), p[1] + jitter(v.wall_jitter))
            polylines = tuple(tuple(moved[p] for p in line) for line in self.polylines)
            start = Pose(
                self.start.x + jitter(v.start_shift),
                self.start.y + jitter(v.start_shift),
                _wrap(self.start.theta + math.radians(jitter(v.start_turn_deg))),
            )
            cylinders = tuple(
                c._replace(x=c.x + jitter(v.cylinder_shift), y=c.y + jitter(v.cylinder_shift))
                for c in self.cylinders
            )
            candidate = replace(
                self, polylines=polylines, start=start, cylinders=cylinders, variant=seed
            )
            problem = geometry_problem(candidate) or _moved_across_a_wall(self, candidate)
            if problem is None:
                return candidate
            last_problem = problem[1]
        raise ConfigError(
            f"arena {self.source}: variation: no valid variant for seed {seed} in "
            f"{_VARIATION_ATTEMPTS} draws (last problem: {last_problem}); reduce 'variation'."
        )


def segment_crosses(p: tuple[float, float], q: tuple[float, float], s: Segment) -> bool:
    """True when the line segment from p to q (mm) crosses wall ``s``
    (touching an end of either does not count)."""

    def side(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
        return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)

    d1 = side(s.x1, s.y1, s.x2, s.y2, *p)
    d2 = side(s.x1, s.y1, s.x2, s.y2, *q)
    d3 = side(*p, *q, s.x1, s.y1)
    d4 = side(*p, *q, s.x2, s.y2)
    return d1 * d2 < 0 and d3 * d4 < 0


def _moved_across_a_wall(base: Arena, varied: Arena) -> tuple[str, str] | None:
    """A variation must not carry the start or a cylinder through a wall
    (out of the arena, into a neighbouring corridor)."""
    moves = [("start", (base.start.x, base.start.y), (varied.start.x, varied.start.y))]
    moves += [
        (f"cylinders[{k}]", a.position, b.position)
        for k, (a, b) in enumerate(zip(base.cylinders, varied.cylinders))
    ]
    for place, p, q in moves:
        for wall in varied.walls + base.walls:
            if segment_crosses(p, q, wall):
                return (place, "the variation moved it across a wall")
    return None


def _wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def point_segment_distance(px: float, py: float, s: Segment) -> float:
    """Distance in mm from point (px, py) to segment ``s``."""
    ex, ey = s.x2 - s.x1, s.y2 - s.y1
    ee = ex * ex + ey * ey
    t = 0.0 if ee == 0 else max(0.0, min(1.0, ((px - s.x1) * ex + (py - s.y1) * ey) / ee))
    return math.hypot(px - (s.x1 + t * ex), py - (s.y1 + t * ey))


def geometry_problem(arena: Arena) -> tuple[str, str] | None:
    """The first geometric problem of ``arena`` as (place, problem), or None.

    Checks: no zero-length wall segment; the start disc (35 mm) neither
    inside nor touching a wall nor overlapping a cylinder; no cylinder
    crossing or touching a wall; no two cylinders overlapping.
    """
    for i, line in enumerate(arena.polylines):
        for j, (a, b) in enumerate(zip(line, line[1:])):
            if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-9:
                return (
                    f"walls[{i}][{j + 1}]",
                    f"zero-length wall segment (same point as walls[{i}][{j}], {a[0]:g}, {a[1]:g})",
                )
    s = arena.start
    for i, line in enumerate(arena.polylines):
        for j, (a, b) in enumerate(zip(line, line[1:])):
            d = point_segment_distance(s.x, s.y, Segment(a[0], a[1], b[0], b[1]))
            if d <= ROBOT_RADIUS:
                return (
                    "start",
                    f"the robot (radius {ROBOT_RADIUS:g} mm) at ({s.x:g}, {s.y:g}) "
                    f"is inside or touching wall walls[{i}] segment {j} "
                    f"({d:.1f} mm from its centre)",
                )
    for k, c in enumerate(arena.cylinders):
        for i, line in enumerate(arena.polylines):
            for j, (a, b) in enumerate(zip(line, line[1:])):
                d = point_segment_distance(c.x, c.y, Segment(a[0], a[1], b[0], b[1]))
                if d <= c.radius:
                    return (
                        f"cylinders[{k}]",
                        f"cylinder at ({c.x:g}, {c.y:g}) radius {c.radius:g} "
                        f"is inside or touching wall walls[{i}] segment {j}",
                    )
        if math.hypot(c.x - s.x, c.y - s.y) <= c.radius + ROBOT_RADIUS:
            return (
                f"cylinders[{k}]",
                f"cylinder at ({c.x:g}, {c.y:g}) overlaps the robot's start pose",
            )
        for m in range(k):
            o = arena.cylinders[m]
            if math.hypot(c.x - o.x, c.y - o.y) <= c.radius + o.radius:
                return (f"cylinders[{k}]", f"cylinder overlaps cylinders[{m}]")
    return None


# --- reading and checking the JSON form -----------------------------------

_TOP_KEYS = {
    "version",
    "name",
    "description",
    "walls",
    "cylinders",
    "start",
    "regions",
    "lights",
    "variation",
}
_REQUIRED_TOP = ("version", "walls", "start")
_VARIATION_KEYS = {
    "wall_jitter_mm": "wall_jitter",
    "start_shift_mm": "start_shift",
    "start_turn_deg": "start_turn_deg",
    "cylinder_shift_mm": "cylinder_shift",
}


class _Reader:
    """Checks one arena document, raising ConfigError with source and place."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, place: str, problem: str) -> ConfigError:
        return ConfigError(f"arena {self.source}: {place}: {problem}.")

    def keys(self, obj: Any, place: str, allowed: set[str], required: tuple[str, ...] = ()) -> dict:
        if not isinstance(obj, dict):
            raise self.fail(place, f"expected an object, got {_kind(obj)}")
        unknown = sorted(set(obj) - allowed)
        if unknown:
            raise self.fail(
                place, f"unknown key {unknown[0]!r} (known: {', '.join(sorted(allowed))})"
            )
        for key in required:
            if key not in obj:
                raise self.fail(place, f"missing key {key!r}")
        return obj

    def number(
        self, value: Any, place: str, *, positive: bool = False, non_negative: bool = False
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(place, f"expected a number, got {_kind(value)}")
        if not math.isfinite(value):
            raise self.fail(place, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(place, f"must be > 0, got {value!r}")
        if non_negative and value < 0:
            raise self.fail(place, f"must be >= 0, got {value!r}")
        return float(value)

    def string(self, value: Any, place: str) -> str:
        if not isinstance(value, str):
            raise self.fail(place, f"expected a string, got {_kind(value)}")
        return value

    def array(self, value: Any, place: str, length: int | None = None) -> list:
        if not isinstance(value, list):
            raise self.fail(place, f"expected an array, got {_kind(value)}")
        if length is not None and len(value) != length:
            raise self.fail(place, f"expected {length} numbers, got {len(value)}")
        return value

    def point(self, value: Any, place: str) -> tuple[float, float]:
        xs = self.array(value, place, 2)
        return (self.number(xs[0], f"{place}[0]"), self.number(xs[1], f"{place}[1]"))

    def rect(self, value: Any, place: str) -> tuple[float, float, float, float]:
        xs = self.array(value, place, 4)
        x0, y0, x1, y1 = (self.number(x, f"{place}[{i}]") for i, x in enumerate(xs))
        if not (x0 < x1 and y0 < y1):
            raise self.fail(
                place, "a rectangle is [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax"
            )
        return (x0, y0, x1, y1)


def _kind(value: Any) -> str:
    return {
        dict: "an object",
        list: "an array",
        str: "a string",
        bool: "a boolean",
        type(None): "null",
        int: "a number",
        float: "a number",
    }.get(type(value), type(value).__name__)


def _read_walls(r: _Reader, doc: Any) -> tuple[tuple[tuple[float, float], ...], ...]:
    """``walls``: polylines of at least two points each, mm."""
    polylines = []
    for i, line in enumerate(r.array(doc, "walls")):
        points = r.array(line, f"walls[{i}]")
        if len(points) < 2:
            raise r.fail(f"walls[{i}]", f"a wall is a list of at least 2 points, got {len(points)}")
        polylines.append(tuple(r.point(p, f"walls[{i}][{j}]") for j, p in enumerate(points)))
    return tuple(polylines)


def _read_cylinders(r: _Reader, doc: Any) -> tuple[Cylinder, ...]:
    """``cylinders``: centres and radii, mm."""
    cylinders = []
    for k, c in enumerate(r.array(doc, "cylinders")):
        place = f"cylinders[{k}]"
        r.keys(c, place, {"x", "y", "radius"}, ("x", "y", "radius"))
        cylinders.append(
            Cylinder(
                r.number(c["x"], f"{place}.x"),
                r.number(c["y"], f"{place}.y"),
                r.number(c["radius"], f"{place}.radius", positive=True),
            )
        )
    return tuple(cylinders)


def _read_start(r: _Reader, doc: Any) -> Pose:
    """``start``: the robot's pose, mm and degrees (radians in the Pose)."""
    s = r.keys(doc, "start", {"x", "y", "heading_deg"}, ("x", "y", "heading_deg"))
    return Pose(
        r.number(s["x"], "start.x"),
        r.number(s["y"], "start.y"),
        _wrap(math.radians(r.number(s["heading_deg"], "start.heading_deg"))),
    )


def _read_regions(r: _Reader, region_doc: Any) -> tuple[Region, ...]:
    """``regions``: named rectangles and/or a point and heading (degrees)."""
    regions = []
    r.keys(region_doc, "regions", set(region_doc) if isinstance(region_doc, dict) else set())
    for rname, spec in region_doc.items():
        place = f"regions.{rname}"
        r.keys(spec, place, {"rects", "point", "heading_deg"})
        if "rects" not in spec and "point" not in spec:
            raise r.fail(place, "a region needs 'rects', 'point' or both")
        rects = tuple(
            r.rect(x, f"{place}.rects[{i}]")
            for i, x in enumerate(r.array(spec.get("rects", []), f"{place}.rects"))
        )
        point = r.point(spec["point"], f"{place}.point") if "point" in spec else None
        heading = (
            _wrap(math.radians(r.number(spec["heading_deg"], f"{place}.heading_deg")))
            if "heading_deg" in spec
            else None
        )
        regions.append(Region(rname, rects, point, heading))
    return tuple(regions)


def _read_lights(r: _Reader, doc: Any) -> tuple[Light, ...]:
    """``lights``: positions (mm) and non-negative intensities."""
    lights = []
    for k, light in enumerate(r.array(doc, "lights")):
        place = f"lights[{k}]"
        r.keys(light, place, {"x", "y", "intensity"}, ("x", "y", "intensity"))
        lights.append(
            Light(
                r.number(light["x"], f"{place}.x"),
                r.number(light["y"], f"{place}.y"),
                r.number(light["intensity"], f"{place}.intensity", non_negative=True),
            )
        )
    return tuple(lights)


def _read_variation(r: _Reader, doc: Any) -> Variation:
    """``variation``: how much each seed moves the arena (non-negative)."""
    vdoc = r.keys(doc, "variation", set(_VARIATION_KEYS))
    return Variation(
        **{
            _VARIATION_KEYS[k]: r.number(x, f"variation.{k}", non_negative=True)
            for k, x in vdoc.items()
        }
    )


def arena_from_dict(doc: Any, *, source: str = "<memory>", default_name: str = "arena") -> Arena:
    """Check an arena document (the parsed JSON) and build the :class:`Arena`.

    Raises ConfigError naming ``source``, the place (e.g. ``walls[2][1]``) and
    the problem, for: unknown keys, wrong types, a missing or unsupported
    version, walls of zero length, a start pose inside or touching a wall,
    cylinders inside walls or overlapping.
    """
    r = _Reader(source)
    r.keys(doc, "top level", _TOP_KEYS, _REQUIRED_TOP)
    version = doc["version"]
    if isinstance(version, bool) or version != ARENA_FORMAT_VERSION:
        raise r.fail(
            "version",
            f"unsupported arena format version {version!r} "
            f"(this program reads version {ARENA_FORMAT_VERSION})",
        )
    name = r.string(doc.get("name", default_name), "name")
    description = r.string(doc.get("description", ""), "description")

    arena = Arena(
        name=name,
        polylines=_read_walls(r, doc["walls"]),
        cylinders=_read_cylinders(r, doc.get("cylinders", [])),
        start=_read_start(r, doc["start"]),
        regions=_read_regions(r, doc.get("regions", {})),
        lights=_read_lights(r, doc.get("lights", [])),
        variation=_read_variation(r, doc.get("variation", {})),
        description=description,
        source=source,
    )
    problem = geometry_problem(arena)
    if problem is not None:
        raise r.fail(*problem)
    return arena


def load_arena(name_or_path: str | Path) -> Arena:
    """Load a built-in arena by name (one of :data:`ARENA_NAMES`) or an arena
    JSON file by path. ConfigError names the file, place and problem."""
    if isinstance(name_or_path, str) and name_or_path in ARENA_NAMES:
        built_in = resources.files("fakes").joinpath("arenas").joinpath(f"{name_or_path}.json")
        text = built_in.read_text("utf-8")
        return _parse(text, f"built-in {name_or_path!r}", name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        raise ConfigError(
            f"arena {str(name_or_path)!r} is neither a built-in arena "
            f"({', '.join(ARENA_NAMES)}) nor an existing file."
        )
    try:
        text = path.read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"arena file {str(path)!r}: cannot be read ({exc}).") from exc
    return _parse(text, f"file {str(path)!r}", path.stem)


def _parse(text: str, source: str, default_name: str) -> Arena:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"arena {source}: line {exc.lineno} column {exc.colno}: not valid JSON ({exc.msg})."
        ) from exc
    except RecursionError:
        raise ConfigError(f"arena {source}: nested too deeply to be an arena.") from None
    return arena_from_dict(doc, source=source, default_name=default_name)
