"""Sensor models of the simulated Khepera II: eight IR proximity sensors and
the same eight sensors read as ambient light.

Pure functions and small classes over numpy arrays; no I/O. The world
(:mod:`fakes.world`) calls them lazily, only when a value is read, for the
pose of the latest 20 ms refresh.

IR proximity, per sensor:

* Pose: the Pyro simulator / Player table (x forward, y left, mm), see
  :data:`SENSOR_POSES`.
* Cone: :data:`RAYS_PER_SENSOR` rays spread evenly over
  +-:data:`CONE_HALF_ANGLE_DEG`, weighted 1, 2, 3, 2, 1 (a lobe that sees
  best straight ahead), each cast against walls and free cylinders.
* Range: measured from where the ray leaves the 70 mm body, because the
  response curve gives the distance from the robot to the obstacle (a robot
  20 mm from a wall reads about 450 on the sensors that face it).
* Response: :data:`RESPONSE_CURVE` (RoadNarrows' default calibration, white
  paper), linear in between, 1023 at contact, 0 beyond 120 mm. The cone's
  value is the weighted mean of its rays' responses.
* Floor: the reading with nothing in range, seeded per sensor in
  :data:`FLOOR_RANGE`; an obstacle whose response is below the floor reads
  the floor (real Khepera II logs show such floors, 20..150).
* Noise: Gaussian, sigma = ``noise`` * (2 + 2 % of the value) counts; the
  result is rounded and clipped to 0..1023.

Ambient light, per sensor: 500 in the dark, towards 50 in bright light:
``value = 50 + 450 / (1 + b)`` with brightness
``b = sum over lights of intensity * max(0, cos(angle off the sensor axis)) / (1 + (d / 100 mm)^2)``
(no shadows: walls do not block light), times a uniform noise factor in
1 +- 5 % * ``noise``.

Noise is a pure function of (seed, refresh index, sensor): blocks of refreshes
draw from a counter-based generator (Philox) keyed by the seed with the block
index as counter (:class:`RefreshNoise`), so a value never depends on when,
or how often, it is read.
"""

from __future__ import annotations

import math
from typing import NamedTuple
from collections.abc import Sequence

import numpy as np

from khepera.body import IR_SENSOR_POSES

from .arena import Light, ROBOT_RADIUS, Segment, point_segment_distance

#: IR sensor poses in the robot frame: (x mm forward, y mm left, direction
#: deg), sensors 0..7: the robot's published ones (:mod:`khepera.body`).
SENSOR_POSES = IR_SENSOR_POSES
SENSOR_COUNT = len(SENSOR_POSES)
RAYS_PER_SENSOR = 5
CONE_HALF_ANGLE_DEG = 15.0
#: Weights of the rays across the cone, edge to edge.
RAY_WEIGHTS = (1.0, 2.0, 3.0, 2.0, 1.0)
#: IR response: (distance mm from the body, value). RoadNarrows' default
#: calibration from 10 to 100 mm; 1023 at contact and 0 at 120 mm added.
RESPONSE_CURVE = (
    (0.0, 1023.0),
    (10.0, 1000.0),
    (20.0, 450.0),
    (30.0, 275.0),
    (40.0, 190.0),
    (50.0, 150.0),
    (60.0, 125.0),
    (80.0, 100.0),
    (100.0, 80.0),
    (120.0, 0.0),
)
#: Beyond this distance from the body an IR sensor sees nothing, mm.
IR_RANGE = RESPONSE_CURVE[-1][0]
#: Per-sensor floor (reading with nothing in range), inclusive range drawn
#: from the seed.
FLOOR_RANGE = (20, 60)
#: IR noise: sigma = noise * (IR_NOISE_COUNTS + IR_NOISE_FRACTION * value).
IR_NOISE_COUNTS = 2.0
IR_NOISE_FRACTION = 0.02
SENSOR_MAX = 1023
AMBIENT_DARK = 500.0
AMBIENT_BRIGHT = 50.0
AMBIENT_NOISE_FRACTION = 0.05
#: Distance at which a light's brightness halves, mm.
LIGHT_FALLOFF_MM = 100.0

