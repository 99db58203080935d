"""PSL as the controller: flat, per skill, and gated by the recognizer.

PSL's inverse model: after each stage (u_k, y_k) the library's tracker
takes both events and the head of the best matching hypothesis is
u_{k+1} (the paper's Algorithm 2, used as in its reference [21]). Every
action is one of the action set's pairs, so the robot only ever gets
commands a person could have given with the keys. docs/control.md says
how each part works and what it was measured to buy.

The package:

* :mod:`.training`: the control libraries (:func:`add_control_libraries`,
  :func:`trim_idle`, :func:`collapse_waits`, :func:`drop_undone`,
  :func:`before_hands`, :func:`train_until_settled`) and what is mined
  from the demonstrations (:func:`skill_plan`, :func:`successors`,
  :func:`handovers`, :func:`task_order`, :func:`phase_durations`,
  :func:`phase_leads`, :func:`approach_forward_readings`);
* :mod:`.plans`: those plans as frozen dataclasses (:class:`SkillPlan`,
  :class:`TaskPlan`), read from and written to the model's JSON;
* :mod:`.noise`: when a raw reading "moved" (:class:`ReadingNoise`: the
  model's calibration, :mod:`khepera.app.calibration`, and rule
  ``robot-noise``);
* :mod:`.state`: the driver's mutable state (:class:`DriverState`);
* :mod:`.rules`: every rule on top of Algorithm 2, by name
  (:data:`RULES`; ``--without`` switches them off), the action rules in the
  one order the driver applies them (:data:`ACTION_RULES`);
* :mod:`.driver`: :class:`LibraryDriver`, Algorithm 2 and the rules;
* :mod:`.phases`: the gated controller's phases as a transition table;
* :mod:`.gated`: :class:`PSLController`, :class:`GatedController`;
* :mod:`.build`: :func:`controller_for`.

Nothing here knows the simulated world; the benchmark's ground-truth judge
is :mod:`khepera.app.bench.judge`.
"""

from __future__ import annotations

from typing import Any

from .build import KINDS, controller_for
from .driver import DEADLOCK_STAGES, LibraryDriver
from .gated import (
    SWITCH_DWELL,
    SWITCH_MARGIN,
    GatedController,
    PSLController,
)
from .noise import UNCALIBRATED, ReadingNoise
from .phases import MAX_DWELL, MIN_DWELL, TRANSITIONS, PhaseError
from .plans import NO_LIMITS, SkillLimits, SkillPlan, TaskPlan
from .rules import ACTION_RULES, RULE_NAMES, RULES, parse_without
from .state import DriverState
from .training import (
    CONTROL_METHOD,
    HAND_STOP_STAGES,
    SETTLE_STAGES,
    MAX_PASSES,
    add_control_libraries,
    approach_forward_readings,
    approach_stop_readings,
    before_hands,
    collapse_waits,
    drop_undone,
    handovers,
    known_observations,
    phase_durations,
    phase_leads,
    skill_plan,
    successors,
    task_order,
    train_until_settled,
    trim_idle,
)

__all__ = [
    "ACTION_RULES",
    "CONTROL_METHOD",
    "DEADLOCK_STAGES",
    "HAND_STOP_STAGES",
    "KINDS",
    "MAX_DWELL",
    "MAX_PASSES",
    "MIN_DWELL",
    "NO_LIMITS",
    "RULES",
    "RULE_NAMES",
    "SETTLE_STAGES",
    "SWITCH_DWELL",
    "SWITCH_MARGIN",
    "TRANSITIONS",
    "UNCALIBRATED",
    "DriverState",
    "GatedController",
    "LibraryDriver",
    "PSLController",
    "PhaseError",
    "ReadingNoise",
    "SkillLimits",
    "SkillPlan",
    "TaskPlan",
    "add_control_libraries",
    "approach_forward_readings",
    "approach_stop_readings",
    "before_hands",
    "collapse_waits",
    "controller_for",
    "drop_undone",
    "handovers",
    "known_observations",
    "parse_without",
    "phase_durations",
    "phase_leads",
    "skill_plan",
    "successors",
    "task_order",
    "train_until_settled",
    "trim_idle",
]

#: Names the ground-truth judge used to be imported by from here; they live
#: in the benchmark now (:mod:`khepera.app.bench.judge`) and are forwarded on
#: first use only, so that importing the controller never imports the world.
_JUDGE_NAMES = (
    "Judge",
    "region_skill",
    "STUCK_S",
    "GIVE_UP_S",
    "CONTACT_MM",
    "PUSH_MIN_MM",
    "PUSH_MAX_MM",
)


def __getattr__(name: str) -> Any:
    if name in _JUDGE_NAMES:
        from khepera.app.bench import judge

        return getattr(judge, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
