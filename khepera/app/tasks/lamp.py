"""The lamp task (docs/tasks.md): in the ``lamp`` arena, find the free
cylinder and push it to the lamp, with the ambient light (``O``) in the
observations. The teacher is :class:`fakes.teacher.lamp.LampTeacher`, the
judge :class:`khepera.app.bench.judges.lamp.LampJudge`, the oracle's gate
:func:`khepera.app.bench.judges.lamp.lamp_skill`.
"""

from __future__ import annotations

import functools
import random

from khepera.ambient import AmbientLevels
from khepera.app.tasks.base import (
    ObservationSpec,
    Scenario,
    ScriptedTeacher,
    SkillRuns,
    Task,
    TaskJudge,
    TaskRecipe,
    WorldView,
)
from khepera.events import Discretizer

ARENA = "lamp"
#: The skills, as mark strings (those of :data:`fakes.teacher.lamp.LAMP_SKILLS`).
SKILLS = ("find_cylinder", "push_to_lamp")

#: The demonstration set: 20 runs of finding (about 3.5 minutes) and 30 of
#: pushing (about 7), two whole-task training runs, three for validation,
#: ten tests: about as many minutes as the paper's ltu set. (A dozen of
#: each, 5 minutes, left the push's contexts too thin: on training set 0
#: the per-skill push backed away mid-push on test seeds 100-104.)
FULL = TaskRecipe(
    skills=(
        SkillRuns("find_cylinder", runs=20, minutes_per_run=0.2),
        SkillRuns("push_to_lamp", runs=30, minutes_per_run=0.3),
    ),
    task_runs=2,
    validation_runs=3,
    test_runs=10,
    task_minutes_per_run=0.5,
)
#: A small set for tests and a first look.
QUICK = TaskRecipe(
    skills=(
        SkillRuns("find_cylinder", runs=2, minutes_per_run=0.15),
        SkillRuns("push_to_lamp", runs=2, minutes_per_run=0.3),
    ),
    task_runs=1,
    validation_runs=1,
    test_runs=2,
    short=True,
    task_minutes_per_run=0.5,
)


def teacher(
    demonstration: str,
    world: WorldView,
    rng: random.Random,
    *,
    rate_hz: float,
    short: bool,
    direction: str | None,
    style: str,
) -> ScriptedTeacher:
    """The scripted person of the lamp task."""
    from fakes.teacher.lamp import LampTeacher

    return LampTeacher(
        demonstration, world, rng, rate_hz=rate_hz, short=short, direction=direction, style=style
    )


def judge(
    scenario: str,
    world: WorldView,
    teacher: ScriptedTeacher | None,
    budget: int | None,
    rate_hz: float = 10.0,
) -> TaskJudge:
    """The ground-truth judge of the lamp task (docs/tasks.md)."""
    from khepera.app.bench.judges.lamp import LampJudge

    return LampJudge(scenario, world, teacher, budget, rate_hz)


def oracle(world: WorldView) -> str:
    """Push once at the cylinder, else find it (the oracle's gate)."""
    from khepera.app.bench.judges.lamp import lamp_skill

    return lamp_skill(world)


LAMP = Task(
    name="lamp",
    description=(
        "find the free cylinder in the box and push it to the lamp, "
        "with the ambient light in the observations"
    ),
    arena=ARENA,
    skills=SKILLS,
    observation=ObservationSpec(
        sensors=("proximity", "ambient light"),
        readings=("O",),
        discretizer=functools.partial(Discretizer, ambient=AmbientLevels(code="side")),
    ),
    teacher=teacher,
    recipe=FULL,
    quick=QUICK,
    scenarios=(
        Scenario("find_cylinder", "find_cylinder", "find_cylinder"),
        Scenario("push_to_lamp", "push_to_lamp", "push_to_lamp"),
        Scenario("task", "task", None),
    ),
    judge=judge,
    oracle=oracle,
)
