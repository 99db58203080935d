"""The lamp task (docs/tasks.md): its scripted person finishes every
demonstration on a fixed seed set in virtual time, and its judge passes and
fails hand-made worlds by the written criteria."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import pytest

from fakes.arena import Cylinder, Light, Pose, Segment, load_arena
from fakes.teacher import END_CLEARANCE_MM, STOP, wall_clearance
from fakes.teacher.lamp import LAMP_SKILLS, LampTeacher
from fakes.world import World
from khepera.app.bench.judges.lamp import (
    RELEASED_GAP_MM,
    UNDER_LAMP_MM,
    LampJudge,
    lamp_skill,
)
from khepera.app.dataset import run_demonstration
from khepera.app.tasks import get_task
from khepera.errors import ConfigError
from khepera.events import DEFAULT_ACTIONS
from khepera.stage import Stage

LAMP = (960.0, 760.0)
SEEDS = (0, 1, 2, 3)


def _run(demonstration, seed, style="steady"):
    return run_demonstration(
        demonstration, seed, keep_stages=True, task=get_task("lamp"), style=style
    )


def _cylinder_to_lamp(world):
    (c,) = world.cylinders
    return math.hypot(c.x - LAMP[0], c.y - LAMP[1])


def _gap(world):
    (c,) = world.cylinders
    return math.hypot(c.x - world.pose.x, c.y - world.pose.y) - world.robot_radius - c.radius


def _check_finished(result, skills):
    teacher, world, stages = result.teacher, result.world, result.stages
    assert stages and teacher.timeouts == [], teacher.timeouts
    assert result.stats.stop_reason == "the controller finished"
    assert stages[-1].action == STOP
    assert wall_clearance(world.walls, *world.pose[:2]) >= END_CLEARANCE_MM
    assert all(s.action in DEFAULT_ACTIONS for s in stages)
    assert all(s.marks and s.marks <= set(skills) for s in stages)
    # the loop read the ambient light at every stage
    assert all(s.ambient is not None and len(s.ambient) == 8 for s in stages)


@pytest.mark.parametrize("style", ["steady", "casual"])
@pytest.mark.parametrize("seed", SEEDS)
def test_find_cylinder_ends_facing_the_cylinder_close(seed, style):
    result = _run("find_cylinder", seed, style)
    _check_finished(result, {"find_cylinder"})
    assert _gap(result.world) <= 20.0
    judge_ok = _judged("find_cylinder", result)
    assert judge_ok


@pytest.mark.parametrize("style", ["steady", "casual"])
@pytest.mark.parametrize("seed", SEEDS)
def test_push_to_lamp_leaves_the_cylinder_under_the_lamp(seed, style):
    result = _run("push_to_lamp", seed, style)
    _check_finished(result, {"push_to_lamp"})
    assert _cylinder_to_lamp(result.world) <= 110.0 + 5.0
    assert _gap(result.world) >= RELEASED_GAP_MM
    assert _judged("push_to_lamp", result)


@pytest.mark.parametrize("style", ["steady", "casual"])
@pytest.mark.parametrize("seed", SEEDS)
def test_whole_task_finds_then_pushes_with_marks_in_that_order(seed, style):
    result = _run("task", seed, style)
    _check_finished(result, set(LAMP_SKILLS))
    assert _cylinder_to_lamp(result.world) <= UNDER_LAMP_MM
    order = [s.marks for s in result.stages]
    first_push = next(i for i, m in enumerate(order) if "push_to_lamp" in m)
    assert all("find_cylinder" in m for m in order[:first_push])
    assert all(m == {"push_to_lamp"} for m in order[first_push:][-50:])
    assert any(m == {"find_cylinder", "push_to_lamp"} for m in order)  # the hand-over
    assert _judged("task", result)


def _judged(scenario, result):
    """Replay a finished demonstration's world through a judge: a judge
    that sees only the final world must agree on the end state (found /
    under the lamp and let go)."""
    judge = LampJudge(scenario, lambda: result.world, None, None)
    if scenario == "task":
        judge.found_at = 0
    judge.on_stage(result.stages[-1])
    return judge.success()


def test_same_seed_same_run_another_seed_another():
    a, b, c = (_run("find_cylinder", s) for s in (5, 5, 6))
    assert [s.action for s in a.stages] == [s.action for s in b.stages]
    assert a.teacher.start_pose != c.teacher.start_pose


@pytest.mark.parametrize("seed", SEEDS)
def test_from_the_find_start_the_robot_reads_which_way_the_lamp_is(seed):
    """The lamp arena's lamp is seen across the box (docs/tasks.md): from
    where the person puts the robot down to find the cylinder, with the lamp
    15 deg to one side, at least 9 refreshes in 10 read that side, through
    the sensors' noise; facing it, the level is lit or bright."""
    task = get_task("lamp")
    world = World(load_arena(task.arena), seed=seed, noise=1.0)
    start = LampTeacher("find_cylinder", world, random.Random(seed)).start_pose
    levels = task.observation.make_discretizer().ambient
    assert levels is not None
    to_lamp = math.atan2(LAMP[1] - start.y, LAMP[0] - start.x)
    for off, side in ((15.0, "2"), (-15.0, "1")):  # lamp to the right, to the left
        reads = []
        for _ in range(50):
            world.advance(0.02)  # a new refresh, a new noise draw
            world.place_robot(Pose(start.x, start.y, to_lamp + math.radians(off)))
            reads.append(levels.digits(world.ambient()))
        assert sum(r == f"1{side}" or r == f"2{side}" for r in reads) >= 45, reads


