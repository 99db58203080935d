"""The simulated 2-D world: a Khepera II body in an arena.

:class:`World` is the body the simulated firmware drives (the ``Body``
protocol of docs/interfaces.md: wheel speeds in, encoder pulses and sensor
values out) and the ground truth and control API of teachers and tests
(pose, time, geometry, the teacher's hands). Pure computation: no clock, no
I/O; time passes only through :meth:`World.advance`.

Model and the choices made (units: mm, s, rad; x right, y up, heading
counter-clockwise from +x):

* Body: a 70 mm disc; wheels 53 mm apart (KiKS, pykhepera).
* Odometry: 0.08 mm per encoder pulse (RoadNarrows, Pyro), i.e. 12.5 pulses
  per mm, within "about 12 pulses per mm" and the one value that makes a
  ``D`` unit (1 pulse per 10 ms) exactly 8 mm/s, so ``D,10,10`` is 80 mm/s.
* Kinematics: for constant wheel speeds the robot moves on an exact circular
  arc (no Euler error), so a whole spin in place returns to the start pose.
* Encoders count wheel rotation: when a wall or a jammed cylinder blocks the
  robot, the wheels slip on the floor and keep counting. So ``H`` always
  agrees with the commanded speeds, as on a robot whose wheels spin against
  a wall, and odometry drifts from ground truth only in contact.
* Collisions: the disc never overlaps a wall. Blocked motion slides along
  the wall (the blocked component is removed); in a corner it stops. The
  robot pushes free cylinders; a cylinder never enters a wall or another
  cylinder, and a cylinder that cannot move stops the robot. The carried
  cylinder rides on the robot and is not an obstacle nor seen by the IR.
* Sensors (:mod:`fakes.sensors`) refresh every 20 ms of simulated time; a
  read returns the value of the latest refresh, computed lazily for the
  pose at that refresh instant. Moving the robot or a cylinder by hand
  (:meth:`World.place_robot`, the teacher's hands) counts as a refresh at
  once, so the sensors see the new scene at the next read.
* The person (:mod:`fakes.person`, ``hands=True``): stepped at every
  refresh, loads and unloads the cylinder when the robot waits where a
  person would act; its hand is a disc the IR sensors see while it works
  (:meth:`World.set_hand_bodies`), which nothing collides with.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from khepera import body
from khepera.errors import ConfigError

from . import sensors
from .arena import ROBOT_RADIUS, Arena, Cylinder, Pose, Segment, segment_crosses

__all__ = [
    "World",
    "Pose",
    "Cylinder",
    "Segment",
    "MM_PER_PULSE",
    "WHEEL_BASE",
    "SPEED_UNIT_PERIOD",
    "SENSOR_REFRESH",
    "REACH",
    "UNLOAD_GAP",
]

#: Distance the robot's wheel travels per encoder pulse, mm (:mod:`khepera.body`).
MM_PER_PULSE = body.MM_PER_PULSE
#: Distance between the wheels, mm (:mod:`khepera.body`).
WHEEL_BASE = body.WHEEL_BASE_MM
#: A speed of 1 is 1 pulse per this many seconds (10 ms).
SPEED_UNIT_PERIOD = 0.01
#: IR and ambient values refresh every 20 ms of simulated time.
SENSOR_REFRESH = 0.02
#: The teacher's hand reaches a cylinder whose surface is less than this far
#: from the robot's rim, mm, and within +-45 deg of the robot's heading.
REACH = 60.0
REACH_HALF_ANGLE = math.radians(45.0)
#: Gap between the robot's rim and a cylinder placed by :meth:`World.unload_cylinder`, mm.
UNLOAD_GAP = 1.0

#: Longest move the collision resolver takes at once, mm. Far below the
#: robot radius, so a zero-thickness wall can never be jumped over.
_SUBSTEP_MM = 2.0
#: Contacts are resolved to this much clearance, mm, so float rounding
#: never leaves a disc a hair inside a wall.
_SEPARATION = 1e-7
_TOLERANCE = 1e-6
_MAX_ITERATIONS = 10
_TIME_EPS = 1e-9


class World:
    """A Khepera II in an arena.

    Parameters:
        arena: the arena (see :func:`fakes.arena.load_arena`); it is used as
            given: vary it explicitly with ``arena.varied(seed)``.
        seed: seeds the per-sensor IR floors and the sensor noise.
        noise: scale of the sensor noise; 0 for noiseless sensors.
        hands: a :class:`fakes.person.Person` (seeded by ``seed``) stands by
            and loads / unloads the cylinder (``world.person``); False: none.
    """

    robot_radius = ROBOT_RADIUS

    # Set by _geometry_changed (which __init__ calls); declarations only.
    #: What the sensors see at the latest refresh: (refresh, edits, x, y,
    #: theta, discs); the readings' caches are keyed by this object.
    _snapshot: tuple[int, int, float, float, float, np.ndarray]
    _ir_cache_key: tuple[int, int, float, float, float, np.ndarray] | None
    _ambient_cache_key: tuple[int, int, float, float, float, np.ndarray] | None

    def __init__(self, arena: Arena, *, seed: int = 0, noise: float = 1.0, hands: bool = False):
        if not isinstance(arena, Arena):
            raise ConfigError(
                f"World needs an Arena (see fakes.arena.load_arena), got {type(arena).__name__}."
            )
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ConfigError(f"world seed must be an integer, got {seed!r}.")
        if (
            isinstance(noise, bool)
            or not isinstance(noise, (int, float))
            or not (math.isfinite(noise) and noise >= 0)
        ):
            raise ConfigError(f"world noise must be a finite number >= 0, got {noise!r}.")
        self.arena = arena
        self.seed = seed
        self.noise = float(noise)
        self._wall_rays = sensors.prepare_walls(
            np.array([tuple(s) for s in arena.walls], dtype=float)
        )
        # Per wall: start point, direction, 1 / squared length (arenas refuse
        # zero-length walls).
        self._wall_terms = tuple(
            (s.x1, s.y1, s.x2 - s.x1, s.y2 - s.y1, 1.0 / ((s.x2 - s.x1) ** 2 + (s.y2 - s.y1) ** 2))
            for s in arena.walls
        )
        self._floors = np.array(sensors.sensor_floors(seed), dtype=float)
        self._ir_cast = sensors.IrCast(self._wall_rays, self._floors)
        self._ir_noise = sensors.ir_noise(seed)
        self._ambient_noise = sensors.ambient_noise(seed)

        self._x, self._y, self._theta = arena.start
        self._cyl = [[c.x, c.y, c.radius] for c in arena.cylinders]
        self._carried: int | None = None
        self._left = self._right = self._v = self._w = 0.0
        self._still = True
        self._pulses_left = self._pulses_right = 0.0
        self._time = 0.0
        self._refresh = 0
        self._edits = 0
        self._circles = np.zeros((0, 3))
        self._jammed: tuple | None = None
        self._hands = np.zeros((0, 3))
        self._seen = self._circles
        self._seen_key: tuple[np.ndarray, np.ndarray] | None = None
        self.person = None
        if hands:
            from .person import Person

            self.person = Person(seed)
        self._geometry_changed()

    # --- Body protocol --------------------------------------------------

    def set_wheel_speeds(self, left: float, right: float) -> None:
        """Set the wheel speeds, pulses per 10 ms (1 = 8 mm/s)."""
        if not (math.isfinite(left) and math.isfinite(right)):
            raise ValueError(f"wheel speeds must be finite, got ({left!r}, {right!r})")
        self._left, self._right = left, right = float(left), float(right)
        # _move's linear (mm/s) and turn (rad/s) speeds, once per command
        # rather than once per step: the same expressions, the same floats.
        self._v = (left + right) * 0.5 * MM_PER_PULSE / SPEED_UNIT_PERIOD
        self._w = (right - left) * MM_PER_PULSE / SPEED_UNIT_PERIOD / WHEEL_BASE
        self._still = left == 0.0 and right == 0.0

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of simulated time pass at the current speeds."""
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"advance needs a finite dt >= 0 seconds, got {dt!r}")
        remaining = dt
        while remaining > _TIME_EPS:
            boundary = (self._refresh + 1) * SENSOR_REFRESH
            to_boundary = boundary - self._time
            if remaining >= to_boundary - _TIME_EPS:
                self._move(max(to_boundary, 0.0))
                self._time = boundary
                self._refresh += 1
                if self.person is not None:
                    self.person.step(self)
                self._snapshot = (
                    self._refresh,
                    self._edits,
                    self._x,
                    self._y,
                    self._theta,
                    self._view(),
                )
                remaining -= to_boundary
            else:
                self._move(remaining)
                self._time += remaining
                remaining = 0.0

    def wheel_pulses(self) -> tuple[float, float]:
        """Cumulative encoder pulses (left, right) since creation."""
        return (self._pulses_left, self._pulses_right)

    def proximity(self) -> tuple[int, ...]:
        """The eight IR proximity values, 0..1023 (higher = closer), of the
        latest 20 ms refresh."""
        if self._ir_cache_key is not self._snapshot:
            refresh, _, x, y, theta, circles = self._snapshot
            # = sensors.ir_values(x, y, theta, self._wall_rays, circles, self._floors, ...)
            self._ir_cache = self._ir_cast.values(
                x, y, theta, circles, z=self._ir_noise(refresh), noise=self.noise
            )
            self._ir_cache_key = self._snapshot
        return self._ir_cache

    def ambient(self) -> tuple[int, ...]:
        """The eight ambient-light values, 0..1023 (about 500 in the dark,
        lower = brighter), of the latest 20 ms refresh."""
        if self._ambient_cache_key is not self._snapshot:
            refresh, _, x, y, theta, _ = self._snapshot
            self._ambient_cache = sensors.ambient_values(
                x, y, theta, self.arena.lights, u=self._ambient_noise(refresh), noise=self.noise
            )
            self._ambient_cache_key = self._snapshot
        return self._ambient_cache

    # --- ground truth -----------------------------------------------------

    @property
    def pose(self) -> Pose:
        """The robot's true pose: x, y mm and heading rad in (-pi, pi]."""
        return Pose(self._x, self._y, self._theta)

    @property
    def time(self) -> float:
        """Simulated seconds since creation."""
        return self._time

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """The commanded wheel speeds (left, right), pulses per 10 ms."""
        return (self._left, self._right)

    @property
    def walls(self) -> tuple[Segment, ...]:
        return self.arena.walls

    @property
    def cylinders(self) -> tuple[Cylinder, ...]:
        """Every cylinder now; the carried one is at the robot's centre."""
        return tuple(
            Cylinder(self._x, self._y, r, True) if i == self._carried else Cylinder(x, y, r, False)
            for i, (x, y, r) in enumerate(self._cyl)
        )

    @property
    def carrying(self) -> bool:
        """True while a cylinder rides on the robot."""
        return self._carried is not None

    def sensor_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """IR rays of the latest refresh, for drawing: start points (n, 2) at
        the body's rim and end points (n, 2) at the hit or at the range limit,
        mm; ``n`` = 8 sensors x rays per sensor, sensor-major."""
        _, _, x, y, theta, circles = self._snapshot
        origins, directions = sensors.rays_in_world(x, y, theta)
        reach = np.minimum(
            sensors.ray_hits(origins, directions, self._wall_rays, circles),
            sensors.RAY_EXIT_RANGE + sensors.IR_RANGE,
        )
        starts = origins + directions * sensors.RAY_EXIT_RANGE[:, None]
        return starts, origins + directions * reach[:, None]

    # --- control: teacher's hands and placement ---------------------------

    def place_robot(self, pose: Pose | Iterable[float]) -> None:
        """Put the robot at ``pose`` (x mm, y mm, heading rad) by hand.
        ConfigError if it would overlap a wall or a cylinder."""
        x, y, theta = (float(v) for v in pose)
        if not all(math.isfinite(v) for v in (x, y, theta)):
            raise ConfigError(f"cannot place the robot at ({x}, {y}, {theta}): not finite.")
        if self._wall_distance(x, y) < ROBOT_RADIUS:
            raise ConfigError(f"cannot place the robot at ({x:g}, {y:g}): it would overlap a wall.")
        for i, (cx, cy, r) in enumerate(self._cyl):
            if i != self._carried and math.hypot(cx - x, cy - y) < ROBOT_RADIUS + r:
                raise ConfigError(
                    f"cannot place the robot at ({x:g}, {y:g}): it would overlap cylinder {i}."
                )
        self._x, self._y, self._theta = x, y, math.remainder(theta, math.tau)
        self._geometry_changed()

    def load_target(self) -> int | None:
        """Index (in :attr:`cylinders`) of the cylinder :meth:`load_cylinder`
        would lift now, or None."""
        if self._carried is not None:
            return None
        best, best_gap = None, REACH
        for i, (cx, cy, r) in enumerate(self._cyl):
            dx, dy = cx - self._x, cy - self._y
            gap = math.hypot(dx, dy) - ROBOT_RADIUS - r
            bearing = math.remainder(math.atan2(dy, dx) - self._theta, math.tau)
            if (
                gap < best_gap
                and abs(bearing) <= REACH_HALF_ANGLE
                and not self._wall_between(cx, cy)
            ):
                best, best_gap = i, gap
        return best

    def load_cylinder(self) -> bool:
        """The teacher lifts the cylinder in front of the robot onto it: the
        nearest free cylinder whose surface is within :data:`REACH` mm of the
        robot's rim, within +-45 deg of its heading and not behind a wall.
        False (nothing changes) when already carrying or none is in reach."""
        best = self.load_target()
        if best is None:
            return False
        self._carried = best
        self._geometry_changed()
        return True

    def unload_place(self) -> tuple[float, float] | None:
        """Where :meth:`unload_cylinder` would put the carried cylinder now
        (x, y mm), or None (not carrying, or the place is not free)."""
        if self._carried is None:
            return None
        r = self._cyl[self._carried][2]
        reach = ROBOT_RADIUS + r + UNLOAD_GAP
        cx = self._x + reach * math.sin(self._theta)
        cy = self._y - reach * math.cos(self._theta)
        if self._wall_distance(cx, cy) <= r or self._wall_between(cx, cy):
            return None
        for i, (ox, oy, orad) in enumerate(self._cyl):
            if i != self._carried and math.hypot(ox - cx, oy - cy) <= r + orad:
                return None
        return (cx, cy)

    def carried_radius(self) -> float | None:
        """Radius of the carried cylinder, mm, or None."""
        return None if self._carried is None else self._cyl[self._carried][2]

    def front_gap(self) -> float:
        """Distance from the robot's rim straight ahead to the first wall, mm."""
        dx, dy = math.cos(self._theta), math.sin(self._theta)
        best = math.inf
        for ax, ay, ex, ey, _ in self._wall_terms:
            denominator = dx * ey - dy * ex
            if abs(denominator) < 1e-12:
                continue
            wx, wy = ax - self._x, ay - self._y
            t = (wx * ey - wy * ex) / denominator
            u = (wx * dy - wy * dx) / denominator
            if t >= 0 and -1e-9 <= u <= 1 + 1e-9:
                best = min(best, t)
        return best - ROBOT_RADIUS

    def set_hand_bodies(self, discs) -> None:
        """The person's hand (and a block it holds) in the sensors' plane:
        discs (x, y, radius mm) the IR sensors see from the next read on;
        nothing collides with them. An empty sequence: no hand."""
        hands = np.array([tuple(map(float, d)) for d in discs], dtype=float).reshape(-1, 3)
        if hands.shape == self._hands.shape and np.array_equal(hands, self._hands):
            return
        self._hands = hands
        self._edits += 1
        self._snapshot = (self._refresh, self._edits, self._x, self._y, self._theta, self._view())
        self._ir_cache_key = None

    @property
    def hand_bodies(self) -> tuple[tuple[float, float, float], ...]:
        """The discs of :meth:`set_hand_bodies` now."""
        return tuple((x, y, r) for x, y, r in self._hands.tolist())

    def unload_cylinder(self) -> bool:
        """The teacher places the carried cylinder on the floor to the
        robot's right, :data:`UNLOAD_GAP` mm from its rim. False (nothing
        changes) when not carrying or that place is not free (a wall or a
        cylinder there, or a wall in between)."""
        place = self.unload_place()
        if place is None:
            return False
        cx, cy = place
        self._cyl[self._carried][:2] = [cx, cy]  # type: ignore[index]  # carrying: a place
        self._carried = None
        self._geometry_changed()
        return True

    def text_map(self, cols: int = 60, rows: int = 24) -> str:
        """A compact text picture: ``#`` walls, ``o`` cylinders, the robot as
        its heading glyph (``> ^ < v``). See :func:`fakes.render.text_map`."""
        from .render import text_map

        return text_map(self, cols=cols, rows=rows)

    # --- internals ----------------------------------------------------------

    def _geometry_changed(self) -> None:
        """Cylinders or the robot moved outside the kinematics: rebuild the
        sensors' view, count a refresh at once, and redo the clearance."""
        self._circles = np.array(
            [c for i, c in enumerate(self._cyl) if i != self._carried], dtype=float
        ).reshape(-1, 3)
        self._edits += 1
        self._snapshot = (self._refresh, self._edits, self._x, self._y, self._theta, self._view())
        self._ir_cache_key = self._ambient_cache_key = None
        self._update_clearance()

    def _view(self) -> np.ndarray:
        """The discs the IR sensors see: free cylinders and the hands."""
        if not len(self._hands):
            return self._circles
        key = self._seen_key
        if key is None or key[0] is not self._circles or key[1] is not self._hands:
            self._seen = np.vstack([self._circles, self._hands])
            self._seen_key = (self._circles, self._hands)  # the objects: ids can be reused
        return self._seen

    def _update_clearance(self) -> None:
        """Broad phase: how far the robot centre may go from here before it
        could touch anything, mm."""
        free = self._wall_distance(self._x, self._y) - ROBOT_RADIUS
        for i, (cx, cy, r) in enumerate(self._cyl):
            if i != self._carried:
                free = min(free, math.hypot(cx - self._x, cy - self._y) - ROBOT_RADIUS - r)
        self._anchor_x, self._anchor_y, self._free_travel = self._x, self._y, free

    def _wall_between(self, px: float, py: float) -> bool:
        """True when a wall separates the robot's centre from (px, py)."""
        return any(segment_crosses((self._x, self._y), (px, py), s) for s in self.arena.walls)

    def _wall_distance(self, px: float, py: float) -> float:
        return math.sqrt(self._nearest_wall(px, py)[0])

    def _nearest_wall(self, px: float, py: float) -> tuple[float, float, float]:
        """Squared distance from (px, py) to the nearest wall, and the vector
        from that wall's nearest point to (px, py). Plain Python: for the
        tens of walls of an arena it is several times faster than numpy on
        a single point, and the firmware calls this every 10 ms near walls."""
        best, best_dx, best_dy = math.inf, 0.0, 0.0
        for ax, ay, ex, ey, inv_ee in self._wall_terms:
            tx, ty = px - ax, py - ay
            t = (tx * ex + ty * ey) * inv_ee
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
            dx, dy = tx - t * ex, ty - t * ey
            d2 = dx * dx + dy * dy
            if d2 < best:
                best, best_dx, best_dy = d2, dx, dy
        return best, best_dx, best_dy

    def _push_out_of_walls(self, px: float, py: float, radius: float) -> tuple[float, float, bool]:
        """Move a disc at (px, py) out of the wall it penetrates deepest."""
        d2, dx, dy = self._nearest_wall(px, py)
        d = math.sqrt(d2)
        depth = radius - d
        if depth <= 0:
            return px, py, False
        if d < 1e-12:  # centre on the wall: no side to push to
            return px, py, True
        k = (depth + _SEPARATION) / d
        return px + dx * k, py + dy * k, True

    def _move(self, dt: float) -> None:
        """Drive for ``dt`` s at the current wheel speeds."""
        if self._still or dt <= 0.0:
            return
        left, right = self._left, self._right
        self._pulses_left += left * dt / SPEED_UNIT_PERIOD
        self._pulses_right += right * dt / SPEED_UNIT_PERIOD
        v, w = self._v, self._w  # mm/s, rad/s (set_wheel_speeds)
        travel = abs(v) * dt
        x, y, theta = self._x, self._y, self._theta
        if math.hypot(x - self._anchor_x, y - self._anchor_y) + travel < self._free_travel:
            self._x, self._y, self._theta = _arc(x, y, theta, v, w, dt)
            return
        # A robot jammed (say, pushing a block into a corner) stays jammed
        # while its pose, speeds and surroundings stay the same: skip the
        # solver, which would only find the same nothing again.
        attempt = (
            x,
            y,
            theta,
            left,
            right,
            round(dt, 9),
            self._edits,
        )  # dt to 1 ns: refresh splits jitter it
        if attempt == self._jammed:
            return
        steps = max(1, math.ceil(travel / _SUBSTEP_MM))
        h = dt / steps
        cylinders_before = self._circles
        for _ in range(steps):
            nx, ny, ntheta = _arc(self._x, self._y, self._theta, v, w, h)
            self._theta = ntheta  # turning a disc about its centre never collides
            self._settle(nx, ny)
        if (self._x, self._y, self._theta) == (x, y, theta) and self._circles is cylinders_before:
            self._jammed = attempt
        self._update_clearance()

    def _settle(self, px: float, py: float) -> None:
        """Try to move the robot centre to (px, py): slide off walls, push
        free cylinders, let jammed cylinders push back. If no consistent
        arrangement is found the robot and cylinders stay where they were."""
        free = [i for i in range(len(self._cyl)) if i != self._carried]
        pos = {i: (self._cyl[i][0], self._cyl[i][1]) for i in free}
        moved: set[int] = set()
        R = ROBOT_RADIUS
        for _ in range(_MAX_ITERATIONS):
            changed = False
            px, py, hit = self._push_out_of_walls(px, py, R)
            changed |= hit
            for i in free:  # the robot pushes cylinders
                cx, cy = pos[i]
                pushed = _separate(px, py, cx, cy, R + self._cyl[i][2])
                if pushed is not None:
                    pos[i] = pushed
                    moved.add(i)
                    changed = True
            for i in list(moved):  # pushed cylinders push others
                for j in free:
                    if j != i:
                        pushed = _separate(*pos[i], *pos[j], self._cyl[i][2] + self._cyl[j][2])
                        if pushed is not None:
                            pos[j] = pushed
                            moved.add(j)
                            changed = True
            for i in moved:  # walls stop cylinders
                cx, cy, hit = self._push_out_of_walls(*pos[i], self._cyl[i][2])
                if hit:
                    pos[i] = (cx, cy)
                    changed = True
            for i in moved:  # a stopped cylinder stops the robot
                pushed = _separate(*pos[i], px, py, R + self._cyl[i][2])
                if pushed is not None:
                    px, py = pushed
                    changed = True
            if not changed:
                break
        if not self._consistent(px, py, pos):
            return
        if moved:
            for i in moved:
                self._cyl[i][:2] = pos[i]
            self._circles = np.array([self._cyl[i] for i in free], dtype=float).reshape(-1, 3)
        self._x, self._y = px, py

    def _consistent(self, px: float, py: float, pos: dict[int, tuple[float, float]]) -> bool:
        """No disc overlaps a wall or another disc (within float tolerance)."""
        if self._wall_distance(px, py) < ROBOT_RADIUS - _TOLERANCE:
            return False
        items = list(pos.items())
        for k, (i, (cx, cy)) in enumerate(items):
            r = self._cyl[i][2]
            if math.hypot(cx - px, cy - py) < ROBOT_RADIUS + r - _TOLERANCE:
                return False
            if self._wall_distance(cx, cy) < r - _TOLERANCE:
                return False
            for j, (ox, oy) in items[:k]:
                if math.hypot(cx - ox, cy - oy) < r + self._cyl[j][2] - _TOLERANCE:
                    return False
        return True


def _arc(
    x: float, y: float, theta: float, v: float, w: float, dt: float
) -> tuple[float, float, float]:
    """Exact differential-drive motion for ``dt`` s at linear speed ``v``
    mm/s and turn rate ``w`` rad/s: a circular arc (a line when w = 0)."""
    if abs(w) < 1e-9:
        return x + v * math.cos(theta) * dt, y + v * math.sin(theta) * dt, theta
    end = theta + w * dt
    k = v / w
    return (
        x + k * (math.sin(end) - math.sin(theta)),
        y - k * (math.cos(end) - math.cos(theta)),
        math.remainder(end, math.tau),
    )


def _separate(
    fx: float, fy: float, mx: float, my: float, reach: float
) -> tuple[float, float] | None:
    """If the disc at (mx, my) is closer than ``reach`` to the fixed one at
    (fx, fy), where it must move to (straight away from it); else None."""
    dx, dy = mx - fx, my - fy
    d = math.hypot(dx, dy)
    if d >= reach:
        return None
    if d < 1e-12:
        return (mx + reach + _SEPARATION, my)
    k = (reach + _SEPARATION) / d
    return (fx + dx * k, fy + dy * k)
