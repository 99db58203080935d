"""The teacher's motions: the steering, driving, creeping, backing off,
turning and waiting each skill's script is made of, as the keys a person
presses each 0.1 s stage, with the phase records of the run.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING


from fakes.arena import ROBOT_RADIUS

if TYPE_CHECKING:
    from fakes.world import World
from fakes.teacher.actions import (
    ARC_LEFT,
    ARC_RIGHT,
    BACK,
    END_CLEARANCE_MM,
    FORWARD,
    SPIN_LEFT,
    SPIN_RIGHT,
    SPIN_TOLERANCE,
    STOP,
    TOUCH_MM,
    _TURNING,
)
from fakes.teacher.geometry import (
    Polyline,
    _wrap,
    ray_distance,
    wall_clearance,
)
from fakes.teacher.marks import MarkRule, PhaseRecord, _fixed
from fakes.teacher.style import Style


class TeacherMotions:
    """The motions of a :class:`~fakes.teacher.Teacher`, which sets these
    attributes in its constructor."""

    _world: Callable[[], World]
    rng: random.Random
    rate_hz: float
    style: Style
    phases: list[PhaseRecord]
    timeouts: list[str]
    stages: int
    _marks: frozenset[str]
    _previous: tuple[int, int]
    _hold: list[tuple[int, int]]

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
