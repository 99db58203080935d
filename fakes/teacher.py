"""Scripted demonstrators: a person teleoperating the simulated robot.

A :class:`Teacher` is a :class:`khepera.stream.Controller` for the paper's
load-transport-unload task (section V, Figure 1) in the ``ltu`` arena. It
plays what a person at the keyboard does: it watches the robot (ground
truth: ``world.pose``, the walls, the cylinders, as a person in the room
sees them), and each stage presses one key of the teleoperation key map, so
every action is one of :data:`khepera.events.DEFAULT_ACTIONS`, sent by the
sensor-motor loop over the serial protocol. Its hands do three things only:
put the robot at the start of a demonstration (:meth:`World.place_robot`),
lift the cylinder onto the stopped robot (:meth:`World.load_cylinder`) and
put it down to the robot's right (:meth:`World.unload_cylinder`). It marks
every stage with the skill(s) it is showing (the recognition template).

Demonstrations (``Teacher(skill, ...)``):

* ``"load"``: start in the corridor below the loading position, drive up to
  the cylinder, stop close to it, wait, the hands load it, wait, turn
  around, drive back some way, stop.
* ``"corridor"``: a pass along the corridor in one direction (down from
  the loading end to the unloading room, or up), through the turn.
* ``"unload"``: start in the lower corridor carrying the cylinder, drive
  into the unloading corner, stop, wait, the hands place the cylinder to the
  robot's right, turn to it, push it about 10 cm straight ahead, back away,
  turn towards the exit ("to go for another object"), stop.
* ``"task"``: the whole task from the arena's start: corridor up, load,
  corridor back through the turn, unload; marks change where the robot
  crosses into or out of the loading and unloading regions, with a short
  overlap (both skills marked) around each crossing (the paper's Figure 3).

Steering (the person's rule of thumb): follow the corridor's centre line by
looking a little ahead on it (pure pursuit), and press forward when the
heading error is small, an arc key when it is moderate, a spin key when it
is large. Touching a wall makes the person back off. Every phase has a
time-out, and a demonstration always ends with the robot stopped.

Variation comes only from the ``random.Random`` given (never global state):
the person's habits for the run (:class:`Style`: look-ahead, thresholds,
reaction lag, how often a turn overshoots and is corrected, pauses), start
poses, stopping distances, wait times, push and back-off distances, which
way to turn around. Wall placement varies with the simulator's seed
(``sim://?arena=ltu&seed=N`` uses ``load_arena("ltu").varied(N)``); the
teacher reads the walls it finds, it never assumes the nominal ones.

Units: mm, s, rad (degrees only in names that say so); actions are
(left, right) wheel speeds in pulses per 10 ms.
"""

from __future__ import annotations

import math
import random
from dataclasses import asdict, dataclass
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, cast

from khepera.errors import ConfigError
from khepera.events import DEFAULT_ACTIONS, TELEOP_KEYS
from khepera.stage import Stage

from fakes.arena import ROBOT_RADIUS, Pose, Region, Segment, point_segment_distance

if TYPE_CHECKING:
    from fakes.world import World

__all__ = [
    "SKILLS",
    "DEMONSTRATIONS",
    "STYLES",
    "Teacher",
    "Style",
    "Route",
    "PhaseRecord",
    "wall_clearance",
    "ray_distance",
]

#: The paper's skills, as mark strings.
SKILLS = ("load", "corridor", "unload")
#: What a :class:`Teacher` can demonstrate: each skill, or the whole task.
DEMONSTRATIONS = SKILLS + ("task",)
#: The kinds of person a :class:`Teacher` plays (:meth:`Style.draw`):
#: ``steady``, the consistent one (the default), and ``casual``, a less
#: consistent one (turns either way round, waits of any length, a slow
#: speed level in some runs, occasional corrections).
STYLES = ("steady", "casual")

# The keys of the teleoperation key map (khepera.events.TELEOP_KEYS).
FORWARD = TELEOP_KEYS["i"]
ARC_LEFT = TELEOP_KEYS["u"]
ARC_RIGHT = TELEOP_KEYS["o"]
SPIN_LEFT = TELEOP_KEYS["j"]
SPIN_RIGHT = TELEOP_KEYS["l"]
STOP = TELEOP_KEYS["k"]
BACK = TELEOP_KEYS[","]
_TURNING = (ARC_LEFT, ARC_RIGHT, SPIN_LEFT, SPIN_RIGHT)