def test_refusals_are_one_sentence():
    world = World(load_arena("lamp"), seed=0)
    with pytest.raises(ConfigError, match="unknown demonstration 'load'"):
        LampTeacher("load", world, random.Random(0))
    with pytest.raises(ConfigError, match="random.Random"):
        LampTeacher("find_cylinder", world, 3)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="no variants"):
        LampTeacher("find_cylinder", world, random.Random(0), direction="up")
    with pytest.raises(ConfigError, match="has no lamp"):
        LampTeacher("find_cylinder", World(load_arena("ltu"), seed=0), random.Random(0))


# --- the judge on hand-made worlds --------------------------------------------------


@dataclass
class FakeArena:
    name: str = "hand-made"
    lights: tuple = (Light(*LAMP, 4.0),)


@dataclass
class FakeWorld:
    """What the judge reads of a world: pose, cylinders, walls, the lamp."""

    pose: Pose
    cylinder: tuple[float, float]
    arena: FakeArena = field(default_factory=FakeArena)
    robot_radius: float = 35.0
    walls: tuple = (Segment(0, 0, 1000, 0), Segment(1000, 0, 1000, 800))

    @property
    def cylinders(self):
        return (Cylinder(*self.cylinder, 27.5),)


class Scene:
    """A hand-made run: move the robot and the cylinder, one stage each."""

    def __init__(self, scenario, budget=None):
        self.world = FakeWorld(Pose(300.0, 300.0, 0.0), (600.0, 450.0))
        self.judge = LampJudge(scenario, lambda: self.world, None, budget)
        self.k = 0

    def step(self, pose, cylinder=None, stages=1):
        self.world.pose = Pose(*pose)
        if cylinder is not None:
            self.world.cylinder = cylinder
        for _ in range(stages):
            self.judge.on_stage(Stage(k=self.k, t=0.1 * self.k, action=(0, 0), proximity=(0,) * 8))
            self.k += 1
        return self.judge


def _behind(cylinder, gap, bearing=0.0):
    """A robot pose ``gap`` mm behind ``cylinder``, facing along ``bearing``."""
    d = 35.0 + 27.5 + gap
    return (cylinder[0] - d * math.cos(bearing), cylinder[1] - d * math.sin(bearing), bearing)


def test_find_passes_close_and_facing():
    scene = Scene("find_cylinder")
    scene.step((400, 300, 0.0))
    judge = scene.step(_behind((600, 450), 10.0))
    assert judge.finished and judge.ended == "done" and judge.success()


def test_find_fails_close_but_facing_away_or_too_far():
    scene = Scene("find_cylinder", budget=3)
    scene.step(_behind((600, 450), 10.0, 0.0)[:2] + (math.pi,))  # backed up to it
    scene.step(_behind((600, 450), 40.0))  # facing it, 40 mm away
    judge = scene.step((400, 300, 0.0))
    assert judge.finished and judge.ended == "budget" and not judge.success()


def test_push_passes_under_the_lamp_and_let_go():
    scene = Scene("push_to_lamp")
    near = (LAMP[0] - 100.0, LAMP[1] - 60.0)  # 117 mm from the lamp
    scene.step(_behind(near, 0.0), near)
    assert not scene.judge.finished  # still touching it
    judge = scene.step(_behind(near, RELEASED_GAP_MM + 5.0), near)
    assert judge.ended == "done" and judge.success()


def test_push_fails_short_of_the_lamp_or_jammed_on_it():
    scene = Scene("push_to_lamp", budget=5)
    short = (LAMP[0] - 150.0, LAMP[1] - 100.0)  # 180 mm: not under the lamp
    scene.step(_behind(short, 0.0), short)
    judge = scene.step(_behind(short, 60.0), short, stages=4)
    assert judge.ended == "budget" and not judge.success()
    # Pushed into the corner and kept pushing: never let go, gives up stuck.
    scene = Scene("push_to_lamp")
    corner = (972.0, 772.0)
    judge = scene.step(_behind(corner, 0.0, math.radians(45)), corner, stages=250)
    assert judge.ended == "stuck" and not judge.success()


def test_the_whole_task_needs_the_find_before_the_push():
    scene = Scene("task")
    near = (LAMP[0] - 80.0, LAMP[1] - 60.0)
    # The cylinder got to the lamp without the robot finding it first (say a
    # hand moved it): not the task.
    scene.step((300, 300, 0.0), near)
    assert scene.judge.under_lamp_at is None
    scene.world.cylinder = (600.0, 450.0)
    scene.step(_behind((600, 450), 5.0))
    assert scene.judge.found_at is not None and not scene.judge.finished
    scene.step(_behind(near, 0.0), near)
    judge = scene.step(_behind(near, 30.0), near)
    assert judge.ended == "done" and judge.success()


def test_the_oracle_gate_pushes_only_at_the_cylinder():
    far = FakeWorld(Pose(300.0, 300.0, 0.0), (600.0, 450.0))
    close = FakeWorld(Pose(*_behind((600, 450), 10.0)), (600.0, 450.0))
    assert lamp_skill(lambda: far) == "find_cylinder"
    assert lamp_skill(lambda: close) == "push_to_lamp"
