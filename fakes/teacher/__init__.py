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

from fakes.teacher.actions import (
    ARC_LEFT,
    ARC_RIGHT,
    BACK,
    DEMONSTRATIONS,
    END_CLEARANCE_MM,
    FORWARD,
    SKILLS,
    SPIN_LEFT,
    SPIN_RIGHT,
    SPIN_TOLERANCE,
    STOP,
    STYLES,
    TOUCH_MM,
)
from fakes.teacher.geometry import Polyline, Route, ray_distance, region_depth, wall_clearance
from fakes.teacher.marks import MarkRule, PhaseRecord
from fakes.teacher.scripts import Teacher
from fakes.teacher.style import Style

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
    # also importable from here, as before the split into modules
    "ARC_LEFT",
    "ARC_RIGHT",
    "BACK",
    "END_CLEARANCE_MM",
    "FORWARD",
    "SPIN_LEFT",
    "SPIN_RIGHT",
    "SPIN_TOLERANCE",
    "STOP",
    "TOUCH_MM",
    "Polyline",
    "region_depth",
    "MarkRule",
]
