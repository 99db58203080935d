"""The Khepera II's body as published by K-Team and by the drivers that ran
on it: where its IR sensors sit and look, how far a wheel travels per encoder
pulse, how far apart the wheels are, how big the body is. Pure data, no I/O.

These are facts of the robot, not of a model of it: the simulated robot
(``fakes/``) is built from them, and the live views draw with them. Where
the published sources disagree the value used is named with the others; a
robot measured otherwise passes its own value where it is used (e.g.
:class:`khepera.viz.odometry.WheelGeometry`). The controller and the learner
use none of them: what they need of the robot's physics they estimate from
the demonstrations (docs/control.md).

Units: mm, degrees counter-clockwise from straight ahead; x forward, y left
of the body's centre.
"""

from __future__ import annotations

#: IR sensor poses, sensors 0..7: (x mm, y mm, direction deg). The Pyro
#: simulator's robot.c and Player; KiKS aims the front pair at +-10 deg
#: instead of 0, Webots sensors 0 and 5 at about +-68 deg.
IR_SENSOR_POSES: tuple[tuple[float, float, float], ...] = (
    (9.5, 23.0, 90.0),
    (18.0, 17.5, 45.0),
    (24.5, 5.5, 0.0),
    (24.5, -5.5, 0.0),
    (18.0, -17.5, -45.0),
    (9.5, -23.0, -90.0),
    (-23.0, -9.5, 180.0),
    (-23.0, 9.5, 180.0),
)
#: Travel of a wheel per encoder pulse, mm: RoadNarrows and Pyro (Player and
#: kMatlab say 1/12 mm, KiKS 0.082).
MM_PER_PULSE = 0.08
#: Distance between the wheels' contact points, mm: KiKS and pykhepera
#: (RoadNarrows says 52).
WHEEL_BASE_MM = 53.0
#: The body is a disc 70 mm across and 30 mm high (RoadNarrows).
BODY_DIAMETER_MM = 70.0
BODY_HEIGHT_MM = 30.0

__all__ = [
    "BODY_DIAMETER_MM",
    "BODY_HEIGHT_MM",
    "IR_SENSOR_POSES",
    "MM_PER_PULSE",
    "WHEEL_BASE_MM",
]