_CURVE_D = np.array([d for d, _ in RESPONSE_CURVE])
_CURVE_V = np.array([v for _, v in RESPONSE_CURVE])
_STREAM_IR, _STREAM_AMBIENT = 0, 1


def ir_response(distance_mm: np.ndarray | float) -> np.ndarray:
    """IR value (0..1023, float) for a distance in mm from the body;
    0 beyond :data:`IR_RANGE` (no obstacle = ``inf``)."""
    return np.interp(distance_mm, _CURVE_D, _CURVE_V, right=0.0)


def _ray_geometry() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Robot-frame ray origins (n, 2), unit directions (n, 2), the range at
    which each ray leaves the body disc (n,), and the cone weights (n, 8)."""
    offsets = np.linspace(-CONE_HALF_ANGLE_DEG, CONE_HALF_ANGLE_DEG, RAYS_PER_SENSOR)
    origins, directions = [], []
    for sx, sy, angle in SENSOR_POSES:
        for off in offsets:
            a = math.radians(angle + off)
            origins.append((sx, sy))
            directions.append((math.cos(a), math.sin(a)))
    o = np.array(origins)
    d = np.array(directions)
    od = np.sum(o * d, axis=1)
    exit_range = -od + np.sqrt(od * od - (np.sum(o * o, axis=1) - ROBOT_RADIUS**2))
    # (n rays, 8 sensors): each sensor's value is the weighted mean of its rays.
    w = np.kron(np.eye(SENSOR_COUNT), (np.array(RAY_WEIGHTS) / sum(RAY_WEIGHTS))[:, None])
    return o, d, exit_range, w


RAY_ORIGINS, RAY_DIRECTIONS, RAY_EXIT_RANGE, _CONE_WEIGHTS = _ray_geometry()


def rays_in_world(x: float, y: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """World-frame ray origins and unit directions, (n, 2) each, for the
    robot at (x, y) mm heading ``theta`` rad."""
    c, s = math.cos(theta), math.sin(theta)
    rotation = np.array([[c, s], [-s, c]])  # row vectors: [x y] @ rotation
    return RAY_ORIGINS @ rotation + (x, y), RAY_DIRECTIONS @ rotation


class WallTerms(NamedTuple):
    """Walls prepared for :func:`ray_hits` (build with :func:`prepare_walls`):
    the ray-segment intersection written as matrix products, so a whole
    cone of rays costs a few numpy calls whatever the number of walls."""

    cross_e: np.ndarray  # (2, m): [ey; -ex], so v @ cross_e = v x e
    cross_a: np.ndarray  # (2, m): [ay; -ax], so v @ cross_a = v x a
    a_cross_e: np.ndarray  # (m,): a x e
    count: int  # type: ignore[assignment]  # hides tuple.count, which nothing calls
    # The same terms as rows, one per wall, for products laid out (walls,
    # rays): numpy reduces a C-ordered array along its first axis several
    # times faster than along its last, and its per-call cost dominates.
    rows_cross_e: np.ndarray | None = None  # (m, 2)
    rows_cross_a: np.ndarray | None = None  # (m, 2)
    rows_a_cross_e: np.ndarray | None = None  # (m, 1)


def prepare_walls(segments: np.ndarray) -> WallTerms:
    """``segments``: (m, 4) rows x1, y1, x2, y2 in mm."""
    segments = np.asarray(segments, dtype=float).reshape(-1, 4)
    ax, ay = segments[:, 0], segments[:, 1]
    ex, ey = segments[:, 2] - ax, segments[:, 3] - ay
    cross_e, cross_a, a_cross_e = np.array([ey, -ex]), np.array([ay, -ax]), ax * ey - ay * ex
    return WallTerms(
        cross_e,
        cross_a,
        a_cross_e,
        len(segments),
        np.ascontiguousarray(cross_e.T),
        np.ascontiguousarray(cross_a.T),
        a_cross_e[:, None],
    )


def _wall_rows(walls: WallTerms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cross_e, cross_a, a_cross_e = walls.rows_cross_e, walls.rows_cross_a, walls.rows_a_cross_e
    if cross_e is None:  # built by hand, not by prepare_walls
        cross_e, cross_a = walls.cross_e.T, walls.cross_a.T
        a_cross_e = walls.a_cross_e[:, None]
    # (prepare_walls sets the three rows together, so none is None here)
    return cross_e, cross_a, a_cross_e  # type: ignore[return-value]


class HeadingTerms(NamedTuple):
    """The parts of :func:`ray_hits` that depend on the rays' directions
    and the walls only, not on where the rays start: the same for every
    pose with the same heading (:func:`heading_terms`)."""

    directions: np.ndarray  # (n, 2)
    inverse: np.ndarray  # (m, n): 1 / (d x e), NaN for parallel
    neg_cross_a_d: np.ndarray  # (m, n): -(d x a) written as -(cross_a @ d)


def heading_terms(directions: np.ndarray, walls: WallTerms) -> HeadingTerms:
    """:class:`HeadingTerms` of unit ``directions`` (n, 2) among ``walls``."""
    d_t = directions.T
    if not walls.count:
        empty = np.zeros((0, len(directions)))
        return HeadingTerms(directions, empty, empty)
    cross_e, cross_a, _ = _wall_rows(walls)
    denom = cross_e @ d_t
    # A ray parallel to a wall (d x e = 0) never hits it: NaN fails every
    # comparison in ray_hits, without the cost of a floating-point warning.
    inverse = 1.0 / np.where(denom == 0.0, np.nan, denom)
    return HeadingTerms(directions, inverse, -(cross_a @ d_t))


def ray_hits(
    origins: np.ndarray,
    directions: np.ndarray,
    walls: WallTerms,
    circles: np.ndarray,
    heading: HeadingTerms | None = None,
) -> np.ndarray:
    """Range (mm) along each ray to the nearest wall or circle; ``inf`` if none.

    ``origins``, ``directions``: (n, 2), directions of unit length.
    ``walls``: from :func:`prepare_walls`. ``circles``: (k, 3) rows x, y, r.
    ``heading``: :func:`heading_terms` of these ``directions`` and ``walls``
    if already known (computed here otherwise).
    """
    # Laid out (obstacles, rays), each entry computed by the same operations
    # in the same order as ray by ray (bit-identical ranges).
    o_t, d_t = origins.T, directions.T
    if walls.count:
        if heading is None:
            heading = heading_terms(directions, walls)
        cross_e, _, a_cross_e = _wall_rows(walls)
        inverse = heading.inverse
        # o + t d = a + u e, with p x q = px qy - py qx:
        # t = (a - o) x e / (d x e), u = (a - o) x d / (d x e).
        # o x d = ox dy - oy dx, both products in one call on d's swapped columns
        products = origins * directions[:, ::-1]
        o_cross_d = products[:, 0] - products[:, 1]
        t = (a_cross_e - cross_e @ o_t) * inverse
        u = (heading.neg_cross_a_d - o_cross_d) * inverse
        # A hit: t >= 0 and 0 <= u <= 1. min(t, u) >= 0 is t >= 0 and u >= 0
        # in one call fewer (a NaN fails both, as it fails each).
        hit = np.minimum(t, u) >= 0
        hit &= u <= 1
        best = np.where(hit, t, np.inf).min(axis=0)
    else:
        best = np.full(len(origins), np.inf)
    if len(circles):
        # Ray origins lie inside the robot's body, so outside every cylinder:
        # the first root of |o + t d - c| = r is the hit, when it is ahead.
        ocx = o_t[0] - circles[:, 0:1]
        ocy = o_t[1] - circles[:, 1:2]
        b = ocx * d_t[0] + ocy * d_t[1]
        disc = b * b - (ocx * ocx + ocy * ocy - circles[:, 2:3] ** 2)
        near = -b - np.sqrt(np.maximum(disc, 0.0))
        # disc >= 0 and near >= 0, as min(disc, near) >= 0 (see the walls)
        t = np.where(np.minimum(disc, near) >= 0, near, np.inf)
        best = np.minimum(best, t.min(axis=0))
    return best


class HeadingCache:
    """The rotation and :class:`HeadingTerms` of the last heading cast, for
    one set of walls: a robot driving straight, or standing still, keeps its
    heading bit for bit from one 20 ms refresh to the next (the kinematics
    turn it only when the wheels differ), so most refreshes skip a third of
    the ray casting. The values are the very arrays the uncached cast would
    compute, so the readings are identical."""

    def __init__(self, walls: WallTerms):
        self.walls = walls
        self._theta: float | None = None
        self._rotation: np.ndarray | None = None
        self._terms: HeadingTerms | None = None
        self._rotated_origins: np.ndarray | None = None

    def get(self, theta: float) -> tuple[np.ndarray, HeadingTerms]:
        """(rotation, heading terms) of heading ``theta`` rad."""
        if theta != self._theta or self._terms is None:
            c, s = math.cos(theta), math.sin(theta)
            rotation = np.array([[c, s], [-s, c]])  # as rays_in_world
            self._terms = heading_terms(RAY_DIRECTIONS @ rotation, self.walls)
            self._rotated_origins = RAY_ORIGINS @ rotation
            self._rotation, self._theta = rotation, theta
        return self._rotation, self._terms  # type: ignore[return-value]  # set with _terms

    def rays(self, x: float, y: float, theta: float) -> tuple[np.ndarray, HeadingTerms]:
        """(origins, heading terms) of a robot at (x, y) mm heading ``theta``
        rad: the origins of :func:`rays_in_world`, ``RAY_ORIGINS @ rotation
        + (x, y)``, with the product kept per heading as the terms are."""
        _, terms = self.get(theta)
        return self._rotated_origins + (x, y), terms  # type: ignore[operator]  # set by get


def noise_generator(seed: int, block: int, stream: int) -> np.random.Generator:
    """The generator of one block of refreshes: Philox keyed by ``seed``, with
    the block index and the stream in the high words of the counter, so each
    block has its own part of the sequence whatever the reading order."""
    counter = np.array([0, block % 2**64, stream, 0], dtype=np.uint64)
    return np.random.Generator(np.random.Philox(key=seed % 2**64, counter=counter))


class RefreshNoise:
    """Noise for each 20 ms refresh: eight values per refresh index, a pure
    function of (seed, stream, refresh index). Drawn :data:`BLOCK` refreshes
    at a time (one generator per block), because building a generator costs
    more than the draws of a whole block.

    ``kind``: ``"normal"`` (standard normal) or ``"uniform"`` (in [-1, 1)).
    """

    BLOCK = 512

    def __init__(self, seed: int, stream: int, kind: str):
        if kind not in ("normal", "uniform"):
            raise ValueError(f"noise kind must be 'normal' or 'uniform', got {kind!r}")
        self.seed, self.stream, self.kind = seed, stream, kind
        self._block_index: int | None = None
        self._block = np.zeros((0, SENSOR_COUNT))

    def __call__(self, refresh_index: int) -> np.ndarray:
        block, offset = divmod(refresh_index, self.BLOCK)
        if block != self._block_index:
            rng = noise_generator(self.seed, block, self.stream)
            shape = (self.BLOCK, SENSOR_COUNT)
            self._block = (
                rng.standard_normal(shape)
                if self.kind == "normal"
                else rng.uniform(-1.0, 1.0, shape)
            )
            self._block_index = block
        return self._block[offset]


def ir_noise(seed: int) -> RefreshNoise:
    """The IR noise of robot ``seed`` (standard normal per refresh and sensor)."""
    return RefreshNoise(seed, _STREAM_IR, "normal")


def ambient_noise(seed: int) -> RefreshNoise:
    """The ambient-light noise of robot ``seed`` (uniform in [-1, 1))."""
    return RefreshNoise(seed, _STREAM_AMBIENT, "uniform")


def sensor_floors(seed: int) -> tuple[int, ...]:
    """The eight per-sensor IR floors of robot ``seed``, in :data:`FLOOR_RANGE`."""
    rng = noise_generator(seed, 0, 2)
    lo, hi = FLOOR_RANGE
    return tuple(int(v) for v in rng.integers(lo, hi + 1, SENSOR_COUNT))


def ir_values(
    x: float,
    y: float,
    theta: float,
    walls: WallTerms,
    circles: np.ndarray,
    floors: np.ndarray | Sequence[int],
    *,
    z: np.ndarray | None = None,
    noise: float = 1.0,
    cache: HeadingCache | None = None,
) -> tuple[int, ...]:
    """The eight IR proximity values (ints 0..1023) of a robot at (x, y) mm,
    heading ``theta`` rad, among ``walls`` (:func:`prepare_walls`) and free cylinders
    ``circles`` (k, 3). ``z``: eight standard normal draws for this refresh
    (:func:`ir_noise`), scaled by ``noise``; None for no noise. ``cache``: a
    :class:`HeadingCache` of these ``walls`` kept between calls (the same
    values, faster while the heading repeats)."""
    if cache is not None and cache.walls is walls:
        origins, heading = cache.rays(x, y, theta)
        directions = heading.directions
    else:
        origins, directions = rays_in_world(x, y, theta)
        heading = None
    circles = _circles_in_range(x, y, circles)
    clean = _cone_means(ray_hits(origins, directions, walls, circles, heading))
    return _readings(clean, floors, z, noise)


def _circles_in_range(x: float, y: float, circles: np.ndarray) -> np.ndarray:
    """The cylinders in IR range of a robot at (x, y), the only ones cast
    against (plain Python: there are a few, and numpy's per-call cost
    dominates)."""
    if len(circles):
        near = [
            i
            for i, (cx, cy, r) in enumerate(circles.tolist())
            if (cx - x) ** 2 + (cy - y) ** 2 < (ROBOT_RADIUS + IR_RANGE + r) ** 2
        ]
        if len(near) < len(circles):
            circles = circles[near]
    return circles


def _cone_means(hits: np.ndarray) -> np.ndarray:
    """The eight sensors' weighted mean responses to the ray ranges ``hits``."""
    # (No clamp of the ranges inside the body to 0 first: the response curve
    # starts at 0 mm, and np.interp answers its first value, 1023, below it.)
    return ir_response(hits - RAY_EXIT_RANGE) @ _CONE_WEIGHTS


