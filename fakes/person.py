"""The person who loads and unloads the cylinder, as a body in the world.

In the paper's task a person lifts the wood cylinder onto the stopped robot
at the loading end and puts it down to the robot's right in the unloading
corner. A real person's hand doing that is well inside the Khepera II's IR
range, so here the hand is a body the sensors see while it works, and the
person acts whenever the robot waits where a person would act, whoever
drives it (the scripted teacher, PSL, a person at the keyboard).

The world calls :meth:`Person.step` at every 20 ms sensor refresh; the
person reads the world as someone standing by it does (the robot's pose,
whether its wheels turn, the cylinder) and acts through the world's hands
(:meth:`World.load_cylinder`, :meth:`World.unload_cylinder`) and
:meth:`World.set_hand_bodies` (discs the IR sensors see, nothing collides
with them). Every number below has its reason in docs/simulator.md ("The
person's hands"); none was chosen by looking at a result.

When the person acts (all conditions, checked every refresh):

* load: the robot is not carrying, its wheels have been still for the
  person's reaction time, it is inside the arena's ``load`` region and a
  free cylinder is within the hands' reach in front of it (the world's
  rule: surface <= 60 mm from the rim, within +-45 deg of the heading).
* unload: the robot carries the cylinder, its wheels have been still for
  the reaction time, it is inside the ``unload`` region with a wall less
  than :data:`CORNER_MM` ahead of its rim (it has driven up to the room's
  end wall: the corner), and the place to its right is free.

Timelines (s, after the reaction time; :data:`LOAD_TIMELINE`,
:data:`UNLOAD_TIMELINE`): load: the hand comes down beside the cylinder
(seen), grasps it (seen), lifts it (the cylinder leaves the sensors' plane:
the world's load; the hand is seen a moment longer on its way up), puts it
on the robot's top (above the sensors, unseen). Unload: lifts the cylinder
off the top (unseen), comes down to the robot's right with it (cylinder and
hand seen), sets it down (the world's unload), lets go and lifts the hand
away (seen). If the robot moves before the cylinder is lifted or set down,
the person takes the hand back and does nothing (a person does not chase a
moving robot); the next stop starts over.

Variation (the reaction time, which side the hand comes from) is drawn from
a ``random.Random`` seeded by the world's seed: the same seed, the same
person.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

__all__ = [
    "Person",
    "HAND_RADIUS",
    "REACTION_S",
    "CORNER_MM",
    "LOAD_TIMELINE",
    "UNLOAD_TIMELINE",
    "HandEvent",
]

#: Radius of the disc the hand makes in the sensors' plane, mm: a hand
#: closed around a 55 mm cylinder, about 60 mm across the fingers' side.
HAND_RADIUS = 30.0
#: The person's reaction: from the robot's wheels stopping to the hand
#: starting to move, s (drawn uniformly per stop).
REACTION_S = (0.5, 1.0)
#: "In the corner": a wall less than this ahead of the robot's rim, mm.
CORNER_MM = 60.0


@dataclass(frozen=True)
class Timeline:
    """Phases of one action, s from its start (after the reaction)."""

    unseen_before: float  # hand moving above the sensors' plane
    seen_before: float  # hand (and for unload the block) in the plane before the act
    seen_after: float  # hand in the plane after the act
    unseen_after: float  # hand above the plane again, finishing

    @property
    def act(self) -> float:
        return self.unseen_before + self.seen_before

    @property
    def total(self) -> float:
        return self.act + self.seen_after + self.unseen_after


#: Load: no unseen part before (the hand comes down from above beside the
#: cylinder: 0.3 s descending through the plane plus 0.5 s closing the
#: grip), lifted at 0.8 s, the hand seen 0.2 s more on the way up, 0.8 s to
#: put the cylinder on the robot's top and let go.
LOAD_TIMELINE = Timeline(unseen_before=0.0, seen_before=0.8, seen_after=0.2, unseen_after=0.8)
#: Unload: 0.5 s to lift the cylinder off the top and move it to the side
#: (above the plane), 0.3 s coming down into the plane, set down, 0.4 s to
#: open the grip and lift the hand out of the plane.
UNLOAD_TIMELINE = Timeline(unseen_before=0.5, seen_before=0.3, seen_after=0.4, unseen_after=0.0)


@dataclass(frozen=True)
class HandEvent:
    """One finished action: when it started and ended (world s), what, and
    whether the cylinder moved."""

    start: float
    end: float
    kind: str
    done: bool


class Person:
    """The person standing by the arena. ``enabled`` False: hands off."""

    def __init__(self, seed: int = 0, *, enabled: bool = True):
        self.rng = random.Random(f"khepera-person:{seed}")
        self.enabled = bool(enabled)
        self.events: list[HandEvent] = []
        self._stopped_at: float | None = None
        self._reaction = self._draw_reaction()
        self._action: str | None = None
        self._started = 0.0
        self._side = 1.0
        self._acted = False
        self._done = False
        self._place: tuple[float, float, float] | None = None
        self._spent_stop = False

    @property
    def busy(self) -> bool:
        """True while a hand is at work (seen or not)."""
        return self._action is not None

    @property
    def action(self) -> str | None:
        """``"load"`` or ``"unload"`` while at work, else None."""
        return self._action

    def _draw_reaction(self) -> float:
        return self.rng.uniform(*REACTION_S)

    def step(self, world) -> None:
        """Called by the world at every sensor refresh."""
        if not self.enabled:
            return
        now = world.time
        still = world.wheel_speeds == (0.0, 0.0)
        if self._action is not None:
            self._work(world, now, still)
            return
        if not still:
            self._stopped_at = None
            self._spent_stop = False
            return
        if self._stopped_at is None:
            self._stopped_at = now
            self._reaction = self._draw_reaction()
        if self._spent_stop or now - self._stopped_at < self._reaction - 1e-9:
            return
        kind = self._wanted(world)
        if kind is not None:
            self._begin(world, kind, now)

    def _wanted(self, world) -> str | None:
        x, y, theta = world.pose
        names = world.arena.region_names  # an arena without the task's regions: no task
        if not world.carrying:
            if (
                "load" in names
                and world.arena.region("load").contains(x, y)
                and world.load_target() is not None
            ):
                return "load"
            return None
        if (
            "unload" in names
            and world.arena.region("unload").contains(x, y)
            and world.front_gap() < CORNER_MM
            and world.unload_place() is not None
        ):
            return "unload"
        return None

    def _begin(self, world, kind: str, now: float) -> None:
        self._action, self._started = kind, now
        self._acted = self._done = False
        self._side = self.rng.choice((-1.0, 1.0))
        if kind == "load":
            c = world.cylinders[world.load_target()]
            self._place = (c.x, c.y, c.radius)
        else:
            cx, cy = world.unload_place()
            self._place = (cx, cy, world.carried_radius())
        self._work(world, now, True)

    def _timeline(self) -> Timeline:
        return LOAD_TIMELINE if self._action == "load" else UNLOAD_TIMELINE

    def _work(self, world, now: float, still: bool) -> None:
        timeline = self._timeline()
        elapsed = now - self._started
        if not self._acted and not still:
            self._finish(world, now)  # the robot drove off: hand back, nothing done
            return
        if not self._acted and elapsed >= timeline.act - 1e-9:
            self._done = (
                world.load_cylinder() if self._action == "load" else world.unload_cylinder()
            )
            self._acted = True
            if not self._done:
                self._finish(world, now)
                return
        if elapsed >= timeline.total - 1e-9:
            self._finish(world, now)
            return
        bodies = []
        seen = timeline.unseen_before - 1e-9 <= elapsed < timeline.act + timeline.seen_after - 1e-9
        if seen and self._place is not None:
            cx, cy, r = self._place
            bodies.append(self._hand_disc(world, cx, cy, r))
            if self._action == "unload" and not self._acted:
                bodies.append((cx, cy, r))  # the block coming down with the hand
        world.set_hand_bodies(bodies)

    def _hand_disc(self, world, cx: float, cy: float, r: float) -> tuple[float, float, float]:
        """The hand beside the cylinder: load, across the robot's line of
        sight to it (from the person's side); unload, on the far side from
        the robot (the person reaches over to the robot's right)."""
        x, y, _ = world.pose
        dx, dy = cx - x, cy - y
        d = math.hypot(dx, dy) or 1.0
        ux, uy = dx / d, dy / d
        if self._action == "load":
            nx, ny = -uy * self._side, ux * self._side
        else:
            nx, ny = ux, uy
        reach = r + HAND_RADIUS
        return (cx + nx * reach, cy + ny * reach, HAND_RADIUS)

    def _finish(self, world, now: float) -> None:
        # (called while an action runs: _action is set)
        self.events.append(
            HandEvent(
                self._started,
                now,
                self._action,  # type: ignore[arg-type]
                self._done,
            )
        )
        self._action = None
        self._place = None
        self._spent_stop = True  # one try per stop
        world.set_hand_bodies([])