#: Rim-to-wall clearance (mm) the person reads as "touching": back off.
TOUCH_MM = 2.0
#: Clearance (mm) a demonstration never ends below.
END_CLEARANCE_MM = 3.0
#: A spin key turns about 5.2 deg per 0.1 s stage (24 mm/s per wheel, 53 mm
#: wheel base); stopping within this of the goal is the best a key can do.
SPIN_TOLERANCE = math.radians(3.0)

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
    return min(point_segment_distance(x, y, s) for s in walls) - ROBOT_RADIUS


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


# --- the person --------------------------------------------------------------------


@dataclass(frozen=True)
class Style:
    """One person's habits for one run (drawn by :meth:`draw`).

    lookahead_mm: how far ahead on the centre line the person aims.
    arc_threshold_deg / spin_threshold_deg: heading errors above which an
    arc key, then a spin key, is pressed instead of forward.
    lag_probability: chance per stage that the previous key is held one
    stage too long (reaction time).
    overshoot_probability: chance that a turn is held 1-3 stages too long
    and then corrected.
    creep_probability: share of stages with forward pressed while creeping
    up to the cylinder or the corner (tapping the key).
    pause_s: (low, high) pause between phases, s.
    handover_mm: how far before and after a region boundary both skills are
    marked (the overlap of the template).
    name: the kind of person (:data:`STYLES`); the fields below are the
    ``casual`` person's (the ``steady`` one's are their defaults):
    after_hands_s: (low, high) wait after the hands have acted, s.
    forward_share: share of the stages on which forward is pressed where it
    is meant while driving (1: the cruising speed; below 1, tapping it: a
    slower speed level, the robot covering that share of the distance).
    correction_probability: chance per driving stage of a short wrong move
    (an arc or spin key held 2-4 stages) undone at once (the reverse key as
    long).
    exit_either_way: the unload's last turn, towards the room's exit, is
    made either way round (drawn per run), not always right.
    """

    lookahead_mm: float
    arc_threshold_deg: float
    spin_threshold_deg: float
    lag_probability: float
    overshoot_probability: float
    creep_probability: float
    pause_s: tuple[float, float]
    handover_mm: float
    name: str = "steady"
    after_hands_s: tuple[float, float] = (0.5, 2.0)
    forward_share: float = 1.0
    correction_probability: float = 0.0
    exit_either_way: bool = False

    @classmethod
    def draw(cls, rng: random.Random, name: str = "steady") -> Style:
        """One run's habits of the person ``name`` (:data:`STYLES`). The
        ``steady`` person's draws are the first of the ``casual`` one's, so
        a seed gives both the same base habits."""
        if name not in STYLES:
            raise ConfigError(f"teacher: unknown style {name!r}; known: {', '.join(STYLES)}.")
        base: dict[str, Any] = dict(
            lookahead_mm=rng.uniform(70.0, 110.0),
            arc_threshold_deg=rng.uniform(4.0, 8.0),
            spin_threshold_deg=rng.uniform(30.0, 45.0),
            lag_probability=rng.uniform(0.0, 0.12),
            overshoot_probability=rng.uniform(0.15, 0.4),
            creep_probability=rng.uniform(0.5, 0.8),
            pause_s=(rng.uniform(0.2, 0.5), rng.uniform(0.8, 1.5)),
            handover_mm=rng.uniform(15.0, 45.0),
        )
        if name == "steady":
            return cls(**base)
        # Waits of any length (up to 4 s), a slow speed level in half the
        # runs, corrections now and then, the exit turn either way.
        base["pause_s"] = (rng.uniform(0.1, 0.5), rng.uniform(1.5, 4.0))
        return cls(
            **base,
            name=name,
            after_hands_s=(0.3, rng.uniform(2.0, 4.0)),
            forward_share=1.0 if rng.random() < 0.5 else rng.uniform(0.55, 0.75),
            correction_probability=rng.uniform(0.003, 0.01),
            exit_either_way=True,
        )


