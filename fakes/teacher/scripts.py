"""The :class:`Teacher`: the scripts of each skill's demonstration and of the
whole task, as the keys a person presses each 0.1 s stage, with the marks.
"""

from __future__ import annotations

import math
import random
from dataclasses import asdict
from collections.abc import Callable
from typing import TYPE_CHECKING

from khepera.errors import ConfigError
from khepera.events import DEFAULT_ACTIONS
from khepera.stage import Stage

from fakes.arena import ROBOT_RADIUS, Pose

if TYPE_CHECKING:
    from fakes.world import World
from fakes.teacher.actions import (
    ARC_LEFT,
    ARC_RIGHT,
    BACK,
    DEMONSTRATIONS,
    FORWARD,
    STOP,
)
from fakes.teacher.geometry import (
    Polyline,
    Route,
    _CORRIDOR_ROOM_X,
    _CORRIDOR_TOP_Y,
    _wrap,
    region_depth,
)
from fakes.teacher.marks import MarkRule, PhaseRecord, _fixed
from fakes.teacher.motions import TeacherMotions
from fakes.teacher.style import Style


class Teacher(TeacherMotions):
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
        yield from self._push_and_leave(unload, self.unload_placed)

    def _push_and_leave(self, unload: MarkRule, placed: tuple[float, float]):
        """Turn to the unloaded cylinder (``placed``, mm), push it ~10 cm, back
        away, turn towards the exit."""
        rng = self.rng

        def bearing(w):
            c = self._cylinder(w)
            return math.atan2(c.y - w.pose.y, c.x - w.pose.x)

        yield from self._turn_to("turn to the cylinder", bearing, unload, direction=-1)
        yield from self._pause(unload)
        push_mm = rng.uniform(90.0, 115.0)
        px, py = placed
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