def _readings(
    clean: np.ndarray, floors: np.ndarray | Sequence[int], z: np.ndarray | None, noise: float
) -> tuple[int, ...]:
    """The eight readings from the noise-free cone means: at least the
    floors, plus the noise, rounded and clipped."""
    clean = np.maximum(clean, floors)
    if z is not None and noise:
        clean = clean + z * noise * (IR_NOISE_COUNTS + IR_NOISE_FRACTION * clean)
    return _counts(clean)


#: Farthest from the robot's centre a ray can hit a wall and still read more
#: than 0, mm: its origin's distance from the centre, plus its range inside
#: the body, plus :data:`IR_RANGE`; and 1 mm to spare for rounding.
CAST_REACH = (
    float(np.max(np.hypot(RAY_ORIGINS[:, 0], RAY_ORIGINS[:, 1]) + RAY_EXIT_RANGE)) + IR_RANGE + 1.0
)
_NO_WALLS = prepare_walls(np.zeros((0, 4)))


class IrCast:
    """The IR readings of a robot among one arena's walls, as
    :func:`ir_values` gives them with a :class:`HeadingCache`, bit for bit,
    skipping the casts that cannot change them:

    * A ray reads 0 when its nearest hit is :data:`IR_RANGE` or more beyond
      the body, so a wall farther than :data:`CAST_REACH` from the robot's
      centre never changes a reading. With no wall that near (a list kept
      while the robot stays within ``slack`` mm of where it was drawn up)
      the walls are left out of the cast; with no cylinder in range either,
      every ray reads 0, every weighted mean is 0 and the cast is skipped.
    * Standing still (the same pose, the same obstacle array) the noise-free
      means are those of the last cast; only the noise is drawn anew.

    ``floors``: the eight floors; ``circles`` passed to :meth:`values` must
    not be changed in place between calls (the world replaces its arrays).
    """

    def __init__(
        self, walls: WallTerms, floors: Sequence[float] | np.ndarray, *, slack: float = 100.0
    ):
        self.walls = walls
        self.floors = np.array(floors, dtype=float)
        self._cache = HeadingCache(walls)
        # Each wall as a segment, from the terms (cross_a = [ay; -ax],
        # cross_e = [ey; -ex]): only for the distance cull.
        self._segments = [
            Segment(ax, ay, ax + ex, ay + ey)
            for ax, ay, ex, ey in zip(
                (-walls.cross_a[1]).tolist(),
                walls.cross_a[0].tolist(),
                (-walls.cross_e[1]).tolist(),
                walls.cross_e[0].tolist(),
            )
        ]
        self._slack = slack
        self._anchor: tuple[float, float] | None = None
        self._walls_near = False
        self._last_key: tuple | None = None
        self._last_circles: np.ndarray | None = None
        self._last_clean = np.zeros(SENSOR_COUNT)

    def values(
        self,
        x: float,
        y: float,
        theta: float,
        circles: np.ndarray,
        *,
        z: np.ndarray | None = None,
        noise: float = 1.0,
    ) -> tuple[int, ...]:
        """``ir_values(x, y, theta, walls, circles, floors, z=z, noise=noise)``."""
        key = (x, y, theta)
        if key != self._last_key or circles is not self._last_circles:
            self._last_clean = self._cone_means(x, y, theta, circles)
            self._last_key, self._last_circles = key, circles
        return _readings(self._last_clean, self.floors, z, noise)

    def _cone_means(self, x: float, y: float, theta: float, circles: np.ndarray) -> np.ndarray:
        walls = self.walls if self._any_wall_near(x, y) else _NO_WALLS
        circles = _circles_in_range(x, y, circles)
        if not walls.count and not len(circles):
            return np.zeros(SENSOR_COUNT)  # every ray reads 0, and so does every cone
        origins, heading = self._cache.rays(x, y, theta)
        return _cone_means(
            ray_hits(origins, heading.directions, walls, circles, heading if walls.count else None)
        )

    def _any_wall_near(self, x: float, y: float) -> bool:
        """False only when no wall is within :data:`CAST_REACH` of (x, y)."""
        anchor = self._anchor
        if anchor is None or (x - anchor[0]) ** 2 + (y - anchor[1]) ** 2 > self._slack**2:
            # Near the anchor, within slack of it: so no wall this far from
            # the anchor can be within CAST_REACH of the robot.
            limit = CAST_REACH + self._slack
            self._walls_near = any(
                point_segment_distance(x, y, segment) < limit for segment in self._segments
            )
            self._anchor = (x, y)
        return self._walls_near


