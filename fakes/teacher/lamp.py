"""The scripted person of the ``lamp`` task (docs/tasks.md): in the ``lamp``
arena, find the free cylinder and push it to the lamp.

Same contract as :class:`fakes.teacher.Teacher`: the constructor places the
robot (the person's hands), :meth:`LampTeacher.next_action` returns one key
of the teleoperation key map per 0.1 s stage, or None at the end (always
after a stop stage), :meth:`LampTeacher.marks` the skills of the stage just
chosen, :meth:`LampTeacher.metadata` the run's variation. The person sees
the room's ground truth (the robot, the cylinder, the lamp), never the
robot's sensors.

Demonstrations:

* ``"find_cylinder"``: put down on the far side of the cylinder from the lamp,
  250..400 mm from it (200..280 when ``short``), up to 25 mm off the line
  lamp-cylinder, facing within 100 deg of the lamp; turn to the cylinder,
  drive up to it, creep until the gap is 5..15 mm, stop.
* ``"push_to_lamp"``: put down 5..50 mm behind the cylinder facing the lamp within
  10 deg (a gap the push closes first, as it must after losing contact); push it towards the lamp (steering so it keeps going the lamp's
  way) until it is 60..110 mm from the lamp; stop, wait, back away
  50..90 mm, stop.
* ``"task"``: from the search start, search then push; both skills marked
  while the gap to the cylinder is below the person's hand-over distance.

Variation only from the ``random.Random`` given and the person's
:class:`~fakes.teacher.style.Style`. Units: mm, s, rad.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterator
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from khepera.errors import ConfigError
from khepera.events import DEFAULT_ACTIONS
from khepera.stage import Stage

from fakes.arena import ROBOT_RADIUS, Pose
from fakes.teacher.actions import BACK, STOP
from fakes.teacher.geometry import Polyline, _wrap
from fakes.teacher.marks import MarkRule, PhaseRecord, _fixed
from fakes.teacher.motions import TeacherMotions
from fakes.teacher.style import Style

if TYPE_CHECKING:
    from fakes.world import World

#: The lamp task's skills, as mark strings.
LAMP_SKILLS = ("find_cylinder", "push_to_lamp")
#: What a :class:`LampTeacher` can demonstrate.
LAMP_DEMONSTRATIONS = LAMP_SKILLS + ("task",)
#: Time-outs of the demonstrations, s.
_LIMITS_S = {"find_cylinder": 60.0, "push_to_lamp": 90.0, "task": 150.0}
#: The steering gain of a push: the heading the person aims at is the
#: cylinder's bearing moved past it by this times the cylinder's error
#: against the lamp (a round block goes where the contact normal points,
#: so steering past it brings the normal round), within _PUSH_LEAD_MAX.
_PUSH_GAIN = 1.0
_PUSH_LEAD_MAX = math.radians(25.0)


class LampTeacher(TeacherMotions):
    """A scripted demonstrator of ``"find_cylinder"``, ``"push_to_lamp"`` or the whole
    ``"task"`` (arguments as :class:`fakes.teacher.Teacher`'s;
    ``direction`` must be None: this task has no variants)."""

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
        if demonstration not in LAMP_DEMONSTRATIONS:
            raise ConfigError(
                f"lamp teacher: unknown demonstration {demonstration!r}; "
                f"known: {', '.join(LAMP_DEMONSTRATIONS)}."
            )
        if not isinstance(rng, random.Random):
            raise ConfigError("teacher: rng must be a random.Random (seeded), never global state.")
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(
                f"teacher: the stage rate must be a positive number of Hz, not {rate_hz!r}."
            )
        if direction is not None:
            raise ConfigError(f"lamp teacher: there are no variants, got direction {direction!r}.")
        self.demonstration = demonstration
        self._world = world if callable(world) else (lambda: world)
        self.rng = rng
        self.rate_hz = float(rate_hz)
        self.short = bool(short)
        self.direction: str | None = None  # no variants
        self.style = Style.draw(rng, style)
        w = self._world()
        if not w.arena.lights:
            raise ConfigError(f"lamp teacher: arena {w.arena.name!r} has no lamp.")
        if self._cylinder(w) is None:
            raise ConfigError(f"lamp teacher: arena {w.arena.name!r} has no free cylinder.")
        self.lamp = (w.arena.lights[0].x, w.arena.lights[0].y)
        self.phases: list[PhaseRecord] = []
        self.timeouts: list[str] = []
        self.stages = 0
        self._marks: frozenset[str] = frozenset()
        self._previous = STOP
        self._hold: list[tuple[int, int]] = []
        self._finished = False
        self.stop_mm = rng.uniform(60.0, 110.0)
        self.max_stages = self._stages(_LIMITS_S[demonstration])
        self.start_pose = self._prepare()
        scripts = {
            "find_cylinder": self._search_demo,
            "push_to_lamp": self._push_demo,
            "task": self._task_demo,
        }
        self._script = self._finish(scripts[demonstration]())

    # --- the Controller protocol ---------------------------------------------------

    def next_action(self, last: Stage | None) -> tuple[int, int] | None:
        """This stage's key, or None when the demonstration is over."""
        if self._finished:
            return None
        if self.stages >= self.max_stages - 1:
            self.timeouts.append("demonstration")
            self._finished = True
            action = STOP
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
        """The skills this stage demonstrates (a subset of :data:`LAMP_SKILLS`)."""
        return self._marks

    def metadata(self) -> dict[str, Any]:
        """JSON-able description of the run's variation, for a recording header."""
        return {
            "demonstration": self.demonstration,
            "direction": None,
            "short": self.short,
            "style": asdict(self.style),
            "start_pose": list(self.start_pose),
            "max_stages": self.max_stages,
            "stop_mm": self.stop_mm,
        }

    # --- the person's view -----------------------------------------------------------

    def _lamp_bearing_from(self, x: float, y: float) -> float:
        """Bearing from (x, y) to the lamp, rad."""
        return math.atan2(self.lamp[1] - y, self.lamp[0] - x)

    def _cylinder_bearing(self, w: World) -> float:
        c = self._cylinder(w)
        return math.atan2(c.y - w.pose.y, c.x - w.pose.x)

    def _to_lamp(self, w: World) -> float:
        """Distance from the cylinder's centre to the lamp, mm."""
        c = self._cylinder(w)
        return math.hypot(c.x - self.lamp[0], c.y - self.lamp[1])

    # --- the hands ---------------------------------------------------------------------

    def _prepare(self) -> Pose:
        rng, w = self.rng, self._world()
        c = self._cylinder(w)
        to_lamp = self._lamp_bearing_from(c.x, c.y)
        ux, uy = math.cos(to_lamp), math.sin(to_lamp)
        if self.demonstration == "push_to_lamp":
            back = ROBOT_RADIUS + c.radius + rng.uniform(5.0, 50.0)
            side = rng.uniform(-8.0, 8.0)
            heading = to_lamp + math.radians(rng.uniform(-10.0, 10.0))
        else:
            back = rng.uniform(200.0, 280.0) if self.short else rng.uniform(250.0, 400.0)
            side = rng.uniform(-25.0, 25.0)
            heading = to_lamp + math.radians(rng.uniform(-100.0, 100.0))
        pose = Pose(c.x - back * ux - side * uy, c.y - back * uy + side * ux, heading)
        w.place_robot(pose)
        return w.pose

    # --- the skills --------------------------------------------------------------------

    def _search(self, marks: MarkRule) -> Iterator:
        """Turn to the cylinder, drive up to it, creep close, stop."""
        rng = self.rng
        stop_gap = rng.uniform(5.0, 15.0)
        creep_gap = stop_gap + rng.uniform(25.0, 50.0)

        def aim(w: World) -> tuple[float, float]:
            c = self._cylinder(w)
            return (c.x, c.y)

        def near(limit: float) -> Callable[[World], bool]:
            return lambda w: self._gap_to(w, self._cylinder(w)) <= limit

        yield from self._turn_to("turn to the cylinder", self._cylinder_bearing, marks)
        yield from self._pause(marks)
        x, y, _ = self._world().pose
        path = Polyline([(x, y), aim(self._world())])
        yield from self._drive("up to the cylinder", path, near(creep_gap), marks, 40.0, aim=aim)
        yield from self._creep("creep to the cylinder", near(stop_gap), aim, marks, 15.0)
        yield STOP, marks(self._world())

    def _push(self, marks: MarkRule) -> Iterator:
        """Push the cylinder towards the lamp until it is ``stop_mm`` from it;
        stop, wait, back away, stop."""
        rng = self.rng
        record = self._phase("push to the lamp")
        for _ in range(self._stages(70.0)):
            w = self._world()
            if self._to_lamp(w) <= self.stop_mm:
                self._close(record)
                break
            c = self._cylinder(w)
            normal = self._cylinder_bearing(w)
            error = _wrap(self._lamp_bearing_from(c.x, c.y) - normal)
            lead = max(-_PUSH_LEAD_MAX, min(_PUSH_LEAD_MAX, _PUSH_GAIN * error))
            yield self._human(self._steer(_wrap(normal - lead - w.pose.theta))), marks(w)
        else:
            self._close(record, timed_out=True)
        yield from self._wait("pushed", rng.uniform(0.5, 1.5), marks)
        back_mm = rng.uniform(50.0, 90.0)
        record = self._phase("back away")
        bx, by, _ = self._world().pose
        for _ in range(self._stages(10.0)):
            w = self._world()
            if math.hypot(w.pose.x - bx, w.pose.y - by) >= back_mm or self._rear_gap(w) < 15.0:
                break
            yield BACK, marks(w)
        self._close(record)

    def _search_demo(self) -> Iterator:
        search = _fixed("find_cylinder")
        yield from self._pause(search)
        yield from self._search(search)

    def _push_demo(self) -> Iterator:
        push = _fixed("push_to_lamp")
        yield from self._pause(push)
        yield from self._push(push)

    def _task_demo(self) -> Iterator:
        """Search, then push; both marked while the cylinder is within the
        person's hand-over distance during the search."""
        over = self.style.handover_mm
        both, search = frozenset(LAMP_SKILLS), frozenset(("find_cylinder",))

        def searching(w: Any) -> frozenset[str]:
            return both if self._gap_to(w, self._cylinder(w)) < over else search

        yield from self._pause(searching)
        yield from self._search(searching)
        yield from self._push(_fixed("push_to_lamp"))
