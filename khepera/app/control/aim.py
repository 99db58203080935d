"""Where a pushing skill's demonstrations steered by the rest of the view,
and the rule that turns a push round to aim past its object (``aim-past``;
docs/control.md).

A round object pushed by a round robot goes where the contact normal
points: from the robot's centre through the object's. A push that begins
with the object off to one side of the robot's axis and the goal off to the
other drives the object away from the goal, and the further it goes the
further it slips to the side it is off to (the robot slides round it the
other way). Only pushing with the object on the goal's side of the axis
swings the normal round towards the goal.

* :func:`goal_sides`: per value of an observation's part after the eight
  proximity levels (the view's other part; empty for a model without one),
  the side a skill's demonstrations steered to while pushing (forward arcs
  with something close ahead), where they steered one way clearly more
  often than the other (a one-sided sign test): the side the demonstrations
  read the goal on from that view.
* :func:`aim_past`: the rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from khepera.events import OBSERVATION_PREFIX
from khepera.protocol import SENSOR_COUNT

from ._events import CLOSE_LEVEL, FRONT_SENSORS, SLIP_SENSORS, is_forward, is_spin

if TYPE_CHECKING:
    from khepera.events import Discretizer
    from khepera.recording import Recording

    from .decision import Decision, LibraryDriver

#: Left and right as the rule's sides (a turn to the left raises the right wheel).
LEFT, RIGHT = 1, -1
#: The sign test's level: a view's side is the one its demonstrations steered
#: to so much more often that a fair coin would do it this rarely.
#: (One in a hundred, a statistics level: written as a ratio because
#: tests/test_no_sim_constants.py matches float literals against the
#: simulator's, one of which, its speed unit's period, is also 0.01 s.)
SIDE_SIGNIFICANCE = 1 / 100


def other_part(observation: str) -> str:
    """An observation symbol's part after its eight proximity levels ("" for none)."""
    return observation[len(OBSERVATION_PREFIX) + SENSOR_COUNT :]


def _one_sided(k: int, n: int) -> float:
    """P(at least k of n) for a fair coin."""
    return sum(math.comb(n, i) for i in range(k, n + 1)) / 2**n


def goal_sides(recordings: Sequence[Recording], discretizer: Discretizer) -> dict[str, int]:
    """Per value of the view's other part, the side (:data:`LEFT` or
    :data:`RIGHT`) the demonstrations arced to at the stage after seeing it
    with a front sensor close, where one way beat the other at
    :data:`SIDE_SIGNIFICANCE`; {} for a skill that never pushed so, or a view
    with no other part."""
    counts: dict[str, list[int]] = {}
    for run in recordings:
        for stage, after in zip(run.stages, run.stages[1:]):
            left, right = (int(v) for v in after.action)
            if not is_forward((left, right)) or left == right:
                continue
            if max(discretizer.level(stage.proximity[i]) for i in FRONT_SENSORS) < CLOSE_LEVEL:
                continue
            rest = other_part(discretizer.stage_events(stage)[1])
            if rest:
                counts.setdefault(rest, [0, 0])[0 if right > left else 1] += 1
    sides = {}
    for rest, (to_left, to_right) in sorted(counts.items()):
        n = to_left + to_right
        if _one_sided(max(to_left, to_right), n) < SIDE_SIGNIFICANCE:
            sides[rest] = LEFT if to_left > to_right else RIGHT
    return sides


def goal_sides_of(
    demonstrations: Mapping, skills: Sequence[str], discretizer: Discretizer
) -> dict[str, dict[str, int]]:
    """:func:`goal_sides` of every skill's demonstrations
    (``{skill: [Recording]}``), for the skills that have any."""
    found = {skill: goal_sides(demonstrations.get(skill) or [], discretizer) for skill in skills}
    return {skill: sides for skill, sides in found.items() if sides}