def _counts(values: np.ndarray) -> tuple[int, ...]:
    """Round to the A/D converter's integers, 0..1023."""
    return tuple(np.rint(np.minimum(np.maximum(values, 0.0), SENSOR_MAX)).astype(np.int64).tolist())


def ambient_values(
    x: float,
    y: float,
    theta: float,
    lights: Sequence[Light],
    *,
    u: np.ndarray | None = None,
    noise: float = 1.0,
) -> tuple[int, ...]:
    """The eight ambient-light values (ints, lower = brighter, ~500 dark) of a
    robot at (x, y) mm heading ``theta`` rad. ``u``: eight uniform draws in
    [-1, 1) for this refresh (:func:`ambient_noise`), scaled by ``noise``;
    None for no noise."""
    brightness = np.zeros(SENSOR_COUNT)
    if lights:
        c, s = math.cos(theta), math.sin(theta)
        poses = np.array(SENSOR_POSES)
        px = x + c * poses[:, 0] - s * poses[:, 1]
        py = y + s * poses[:, 0] + c * poses[:, 1]
        axis = theta + np.radians(poses[:, 2])
        for light in lights:
            vx, vy = light.x - px, light.y - py
            d = np.hypot(vx, vy)
            with np.errstate(divide="ignore", invalid="ignore"):
                facing = np.where(d > 0, (vx * np.cos(axis) + vy * np.sin(axis)) / d, 1.0)
            brightness += (
                light.intensity * np.maximum(facing, 0.0) / (1.0 + (d / LIGHT_FALLOFF_MM) ** 2)
            )
    value = AMBIENT_BRIGHT + (AMBIENT_DARK - AMBIENT_BRIGHT) / (1.0 + brightness)
    if u is not None and noise:
        value = value * (1.0 + AMBIENT_NOISE_FRACTION * noise * u)
    return _counts(value)