@dataclass
class PhaseRecord:
    """One phase of a demonstration: stages ``first``..``last`` (inclusive;
    ``last`` < ``first`` for a phase that took no stage)."""

    name: str
    first: int
    last: int = -1
    timed_out: bool = False


MarkRule = Callable[[object], frozenset]


def _fixed(*skills: str) -> MarkRule:
    marks = frozenset(skills)
    return lambda world: marks


class Teacher:
    """A scripted demonstrator of one skill or of the whole task.

    Args:
        demonstration: one of :data:`DEMONSTRATIONS`.
        world: the world to watch and act on: a zero-argument callable that
            returns it brought up to now (``lambda: port.simulator.world``;
            the simulator's ``world`` property syncs), or the world itself.
        rng: all of the run's variation; the same state gives the same run.
        rate_hz: the loop's stage rate (durations are converted to stages).
        short: a shorter variant (closer start, shorter passes) for quick
            sets; the whole task has no shorter variant.
        direction: for ``"corridor"``: ``"down"`` (loading end to the room)
            or ``"up"``; default drawn from ``rng``.
        style: the kind of person (:data:`STYLES`, default ``"steady"``).

    The constructor places the robot at the start (the teacher's hands; for
    ``"unload"`` it also puts the cylinder on the robot). Then the loop calls
    :meth:`next_action` each stage and :meth:`marks` for that stage's marks;
    :meth:`next_action` returns None when the demonstration is over, always
    after at least one stop stage. ``max_stages`` bounds the run: at that
    count the teacher stops the robot and ends, whatever it was doing.

    After the run: ``phases`` (a :class:`PhaseRecord` per phase),
    ``timeouts`` (names of phases that hit their time-out), ``hands``
    (``(stage, "load" | "unload", succeeded)``), ``unload_placed`` (where the
    hands put the cylinder, mm) and ``push_heading`` (rad).
    """

    def __init__(
        self,
        demonstration: str,
        world: Callable[[], World] | World,
        rng: random.Random,
        *,
        rate_hz: float = 10.0,
        short: bool = False,
        direction: str | None = None,
        style: str = "steady",
    ):
        if demonstration not in DEMONSTRATIONS:
            raise ConfigError(
                f"teacher: unknown demonstration {demonstration!r}; "
                f"known: {', '.join(DEMONSTRATIONS)}."
            )
        if not isinstance(rng, random.Random):
            raise ConfigError("teacher: rng must be a random.Random (seeded), never global state.")
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(
                f"teacher: the stage rate must be a positive number of Hz, not {rate_hz!r}."
            )
        if direction not in (None, "up", "down"):
            raise ConfigError(
                f"teacher: corridor direction must be 'up' or 'down', not {direction!r}."
            )
        self.demonstration = demonstration
        self._world: Callable[[], World] = world if callable(world) else (lambda: world)
        self.rng = rng
        self.rate_hz = float(rate_hz)
        self.short = bool(short)
        self.style = Style.draw(rng, style)
        w = self._world()
        self.route = Route.from_walls(w.walls)
        self.load_region = w.arena.region("load")
        self.unload_region = w.arena.region("unload")
        self.phases: list[PhaseRecord] = []
        self.timeouts: list[str] = []
        self.hands: list[tuple[int, str, bool]] = []
        self.unload_placed: tuple[float, float] | None = None
        self.push_heading: float | None = None
        self.stages = 0
        self._marks: frozenset[str] = frozenset()
        self._previous = STOP
        self._hold: list[tuple[int, int]] = []
        self._finished = False
        if direction is None and demonstration == "corridor":
            direction = rng.choice(("up", "down"))
        self.direction = direction
        scripts = {
            "load": self._load_demo,
            "corridor": self._corridor_demo,
            "unload": self._unload_demo,
            "task": self._task_demo,
        }
        limits_s = {"load": 90.0, "corridor": 150.0, "unload": 120.0, "task": 360.0}
        self.max_stages = self._stages(limits_s[demonstration])
        self.start_pose = self._prepare()
        self._script = self._finish(scripts[demonstration]())

    # --- the Controller protocol -----------------------------------------------

    def next_action(self, last: Stage | None) -> tuple[int, int] | None:
        """This stage's key: a (left, right) pair of DEFAULT_ACTIONS, or None
        when the demonstration is over."""
        if self._finished:
            return None
        if self.stages >= self.max_stages - 1:
            # Hard bound: stop the robot on this stage and end.
            self.timeouts.append("demonstration")
            self._finished = True
            action, self._marks = STOP, self._marks
        else:
            try:
                action, self._marks = next(self._script)
            except StopIteration:
                self._finished = True
                return None
        if action not in DEFAULT_ACTIONS:
            raise AssertionError(f"teacher pressed {action}, which is not a key")
        self._previous = action
        self.stages += 1
        return action

    def marks(self) -> frozenset[str]:
        """The skills this stage demonstrates (a subset of :data:`SKILLS`)."""
        return self._marks

    def metadata(self) -> dict:
        """JSON-able description of the run's variation, for a recording header."""
        habits = asdict(self.style)
        if self.style.name == "steady":
            # The steady person's header as it always was.
            for key in (
                "name",
                "after_hands_s",
                "forward_share",
                "correction_probability",
                "exit_either_way",
            ):
                habits.pop(key)
        return {
            "demonstration": self.demonstration,
            "direction": self.direction,
            "short": self.short,
            "style": habits,
            "start_pose": list(self.start_pose),
            "max_stages": self.max_stages,
        }

    # --- helpers -------------------------------------------------------------------

    def _stages(self, seconds: float) -> int:
        return max(1, round(seconds * self.rate_hz))

    def _phase(self, name: str) -> PhaseRecord:
        record = PhaseRecord(name, self.stages)
        self.phases.append(record)
        return record

    def _close(self, record: PhaseRecord, timed_out: bool = False) -> None:
        record.last = self.stages - 1
        record.timed_out = timed_out
        if timed_out:
            self.timeouts.append(record.name)

    def _cylinder(self, w):
        """The free cylinder nearest to the robot (the one the task is about)."""
        x, y, _ = w.pose
        free = [c for c in w.cylinders if not c.carried]
        if not free:
            return None
        return min(free, key=lambda c: math.hypot(c.x - x, c.y - y))

    def _gap_to(self, w, c) -> float:
        x, y, _ = w.pose
        return math.hypot(c.x - x, c.y - y) - ROBOT_RADIUS - c.radius

    def _front_gap(self, w) -> float:
        x, y, th = w.pose
        return ray_distance(w.walls, x, y, th) - ROBOT_RADIUS

    def _rear_gap(self, w) -> float:
        x, y, th = w.pose
        return ray_distance(w.walls, x, y, th + math.pi) - ROBOT_RADIUS

    def _steer(self, error: float) -> tuple[int, int]:
        """The key for a heading error (rad, positive = goal to the left)."""
        magnitude = abs(math.degrees(error))
        if magnitude > self.style.spin_threshold_deg:
            return SPIN_LEFT if error > 0 else SPIN_RIGHT
        if magnitude > self.style.arc_threshold_deg:
            return ARC_LEFT if error > 0 else ARC_RIGHT
        return FORWARD

    def _human(self, action: tuple[int, int]) -> tuple[int, int]:
        """What the hand actually presses: sometimes a turn is held too long
        (overshoot, corrected by the next decisions), sometimes the previous
        key a stage too long (reaction time)."""
        if self._hold:
            return self._hold.pop()
        style = self.style
        if style.correction_probability and self.rng.random() < style.correction_probability:
            # A short wrong move, undone at once (the reverse key as long).
            wrong = self.rng.choice(_TURNING)
            n = self.rng.randint(2, 4)
            self._hold = [(-wrong[0], -wrong[1])] * n + [wrong] * (n - 1)
            return wrong
        if (
            action == FORWARD
            and style.forward_share < 1.0
            and self.rng.random() >= style.forward_share
        ):
            return STOP  # the slow speed level: forward tapped
        previous = self._previous
        if (
            previous in _TURNING
            and action not in _TURNING
            and self.rng.random() < self.style.overshoot_probability / 4
        ):
            self._hold = [previous] * self.rng.randint(0, 2)
            return previous
        if (
            previous != action
            and previous != STOP
            and self.rng.random() < self.style.lag_probability
        ):
            return previous
        return action

    # --- phases (generators: each yield is one stage) ------------------------------

    def _drive(
        self,
        name: str,
        path: Polyline,
        done: Callable[[World], bool],
        marks: MarkRule,
        bound_s: float,
        aim: Callable[[World], tuple] | None = None,
    ) -> Iterator[tuple[tuple[int, int], frozenset]]:
        """Follow ``path`` until ``done(world)``; ``aim(world)`` (a point)
        replaces the look-ahead point once it returns one."""
        record = self._phase(name)
        for _ in range(self._stages(bound_s)):
            w = self._world()
            if done(w):
                self._close(record)
                return
            x, y, th = w.pose
            if wall_clearance(w.walls, x, y) < TOUCH_MM:
                yield from self._back_off(marks)
                continue
            target = aim(w) if aim is not None else None
            if target is None:
                target = path.point_at(path.project(x, y) + self.style.lookahead_mm)
            desired = math.atan2(target[1] - y, target[0] - x)
            yield self._human(self._steer(_wrap(desired - th))), marks(w)
        self._close(record, timed_out=True)

    def _creep(
        self,
        name: str,
        done: Callable[[World], bool],
        aim: Callable[[World], tuple],
        marks: MarkRule,
        bound_s: float,
    ):
        """Tap forward (and steer) until ``done``: the slow last centimetres."""
        record = self._phase(name)
        for _ in range(self._stages(bound_s)):
            w = self._world()
            if done(w):
                self._close(record)
                return
            x, y, th = w.pose
            if wall_clearance(w.walls, x, y) < TOUCH_MM:
                yield from self._back_off(marks)
                continue
            tx, ty = aim(w)
            error = _wrap(math.atan2(ty - y, tx - x) - th)
            if self.rng.random() < self.style.creep_probability:
                key = self._steer(error)
            else:
                key = STOP
            yield key, marks(w)
        self._close(record, timed_out=True)

    def _back_off(self, marks: MarkRule):
        """Touching a wall: reverse a little (or, with a wall behind too,
        turn away from the nearer side), then stop a stage."""
        w = self._world()
        if self._rear_gap(w) > 10.0:
            for _ in range(self.rng.randint(3, 6)):
                yield BACK, marks(self._world())
        else:
            x, y, th = w.pose
            left = ray_distance(w.walls, x, y, th + math.pi / 2)
            right = ray_distance(w.walls, x, y, th - math.pi / 2)
            key = SPIN_LEFT if left > right else SPIN_RIGHT
            for _ in range(self.rng.randint(2, 4)):
                yield key, marks(self._world())
        yield STOP, marks(self._world())

    def _turn_to(
        self,
        name: str,
        heading: Callable[[World], float] | float,
        marks: MarkRule,
        direction: int = 0,
        bound_s: float = 20.0,
    ):
        """Spin until the heading is within a key's reach of the goal.
        ``direction`` +1 left, -1 right, 0 the shorter way. Sometimes the
        person overshoots, pauses and spins back."""
        goal_of = heading if callable(heading) else (lambda w: heading)
        record = self._phase(name)
        limit = self._stages(bound_s)
        n = 0
        while n < limit:
            w = self._world()
            error = _wrap(goal_of(w) - w.pose.theta)
            if abs(error) <= SPIN_TOLERANCE:
                break
            if direction > 0:
                key = SPIN_LEFT
            elif direction < 0:
                key = SPIN_RIGHT
            else:
                key = SPIN_LEFT if error > 0 else SPIN_RIGHT
            if direction != 0 and abs(error) < math.radians(20):
                direction = 0  # near the goal: take the short way from here
            yield key, marks(w)
            n += 1
        else:
            self._close(record, timed_out=True)
            return
        if n > 0 and self.rng.random() < self.style.overshoot_probability:
            key = SPIN_LEFT if self._previous == SPIN_LEFT else SPIN_RIGHT
            for _ in range(self.rng.randint(1, 3)):
                yield key, marks(self._world())
            for _ in range(self.rng.randint(1, 4)):
                yield STOP, marks(self._world())
            while n < limit:
                w = self._world()
                error = _wrap(goal_of(w) - w.pose.theta)
                if abs(error) <= SPIN_TOLERANCE:
                    break
                yield (SPIN_LEFT if error > 0 else SPIN_RIGHT), marks(w)
                n += 1
        self._close(record, timed_out=n >= limit)

    def _wait(self, name: str, seconds: float, marks: MarkRule):
        record = self._phase(name)
        for _ in range(self._stages(seconds)):
            yield STOP, marks(self._world())
        self._close(record)

    def _pause(self, marks: MarkRule):
        """The person's short pause between two phases."""
        low, high = self.style.pause_s
        yield from self._wait("pause", self.rng.uniform(low, high), marks)

    def _finish(self, script: Iterator) -> Iterator:
        """Every demonstration ends clear of the walls and with stop stages."""
        yield from script
        marks = _fixed(*self._marks)
        for _ in range(3):
            w = self._world()
            if wall_clearance(w.walls, *w.pose[:2]) >= END_CLEARANCE_MM:
                break
            yield from self._back_off(marks)
        yield from self._wait("stop", self.rng.uniform(0.2, 0.5), marks)

    # --- the teacher's hands -------------------------------------------------------

    def _place(self, pose: Pose) -> Pose:
        w = self._world()
        w.place_robot(pose)
        return w.pose

    def _prepare(self) -> Pose:
        rng = self.rng
        route = self.route
        if self.demonstration == "task":
            s = self._world().arena.start
            return self._place(
                Pose(
                    s.x + rng.uniform(-10, 10),
                    s.y + rng.uniform(-10, 10),
                    s.theta + math.radians(rng.uniform(-5, 5)),
                )
            )
        if self.demonstration == "load":
            y = rng.uniform(840, 900) if self.short else rng.uniform(650, 820)
            x, y = route.vertical_at(y)
            self._load_back_y = rng.uniform(820, 880) if self.short else rng.uniform(740, 840)
            return self._place(
                Pose(x + rng.uniform(-10, 10), y, math.pi / 2 + math.radians(rng.uniform(-8, 8)))
            )
        if self.demonstration == "unload":
            # Hands: put the robot at the cylinder, lift the cylinder onto it,
            # and carry both to the start in the lower corridor.
            w = self._world()
            c = self._cylinder(w)
            if c is None:
                raise ConfigError("teacher: the arena has no cylinder to unload.")
            w.place_robot(Pose(c.x, c.y - c.radius - ROBOT_RADIUS - 10.0, math.pi / 2))
            if not w.load_cylinder():
                raise ConfigError(
                    "teacher: could not put the cylinder on the robot "
                    "to start an unload demonstration."
                )
            x = rng.uniform(430, 480) if self.short else rng.uniform(600, 700)
            x, y = route.horizontal_at(x)
            return self._place(
                Pose(x, y + rng.uniform(-10, 10), math.pi + math.radians(rng.uniform(-8, 8)))
            )
        # corridor: a pass between the loading end and the room
        path = route.down(_CORRIDOR_TOP_Y, _CORRIDOR_ROOM_X)
        if self.short:
            s0, s1 = rng.uniform(0.3, 0.4) * path.length, rng.uniform(0.6, 0.7) * path.length
        else:
            s0, s1 = rng.uniform(0.0, 0.1) * path.length, rng.uniform(0.9, 1.0) * path.length
        part = path.sub(s0, s1)
        if self.direction == "up":
            part = Polyline(part.points[::-1])
        self._corridor_path = part
        x, y = part.point_at(0.0)
        heading = part.heading_at(1.0) + math.radians(rng.uniform(-8, 8))
        return self._place(Pose(x + rng.uniform(-8, 8), y + rng.uniform(-8, 8), heading))

    def _person(self):
        """The person standing by the world (:mod:`fakes.person`), if on."""
        person = getattr(self._world(), "person", None)
        return person if person is not None and person.enabled else None

    def _wait_for_person(self, name: str, kind: str, marks: MarkRule, bound_s: float = 6.0):
        """Keep the robot stopped until the person has done ``kind`` (or
        given up); the hands are the person's, the teacher only waits."""
        person = self._person()
        record = self._phase(name)
        seen = len(person.events)
        for _ in range(self._stages(bound_s)):
            if len(person.events) > seen and not person.busy:
                break
            yield STOP, marks(self._world())
        else:
            self._close(record, timed_out=True)
            return
        self._close(record)
        event = person.events[-1]
        ok = event.kind == kind and event.done
        if ok and kind == "unload":
            c = self._cylinder(self._world())
            self.unload_placed = (c.x, c.y)
        self.hands.append((self.stages, kind, ok))

    def _hands_ok(self, kind: str) -> bool:
        return bool(self.hands) and self.hands[-1][1] == kind and self.hands[-1][2]

    def _hand(self, kind: str) -> bool:
        w = self._world()
        if kind == "load":
            ok = w.load_cylinder()
        else:
            ok = w.unload_cylinder()
            if ok:
                c = self._cylinder(w)
                self.unload_placed = (c.x, c.y)
        self.hands.append((self.stages, kind, ok))
        return ok

    # --- the skills -------------------------------------------------------------------

    def _approach_and_load(self, marks_drive: MarkRule):
        """Drive up to the cylinder, stop close, wait, load, wait, turn around."""
        rng = self.rng
        load = _fixed("load")
        stop_gap = rng.uniform(12.0, 35.0)
        creep_gap = stop_gap + rng.uniform(25.0, 50.0)
        top = self.route.vertical_at(1150.0)
        path = Polyline([self.route.vertical_at(self._world().pose.y - 1.0), top])

        def aim_cylinder(w):
            c = self._cylinder(w)
            return (c.x, c.y) if c is not None and self._gap_to(w, c) < 250 else None

        def near(limit):
            return lambda w: (
                self._cylinder(w) is None or self._gap_to(w, self._cylinder(w)) <= limit
            )

        yield from self._drive(
            "up to the cylinder", path, near(creep_gap), marks_drive, 60.0, aim=aim_cylinder
        )
        yield from self._creep(
            "creep to the cylinder", near(stop_gap), lambda w: aim_cylinder(w) or top, load, 15.0
        )
        person = self._person()
        if person is None:
            yield from self._wait("wait to be loaded", rng.uniform(1.0, 2.5), load)
        for _ in range(4):
            if person is not None:
                yield from self._wait_for_person("wait to be loaded", "load", load)
                if self._hands_ok("load"):
                    break
            elif self._hand("load"):
                break
            # Out of reach: the person nudges the robot a little closer.
            yield from self._creep(
                "nudge",
                near(max(self._gap_to(self._world(), self._cylinder(self._world())) - 8, 0)),
                lambda w: aim_cylinder(w) or top,
                load,
                3.0,
            )
        yield from self._wait("loaded", rng.uniform(*self.style.after_hands_s), load)
        down = _wrap(
            math.atan2(
                self.route.vertical[0][1] - self.route.vertical[1][1],
                self.route.vertical[0][0] - self.route.vertical[1][0],
            )
        )
        yield from self._turn_to(
            "turn around", down, load, direction=1 if rng.random() < 0.5 else -1
        )
        yield from self._pause(load)

    def _load_demo(self):
        load = _fixed("load")
        yield from self._pause(load)
        yield from self._approach_and_load(load)
        back_y = self._load_back_y
        path = Polyline(
            [self.route.vertical_at(self._world().pose.y), self.route.vertical_at(back_y - 200)]
        )
        yield from self._drive("drive back", path, lambda w: w.pose.y <= back_y, load, 30.0)

    def _corridor_demo(self):
        corridor = _fixed("corridor")
        path = self._corridor_path
        yield from self._pause(corridor)
        yield from self._drive(
            "corridor pass",
            path,
            lambda w: path.project(*w.pose[:2]) >= path.length - 5.0,
            corridor,
            120.0,
        )

    def _unload(self, marks_drive: MarkRule):
        """Into the corner, stop, wait, hands unload, turn to the cylinder,
        push it ~10 cm, back away, turn towards the exit."""
        rng = self.rng
        unload = _fixed("unload")
        stop_gap = rng.uniform(20.0, 40.0)
        creep_gap = stop_gap + rng.uniform(30.0, 60.0)
        x, y, _ = self._world().pose
        path = Polyline([(x, y), self.route.entrance, self.route.horizontal_at(0.0)])
        yield from self._drive(
            "into the unloading corner",
            path,
            lambda w: self._front_gap(w) <= creep_gap,
            marks_drive,
            90.0,
        )
        corner = self.route.horizontal_at(0.0)
        yield from self._creep(
            "creep into the corner",
            lambda w: self._front_gap(w) <= stop_gap,
            lambda w: corner,
            unload,
            15.0,
        )
        person = self._person()
        if person is None:
            yield from self._wait("wait to be unloaded", rng.uniform(1.0, 2.5), unload)
        for _ in range(4):
            if person is not None:
                yield from self._wait_for_person("wait to be unloaded", "unload", unload)
                if self._hands_ok("unload"):
                    break
            elif self._hand("unload"):
                break
            # The place to the right is not free: back up a little, try again.
            for _ in range(2):
                yield BACK, unload(None)
            yield STOP, unload(None)
        yield from self._wait("unloaded", rng.uniform(*self.style.after_hands_s), unload)
        if self.unload_placed is None:
            return  # nothing to push; the demonstration ends stopped

        def bearing(w):
            c = self._cylinder(w)
            return math.atan2(c.y - w.pose.y, c.x - w.pose.x)

        yield from self._turn_to("turn to the cylinder", bearing, unload, direction=-1)
        yield from self._pause(unload)
        push_mm = rng.uniform(90.0, 115.0)
        px, py = self.unload_placed
        self.push_heading = self._world().pose.theta
        record = self._phase("push")
        for _ in range(self._stages(20.0)):
            w = self._world()
            c = self._cylinder(w)
            if math.hypot(c.x - px, c.y - py) >= push_mm:
                break
            # Keep the block in front of the robot: a person corrects early.
            error = _wrap(bearing(w) - w.pose.theta)
            key = (
                FORWARD
                if abs(error) < math.radians(3.0)
                else (ARC_LEFT if error > 0 else ARC_RIGHT)
            )
            yield key, unload(w)
        else:
            self._close(record, timed_out=True)
        if not record.timed_out:
            self._close(record)
        yield from self._wait("pushed", rng.uniform(0.3, 1.0), unload)
        back_mm = rng.uniform(50.0, 90.0)
        record = self._phase("back away")
        bx, by, _ = self._world().pose
        for _ in range(self._stages(10.0)):
            w = self._world()
            if math.hypot(w.pose.x - bx, w.pose.y - by) >= back_mm or self._rear_gap(w) < 15.0:
                break
            yield BACK, unload(w)
        self._close(record)
        yield from self._pause(unload)
        ex, ey = self.route.entrance
        way = -1
        if self.style.exit_either_way and rng.random() < 0.5:
            way = 1
        yield from self._turn_to(
            "turn to go for another object",
            lambda w: math.atan2(ey - w.pose.y, ex - w.pose.x),
            unload,
            direction=way,
        )

    def _unload_demo(self):
        unload = _fixed("unload")
        yield from self._pause(unload)
        yield from self._unload(unload)

    def _task_demo(self):
        """The whole task, marked by where the robot is."""
        over = self.style.handover_mm

        def where(w):
            x, y, _ = w.pose
            in_load = region_depth(self.load_region, x, y)
            in_unload = region_depth(self.unload_region, x, y)
            marks = set()
            if in_load > -over:
                marks.add("load")
            if in_unload > -over:
                marks.add("unload")
            if in_load < over and in_unload < over:
                marks.add("corridor")
            return frozenset(marks)

        yield from self._pause(where)
        yield from self._approach_and_load(where)
        # Back down the corridor, through the turn, towards the room; the
        # unload phase takes over at the room's edge.
        x, y, _ = self._world().pose
        path = Polyline([self.route.vertical_at(y), self.route.turn, self.route.entrance])
        yield from self._drive(
            "down the corridor",
            path,
            lambda w: w.pose.x <= self.route.entrance[0] + 60.0,
            where,
            120.0,
        )
        yield from self._unload(where)