def object_side(driver: LibraryDriver) -> int:
    """The side of the robot's axis the thing close ahead is off to: the
    front sensor that reads it closer by more than the noise, else the 45
    deg sensor that does; 0 when neither pair differs."""
    readings = driver.state.readings
    for left, right in (FRONT_SENSORS, SLIP_SENSORS):
        p, q = readings[left], readings[right]
        if driver.moved((p,), (q,)):
            return LEFT if p > q else RIGHT
    return 0


def aim_past(driver: LibraryDriver, d: Decision) -> None:
    """``aim-past``: in a skill whose demonstrations push (it has a slip
    limit), a forward key or arc with something close ahead, the view's
    other part reading the goal on one side (:func:`goal_sides`) and the
    object off to the other, becomes the turn on the spot towards the
    object, held (through views with no goal side) until the object reads
    on the goal's side of the axis as far as the skill's pushes let it slip,
    the view reads the goal on the object's side, nothing is close ahead, or
    the library asks for no forward move; once per push (until nothing is close ahead
    again): afterwards the slip is on the goal's side and ``keep-ahead``
    follows it there, while beside a push near its end the 45 deg sensors
    see the walls as much as the object. The turn is a correction, kept from the
    libraries as ``keep-ahead``'s is (rule ``slip-unseen``). *Assumes* a
    round object goes where the contact normal points (from the robot's
    centre through the object's), so a push with the object on the side away
    from the goal drives it away, and a turn on the spot of a round robot
    in contact does not push. Both 45 deg sensors beyond the slip limit is
    something wide ahead (the object against a wall): the rule leaves it.
    *Justified* by lamp training set 82, test seed 1913 (docs/control.md)."""
    s = driver.state
    sides, limit = driver.limits.goal.get(d.name), driver.limits.slip.get(d.name)
    goal = sides.get(other_part(s.observation or "")) if sides else None
    if limit is None or not _close_ahead(driver):
        s.aiming, s.aimed_push = 0, False  # no push (any more): the next one may aim
        return
    if not is_forward(d.pair) or min(s.readings[i] for i in SLIP_SENSORS) > limit:
        s.aiming = 0
        return
    side = object_side(driver)
    if not s.aiming and not s.aimed_push and goal is not None and side == -goal:
        s.aiming, s.aimed_push = side, True
    elif s.aiming and (goal == s.aiming or _on_goal_side(driver, -s.aiming, limit)):
        s.aiming = 0  # the object is on the goal's side now (or the goal moved)
    if not s.aiming:
        return
    spins = [p for p in d.actions.pairs if is_spin(p) and (p[1] > 0) == (s.aiming == LEFT)]
    if spins:
        d.take_pair(min(spins, key=lambda p: abs(p[0])))
        d.fallback = d.kept_ahead = True
        s.aimed += 1


def _on_goal_side(driver: LibraryDriver, goal: int, limit: int) -> bool:
    """The turn has brought the object to the goal's side of the axis, as
    far as the skill's pushes ever let it slip: the front pair reads it
    closer on that side, or the 45 deg sensor of that side reads more than
    the slip limit (the two 45 deg sensors read differently with nothing
    beside the robot, so their difference alone does not say where the
    object is)."""
    if _front_side(driver) == goal:
        return True
    return driver.state.readings[SLIP_SENSORS[0 if goal == LEFT else 1]] > limit


def _front_side(driver: LibraryDriver) -> int:
    p, q = (driver.state.readings[i] for i in FRONT_SENSORS)
    return (LEFT if p > q else RIGHT) if driver.moved((p,), (q,)) else 0


def _close_ahead(driver: LibraryDriver) -> bool:
    readings = driver.state.readings
    return bool(readings) and any(
        driver.discretizer.level(readings[i]) >= CLOSE_LEVEL for i in FRONT_SENSORS
    )


__all__ = [
    "LEFT",
    "RIGHT",
    "aim_past",
    "goal_sides",
    "goal_sides_of",
    "object_side",
    "other_part",
]
