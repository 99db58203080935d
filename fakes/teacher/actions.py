"""What the teacher demonstrates (the skills, the styles it plays), the keys it
presses, and the clearances (mm) and tolerances (rad) it works to.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from khepera.events import TELEOP_KEYS


if TYPE_CHECKING:
    pass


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
