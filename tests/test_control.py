"""PSL drives: the person's hands in the world, the controllers' rules, the
task judged from ground truth, ``khepera drive`` and ``khepera bench control``.

Success is judged in virtual time on a fixed small seed set with a floor far
below the benchmark's figure (docs/control.md), so these cannot flake but
fail when control is broken. No timing assertions.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fakes.arena import ROBOT_RADIUS, load_arena
from fakes.person import HAND_RADIUS, LOAD_TIMELINE, REACTION_S, UNLOAD_TIMELINE
from fakes.world import World
from khepera.app.cli import main
from khepera.app.control import (DEADLOCK_STAGES, SETTLE_STAGES, LibraryDriver, PSLController,
                                 collapse_waits, controller_for, trim_idle)
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL
from fakes.sensors import IR_NOISE_COUNTS, IR_NOISE_FRACTION
from khepera.app.calibration import Calibration, NoiseModel

#: The sensors the synthetic stages of some tests imitate (a driver built
#: directly, not from a model, has no estimate of its own): the simulator's
#: noise at its default scale, as the sd of a difference of two readings,
#: and the stop rules' default stage counts.
SIM_SENSORS = Calibration(NoiseModel(math.sqrt(2) * IR_NOISE_COUNTS,
                                     math.sqrt(2) * IR_NOISE_FRACTION), 17, SETTLE_STAGES,
                          DEADLOCK_STAGES)

REPO = Path(__file__).resolve().parent.parent


# --- the person's hands ---------------------------------------------------------------

def _at_the_cylinder(hands: bool, gap: float = 20.0) -> World:
    """The ltu world with the robot stopped ``gap`` mm in front of the cylinder."""
    world = World(load_arena("ltu"), seed=3, hands=hands)
    c = world.cylinders[0]
    world.place_robot((c.x, c.y - c.radius - ROBOT_RADIUS - gap, math.pi / 2))
    return world


def _advance(world: World, seconds: float, step: float = 0.02) -> None:
    for _ in range(round(seconds / step)):
        world.advance(step)


def test_the_person_loads_a_robot_stopped_at_the_cylinder_after_a_reaction_time():
    world = _at_the_cylinder(hands=True)
    _advance(world, REACTION_S[0] - 0.1)
    assert not world.person.busy and not world.carrying  # still reacting
    _advance(world, REACTION_S[1] + LOAD_TIMELINE.total + 0.2)
    assert world.carrying
    assert [(e.kind, e.done) for e in world.person.events] == [("load", True)]
    assert world.hand_bodies == ()  # the hand is gone again


def test_the_hand_is_seen_by_the_ir_sensors_while_it_works():
    seen, blind = _at_the_cylinder(hands=True), _at_the_cylinder(hands=False)
    best = 0
    for _ in range(round((REACTION_S[1] + LOAD_TIMELINE.act) / 0.02)):
        seen.advance(0.02)
        blind.advance(0.02)
        if seen.hand_bodies:
            (hx, hy, radius), = seen.hand_bodies
            assert radius == HAND_RADIUS
            # Same world, same noise: the only difference is the hand.
            best = max(best, max(a - b for a, b in zip(seen.proximity(), blind.proximity())))
    assert best > 100, "the hand beside the cylinder must raise some front sensor clearly"


def test_the_person_does_not_grab_at_a_moving_robot_nor_one_far_from_the_cylinder():
    moving = _at_the_cylinder(hands=True, gap=40.0)
    for _ in range(100):  # a slow creep, never still for a reaction time
        moving.set_wheel_speeds(0.5, 0.5)
        moving.advance(0.04)
    assert not moving.carrying and not moving.person.events
    far = World(load_arena("ltu"), seed=3, hands=True)  # the start, far from the cylinder
    _advance(far, 5.0)
    assert not far.carrying and not far.person.events


def test_the_person_unloads_in_the_corner_only_and_the_block_is_seen_coming_down():
    world = World(load_arena("ltu"), seed=3, hands=True)
    c = world.cylinders[0]
    world.place_robot((c.x, c.y - c.radius - ROBOT_RADIUS - 10.0, math.pi / 2))
    assert world.load_cylinder()
    world.place_robot((200.0, 90.0, math.pi))  # the middle of the room: no corner ahead
    _advance(world, 4.0)
    assert world.carrying and not world.person.events
    world.place_robot((ROBOT_RADIUS + 30.0, 90.0, math.pi))  # 30 mm from the end wall
    saw_block = False
    for _ in range(round((REACTION_S[1] + UNLOAD_TIMELINE.total + 0.5) / 0.02)):
        world.advance(0.02)
        saw_block |= world.carrying and len(world.hand_bodies) == 2
    assert not world.carrying and saw_block
    placed = [cy for cy in world.cylinders if not cy.carried][0]
    assert placed.y > 90.0 + ROBOT_RADIUS  # to the robot's right (north, heading west)


def test_hands_can_be_switched_off_in_the_sim_url():
    from fakes.protocol_sim import SimOptionError, parse_sim_url
    assert parse_sim_url("sim://?arena=ltu")["hands"] is True
    assert parse_sim_url("sim://?arena=ltu&hands=0")["hands"] is False
    with pytest.raises(SimOptionError, match="hands"):
        parse_sim_url("sim://?arena=ltu&hands=2")


def test_the_teacher_waits_for_the_person_and_every_demonstration_still_succeeds():
    from khepera.app.dataset import run_demonstration
    for demonstration in ("load", "unload"):
        result = run_demonstration(demonstration, 11)
        assert [ok for _, kind, ok in result.teacher.hands] == [True]
        assert [e.kind for e in result.world.person.events] == [demonstration]


# --- the controllers' rules -------------------------------------------------------------

STOP, FORWARD, BLIND = "u:0,0", "u:5,5", "y:00000000"


@given(st.lists(st.sampled_from([STOP, FORWARD, "u:3,-3"]), min_size=0, max_size=30),
       st.lists(st.sampled_from([BLIND, "y:10000000", "y:22000000"]), min_size=30, max_size=30))
def test_trimming_and_collapsing_keep_the_moves_and_drop_only_idle_and_repeated_waits(actions, ys):
    events = [e for u, y in zip(actions, ys) for e in (u, y)]
    trimmed = trim_idle(events)
    stages = list(zip(trimmed[::2], trimmed[1::2]))
    moves = [(u, y) for u, y in zip(actions, ys) if u != STOP]
    if not moves:
        assert trimmed == []
        return
    assert stages[0][0] != STOP and stages[-1][0] != STOP
    assert [s for s in stages if s[0] != STOP] == moves  # every move, in order
    collapsed = collapse_waits(trimmed)
    pairs = list(zip(collapsed[::2], collapsed[1::2]))
    assert all(not (a == b and a[0] == STOP) for a, b in zip(pairs, pairs[1:]))
    assert [s for s in pairs if s[0] != STOP] == moves
    assert collapse_waits(collapsed) == collapsed


def _stage(k: int, action, level: int = 0) -> Stage:
    value = {0: 0, 1: 300, 2: 1000}[level]
    return Stage(k=k, t=k * 0.1, action=action, proximity=(value,) + (0,) * 7)


def _library(events) -> PSL:
    return PSL().fit([events])


def test_a_predicted_stop_that_nothing_ends_is_a_deadlock_with_a_moving_way_out():
    discretizer = Discretizer()
    # The teacher drove a little and then waited long: after a stop, PSL
    # predicts stop, and the blind robot's observation never changes.
    demo = [FORWARD, BLIND] * 3 + [STOP, BLIND] * 50
    controller = PSLController(_library(demo * 2), discretizer, name="corridor")
    action = controller.next_action(None)
    actions = []
    for k in range(3 * DEADLOCK_STAGES):
        action = controller.next_action(_stage(k, action if k else (0, 0)))
        actions.append(action)
    assert controller.deadlocks >= 1 and controller.fallbacks >= 1
    assert any(a != (0, 0) for a in actions[DEADLOCK_STAGES:])  # it does not wait forever


def test_a_stopped_robot_waits_while_something_moves_next_to_it():
    discretizer = Discretizer()
    driver = LibraryDriver({"x": _library([FORWARD, BLIND] * 20)}, discretizer)
    driver.reset()
    driver.moved = True
    k = 0
    for level in (0, 0, 2, 0):  # something comes and goes in front of the still robot
        driver.push(_stage(k, (0, 0), level))
        k += 1
    pair = driver.predict("x", STOP)
    assert pair == (0, 0) and driver.holds == 1  # the library says forward; it waits


def test_an_observation_a_library_never_saw_is_read_as_the_nearest_it_knows():
    discretizer = Discretizer()
    library = _library([FORWARD, "y:00000000", FORWARD, "y:00000000", "u:3,-3", "y:22222222",
                        "u:3,-3", "y:22222222"] * 3)

    def driven(proximity):
        driver = LibraryDriver({"x": library}, discretizer)
        driver.reset()
        driver.moved = True
        driver.push(Stage(k=0, t=0.0, action=(3, -3), proximity=proximity))
        return driver, driver.predict("x", "u:3,-3")

    novel, novel_action = driven((1000,) * 7 + (300,))   # y:22222221, never seen
    known, known_action = driven((1000,) * 8)            # y:22222222
    assert novel.substitutions == 1 and known.substitutions == 0
    assert novel_action == known_action
    plain = library.tracker()
    plain.push("u:3,-3")
    plain.push("y:22222221")
    assert plain.best_match() is None or plain.best_match().length < 2


# --- control on the simulated task, judged from ground truth ------------------------------

@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    """A model trained on a short demonstration set of one dataset seed."""
    from khepera.app.bench.control import train
    from khepera.app.dataset import Recipe
    recipe = Recipe(load_runs=7, corridor_minutes=4.0, unload_runs=9, task_runs=1,
                    validation_runs=1, test_runs=0)
    model, seeds = train(0, thresholds=(100, 190), recipe=recipe)
    assert not seeds & set(TEST_SEEDS)
    path = tmp_path_factory.mktemp("control") / "model.json.gz"
    model.save(path)
    return path


TEST_SEEDS = (100, 101, 102)


def test_each_skill_library_reproduces_loading_and_the_corridor_on_fixed_seeds(model_path):
    """A floor far below the benchmark's figure (docs/control.md): at least
    one of three runs loads the cylinder, and one passes the corridor."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel
    model = RecognitionModel.load(model_path)
    for scenario in ("load", "corridor_down"):
        outcomes = []
        for seed in TEST_SEEDS:
            teacher = run_one(scenario, seed, "teacher")
            assert teacher.success
            outcomes.append(run_one(scenario, seed, "per_skill", model, 3 * teacher.stages))
        assert sum(o.success for o in outcomes) >= 1, (scenario, [o.ended for o in outcomes])


def test_a_controller_that_only_waits_never_succeeds(model_path):
    """The judge is not fooled: without moving, nothing is loaded."""
    from khepera.app.bench.control import run_one
    from khepera.stream import ConstantController
    teacher = run_one("load", 100, "teacher")
    assert not _run_with("load", 100, ConstantController((0, 0)), 3 * teacher.stages)


def _run_with(scenario, seed, controller, budget) -> bool:
    import random
    from fakes.teacher import Teacher
    from khepera.app.bench.control import _Episode
    from khepera.app.control import Judge
    from khepera.app.dataset import sim_url
    from khepera.robot import Khepera
    from khepera.stream import SensorMotorLoop
    with Khepera(sim_url(seed)) as robot:
        world = lambda: robot.port.simulator.world  # noqa: E731
        teacher = Teacher(scenario, world, random.Random(f"khepera-teacher:{seed}"))
        judge = Judge(scenario, world, teacher, budget)
        SensorMotorLoop(robot, _Episode(controller, judge), subscribers=[judge]).run()
    return judge.success()


def test_the_gated_controller_reports_what_drives_and_the_lambdas(model_path):
    from khepera.app.recognition import RecognitionModel
    from khepera.robot import Khepera
    from khepera.stream import SensorMotorLoop
    model = RecognitionModel.load(model_path)
    controller = controller_for(model, "gated")
    with Khepera("sim://?realtime=0&arena=ltu&seed=9") as robot:
        SensorMotorLoop(robot, controller).run(200)
    status = controller.status()
    assert status["kind"] == "gated" and status["driving"] in model.skills
    assert abs(sum(status["lambdas"].values()) - 1) < 1e-9
    assert status["stages"] == 199 and 0 <= status["fallbacks"] <= 199


def test_controller_for_refuses_what_the_model_cannot_do(model_path):
    from khepera.app.recognition import RecognitionModel
    from khepera.errors import ModelError
    model = RecognitionModel.load(model_path)
    with pytest.raises(ModelError, match="unknown controller kind"):
        controller_for(model, "magic")
    with pytest.raises(ModelError, match="no skill"):
        controller_for(model, "skill", skill="juggle")
    with pytest.raises(ModelError, match="oracle"):
        controller_for(model, "gated_oracle")


# --- khepera drive ------------------------------------------------------------------------

def test_drive_summary_after_stages(model_path, capsys):
    assert main(["drive", str(model_path), "--no-hud", "--stages", "40", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    assert "drive: --stages 40 done after 40 stages" in out
    assert "loaded: no" in out and "fallbacks" in out and "deadlocks" in out


def test_drive_summary_when_the_budget_is_spent(model_path, capsys):
    assert main(["drive", str(model_path), "--no-hud", "--budget", "3", "--flat"]) == 0
    out = capsys.readouterr().out
    assert "drive: budget spent after 30 stages" in out and "flat controller" in out


@pytest.mark.parametrize("argv, words", [
    (["--port", "loop://", "--seed", "3"], "--seed"),
    (["--port", "sim://?arena=ltu&realtime=0", "--speed", "2"], "--speed"),
    (["--port", "sim://?arena=ltu&realtime=0", "--seed", "2"], "--seed"),
])
def test_drive_refuses_options_that_do_not_apply(model_path, capsys, argv, words):
    assert main(["drive", str(model_path), "--no-hud", *argv]) == 1
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and err.count("\n") == 1


def test_drive_gated_and_flat_are_exclusive(model_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["drive", str(model_path), "--gated", "--flat"])
    assert exit_.value.code == 2


@pytest.mark.parametrize("signum, words, code", [
    (signal.SIGTERM, "terminated (signal 15)", 128 + 15),
    (signal.SIGINT, "interrupted (Ctrl-C)", None),
])
def test_drive_summary_and_stop_on_a_signal(model_path, tmp_path, signum, words, code):
    wire = tmp_path / "wire.log"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen(
        [sys.executable, "-m", "khepera", "drive", str(model_path), "--no-hud",
         "--port", f"sim://?arena=ltu&seed=4&realtime=1&log={wire}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # until it drives (commands on the wire)
            if wire.exists() and wire.read_text().count("\n") > 20:
                break
            time.sleep(0.1)
        process.send_signal(signum)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert words in out, (out, err)
    assert "fallbacks" in out and "Traceback" not in err
    if code is not None:
        assert process.returncode == code
    else:
        assert process.returncode != 0
    assert wire.read_text().splitlines()[-1].strip().upper() == "D,0,0"


# --- khepera bench control ----------------------------------------------------------------

def test_bench_control_json_shape_with_the_teacher(capsys):
    assert main(["bench", "control", "--seeds", "100-101", "--controllers", "teacher",
                 "--scenarios", "load,unload", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for scenario in ("load", "unload"):
        cell = result["controllers"]["teacher"][scenario]
        assert cell["success_rate"] == 1.0 and cell["runs"] == 2
        assert {"median_time_s", "wall_contacts_per_run", "stuck_episodes_per_run",
                "fallback_rate"} <= set(cell)


def test_bench_control_refuses_unknown_names(capsys):
    assert main(["bench", "control", "--controllers", "teacher,magic"]) == 1
    assert "magic" in capsys.readouterr().err


def test_the_person_does_nothing_in_an_arena_without_the_task_regions():
    world = World(load_arena("box"), seed=1, hands=True)
    _advance(world, 3.0)  # stopped the whole time
    assert world.person.events == [] and world.hand_bodies == ()


def test_drive_display_shows_the_controller_not_teleop_lines(model_path):
    import io
    from rich.console import Console
    from khepera.app.commands.drive import _Watch, render
    from khepera.app.recognition import RecognitionModel
    from khepera.robot import Khepera
    from khepera.stream import SensorMotorLoop
    model = RecognitionModel.load(model_path)
    controller = controller_for(model, "gated")
    with Khepera("sim://?realtime=0&arena=ltu&seed=9") as robot:
        world = lambda: robot.port.simulator.world  # noqa: E731
        watch = _Watch(controller, world, model.discretizer, budget_stages=None)
        SensorMotorLoop(robot, controller, subscribers=[watch]).run(30)
        console = Console(file=io.StringIO(), width=100, color_system=None)
        console.print(render(watch.snapshot()))
    text = console.file.getvalue()
    assert f"driving {controller.driving}" in text and "lambda (gate)" in text
    assert all(skill in text for skill in model.skills) and "fallbacks" in text
    assert "task phase 1 of 4 (corridor > load > corridor > unload)" in text
    for teleop_only in ("dead-man", "latching", "not recording", "speed level"):
        assert teleop_only not in text


def test_a_model_without_control_libraries_still_drives_skill_by_skill(model_path):
    """A model from ``khepera train`` has no control libraries: the Bayes
    filter's libraries drive (untrimmed, waits not collapsed)."""
    from khepera.app.control import CONTROL_METHOD
    from khepera.app.recognition import RecognitionModel
    from khepera.robot import Khepera
    from khepera.stream import SensorMotorLoop
    model = RecognitionModel.load(model_path)
    del model.recognizers[CONTROL_METHOD]
    controller = controller_for(model, "gated")
    assert not controller.driver.collapse_waits
    with Khepera("sim://?realtime=0&arena=ltu&seed=9") as robot:
        SensorMotorLoop(robot, controller).run(100)
    assert controller.status()["driving"] in model.skills


def test_drive_without_the_task_in_the_world_says_it_cannot_judge(model_path, capsys):
    assert main(["drive", str(model_path), "--no-hud", "--stages", "10",
                 "--port", "sim://?arena=box&realtime=0"]) == 0
    assert "loaded / delivered: unknown" in capsys.readouterr().out


# --- khepera train and khepera sim --pty ---------------------------------------------------

def test_khepera_train_adds_the_control_libraries_drive_uses(tmp_path, capsys):
    from khepera.app.control import CONTROL_METHOD
    from khepera.app.dataset import QUICK, record_dataset
    from khepera.app.recognition import RecognitionModel
    record_dataset(tmp_path / "teacher", seed=7, recipe=QUICK)
    path = tmp_path / "model.json.gz"
    assert main(["train", str(tmp_path / "teacher"), "-o", str(path),
                 "--methods", "pslh,psle,bayes"]) == 0
    assert "control libraries: one per skill" in capsys.readouterr().out
    model = RecognitionModel.load(path)
    assert set(model.recognizers[CONTROL_METHOD].libraries) == set(model.skills)
    # Driving skill by skill now uses them (waits collapsed: only they are
    # trained that way).
    assert controller_for(model, "gated").driver.collapse_waits


def test_sim_pty_has_the_person_unless_no_hands():
    from khepera.app.cli import build_parser
    from khepera.app.commands.sim import make_body_for
    parser = build_parser()
    with_person = make_body_for(parser.parse_args(["sim", "--pty", "--arena", "ltu"]))
    assert with_person.person is not None and with_person.person.enabled
    without = make_body_for(parser.parse_args(["sim", "--pty", "--arena", "ltu", "--no-hands"]))
    assert without.person is None


# --- what the skills' demonstrations do after the hands --------------------------------

BACK, SPIN = "u:-5,-5", "u:3,-3"
FRONT = "y:00220000"  # something close ahead (sensors 2 and 3)


def _hand_demo(pushes: int) -> list:
    """Drive up, wait 20 stages while a hand comes and goes (the
    observation changes in the wait), push ``pushes`` stages, back off 5."""
    return ([FORWARD, BLIND] * 5 + [STOP, BLIND] * 8 + [STOP, "y:22000000"] * 4
            + [STOP, BLIND] * 8 + [FORWARD, FRONT] * pushes + [BACK, BLIND] * 5)


def test_the_plan_after_the_hands_is_the_demonstrations_median():
    from khepera.app.control import skill_plan
    plan = skill_plan([_hand_demo(8), _hand_demo(10), _hand_demo(30)])
    assert plan["forward"] == 10 and plan["moving"] == 15 and plan["after_forward"] == [-5, -5]
    # A wait in which nothing changes, or a short one, is no hand episode.
    assert skill_plan([[FORWARD, BLIND] * 5 + [STOP, BLIND] * 30 + [FORWARD, BLIND] * 5]) is None
    assert skill_plan([[FORWARD, BLIND] * 5 + [STOP, BLIND] * 3 + [STOP, "y:22000000"] * 3
                       + [FORWARD, BLIND] * 5]) is None


def _drive_after_hands(driver, name, stages):
    """Feed the driver a hand episode, then let ``name`` drive (its
    actions applied) for ``stages`` stages; returns the actions."""
    driver.reset()
    k, action = 0, (5, 5)
    for level in [0] * 3:
        driver.push(_stage(k, action, level)); driver.predict(name, FORWARD); k += 1
    action = (0, 0)
    # The robot held still (whatever predicted); the hand has gone for longer
    # than the settle rule waits.
    for level in [0] * 8 + [2] * 4 + [0] * (SETTLE_STAGES + 1):
        driver.push(_stage(k, action, level)); driver.predict(name, STOP); k += 1
    actions = []
    action = driver.predict(name, STOP)  # the first move after the hands
    actions.append(action)
    for _ in range(stages - 1):
        stage = Stage(k=k, t=k * 0.1, action=action, proximity=(0, 0, 1000, 1000, 0, 0, 0, 0))
        driver.push(stage)
        action = driver.predict(name, driver.discretizer.actions.symbol(action))
        actions.append(action)
        k += 1
    return actions


def test_the_push_lasts_as_demonstrated_and_then_the_skill_is_over():
    """A library that would push forever (it saw only pushing) pushes as
    long as the demonstrations did, backs off as they did, and once the
    skill's moves after the hands are done, stops."""
    discretizer = Discretizer()
    library = _library([FORWARD, FRONT] * 40)
    plan = {"moving": 20, "forward": 10, "after_forward": [-5, -5], "demonstrations": 3}
    driver = LibraryDriver({"unload": library}, discretizer, plans={"unload": plan})
    actions = _drive_after_hands(driver, "unload", 30)
    assert driver.hand_episodes == 1 and driver.hand_owner == "unload"
    back = actions.index((-5, -5))
    assert 9 <= actions[:back].count((5, 5)) <= 11  # the pushes: as long as demonstrated
    assert driver.plan_done("unload") and actions[-1] == (0, 0)
    # Without a plan the same library pushes on.
    plain = LibraryDriver({"unload": library}, discretizer)
    pushes = _drive_after_hands(plain, "unload", 30)
    assert (-5, -5) not in pushes and pushes[-20:] == [(5, 5)] * 20


def test_a_gated_skill_that_is_over_hands_over_to_the_next_in_the_task():
    from khepera.app.control import GatedController
    discretizer = Discretizer()
    libraries = {"load": _library([FORWARD, BLIND] * 20), "corridor": _library([SPIN, BLIND] * 20)}
    plan = {"moving": 5, "forward": 0, "after_forward": None, "demonstrations": 3}
    controller = GatedController(libraries, discretizer, oracle=lambda: "load",
                                 plans={"load": plan}, successors={"load": "corridor"})
    controller.oracle = None  # the gate decides (a fake that keeps load ahead)

    class Gate:
        def update_one(self, event): pass
        def reset(self): pass
        def lambdas(self): return {"load": 0.9, "corridor": 0.1}
    controller.gate = Gate()
    controller.next_action(None)
    controller.driving = "load"
    action = (5, 5)
    levels = [0] * 3 + [0] * 8 + [2] * 4 + [0] * 8
    stopped = [False] * 3 + [True] * 20
    for k, (level, stop) in enumerate(zip(levels, stopped)):
        action = controller.next_action(_stage(k, (0, 0) if stop else (5, 5), level))
    for k in range(len(levels), len(levels) + 10):
        action = controller.next_action(_stage(k, action))
    assert controller.driving == "corridor" and "load" in controller.done
    assert action == (3, -3)  # the corridor library drives, although the gate prefers load


def _drive_then_stop(driver: LibraryDriver, skill: str, still: list) -> int:
    """Reset ``driver``, drive 3 stages ahead with nothing in view, then
    stand still for one stage per proximity tuple of ``still``; returns the
    next stage number."""
    driver.reset()
    k = 0
    for proximity in [(0,) * 8] * 3 + still:
        moving = k < 3
        driver.push(Stage(k=k, t=k / 10, action=(5, 5) if moving else (0, 0), proximity=proximity))
        driver.predict(skill, FORWARD if moving else STOP)
        k += 1
    return k


def test_a_reading_flickering_at_a_threshold_is_no_hand_and_a_hand_is_one():
    """A robot stopped with a reading at a threshold sees its level flicker
    with the noise; that is no hand episode (no turn-around follows). A
    hand coming into the sensors' plane is one."""
    discretizer = Discretizer()  # medium threshold: the default's
    medium = discretizer.thresholds[0]
    library = _library([FORWARD, BLIND] * 20)
    plan = {"moving": 50, "forward": 0, "turn": 10, "turn_way": [3, -3],
            "after_forward": None, "demonstrations": 3}

    def episodes(readings):
        driver = LibraryDriver({"load": library}, discretizer, plans={"load": plan},
                               calibration=SIM_SENSORS)
        # two sensors at the threshold, as in front of a wall
        k = _drive_then_stop(driver, "load", [(value,) * 2 + (0,) * 6 for value in readings])
        driver.push(Stage(k=k, t=k / 10, action=(5, 5), proximity=(0,) * 8))
        return driver.hand_episodes

    flicker = [medium - 3, medium + 3] * 15  # both levels flip every stage
    assert episodes(flicker) == 0
    hand = [medium - 3] * 8 + [1000] * 6 + [medium - 3] * 16
    assert episodes(hand) == 1


def test_each_skill_turns_its_own_way_round_after_its_hands():
    """The load's demonstrations turn left after their hands, the unload's
    right: after the load's hands the robot turns left, and after the
    unload's, later, right (not the way the previous hands' turn went)."""
    discretizer = Discretizer()
    libraries = {name: _library([FORWARD, BLIND] * 20) for name in ("load", "unload")}
    plans = {"load": {"moving": 50, "forward": 0, "turn": 4, "turn_way": [-3, 3],
                      "after_forward": None, "demonstrations": 3},
             "unload": {"moving": 50, "forward": 0, "turn": 4, "turn_way": [3, -3],
                        "after_forward": None, "demonstrations": 3}}
    driver = LibraryDriver(libraries, discretizer, plans=plans, calibration=SIM_SENSORS)
    driver.reset()
    k, action = 0, (5, 5)

    def step(name, proximity=(0,) * 8):
        nonlocal k, action
        driver.push(Stage(k=k, t=k / 10, action=action, proximity=proximity))
        k += 1
        action = driver.predict(name, discretizer.actions.symbol(action))
        return action

    def hands(name):
        """Stopped while a hand comes and goes; the first moves after it."""
        nonlocal k, action
        action = (0, 0)
        for value in [0] * 8 + [1000] * 6 + [0] * (SETTLE_STAGES + 4):
            driver.push(Stage(k=k, t=k / 10, action=(0, 0),
                              proximity=(value,) + (0,) * 7))
            driver.predict(name, STOP)
            k += 1
        return [step(name) for _ in range(4)]

    for _ in range(3):
        step("load")
    assert hands("load") == [(-3, 3)] * 4
    for _ in range(10):
        step("unload")
    assert hands("unload") == [(3, -3)] * 4


def test_driving_on_with_a_wall_close_on_one_side_arcs_away_from_it():
    """The skill controllers keep clear of the walls: a forward key with
    the left side close (and the right not) becomes the right arc, and the
    mirror; flat PSL (without the rule) drives on."""
    discretizer = Discretizer()
    library = _library([FORWARD, BLIND] * 20)

    def action(proximity, keep_clear):
        driver = LibraryDriver({"x": library}, discretizer, keep_clear=keep_clear)
        driver.reset()
        driver.moved = True
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=proximity))
        return driver.predict("x", FORWARD)

    left_wall = (1000, 600, 0, 0, 0, 0, 0, 0)
    right_wall = (0, 0, 0, 0, 600, 1000, 0, 0)
    assert action(left_wall, True) == (5, 3) and action(right_wall, True) == (3, 5)
    assert action((0,) * 8, True) == (5, 5)
    assert action((1000, 0, 0, 0, 0, 1000, 0, 0), True) == (5, 5)  # both sides: the corridor
    assert action(left_wall, False) == (5, 5)


def test_after_the_hands_the_robot_squares_up_to_the_cylinder_and_pushes_it():
    """The unload plan: turn one way as long as demonstrated; if the front
    sensor on that side still reads the cylinder closer, turn on until the
    front pair reads it alike; then push, held as long as demonstrated, even
    though the library would back off at once."""
    discretizer = Discretizer()
    right, back = "u:3,-3", "u:-5,-5"
    library = _library([right, BLIND] * 5 + [back, "y:00220000"] * 10)
    plan = {"moving": 40, "forward": 8, "turn": 5, "turn_way": [3, -3],
            "after_forward": [-5, -5], "demonstrations": 3}
    driver = LibraryDriver({"unload": library}, discretizer, plans={"unload": plan},
                           calibration=SIM_SENSORS)
    k = _drive_then_stop(driver, "unload", [(0,) * 5 + (value, 0, 0) for value in
                                            [0] * 8 + [1000] * 6 + [0] * (SETTLE_STAGES + 2)])
    # The cylinder, after the hands: on the right; the robot turns to it.
    seen = [(0, 0, 0, 300, 900, 0, 0, 0)] * 5 + [(0, 0, 400, 1000, 200, 0, 0, 0)] * 3 + \
        [(0, 0, 1000, 1000, 0, 0, 0, 0)] * 20
    actions = [driver.predict("unload", STOP)]
    for proximity in seen:
        driver.push(Stage(k=k, t=k / 10, action=actions[-1], proximity=proximity)); k += 1
        actions.append(driver.predict("unload", discretizer.actions.symbol(actions[-1])))
    # 5 spins demonstrated; then on while the right front sensor reads more
    # (the decision after each of the 8 lopsided views is a spin).
    assert actions[:9] == [(3, -3)] * 9
    pushes = actions[9:]
    first_back = pushes.index((-5, -5))
    assert pushes[:first_back] == [(5, 5)] * first_back and 7 <= first_back <= 9
    # Without the plan the library backs off straight after its turn.
    plain = LibraryDriver({"unload": library}, discretizer)
    plain.reset()
    plain.moved = True
    plain.push(Stage(k=0, t=0.0, action=(3, -3), proximity=(0, 0, 1000, 1000, 0, 0, 0, 0)))
    assert plain.predict("unload", right) != (5, 5)


def test_successors_come_from_the_whole_task_runs_marks():
    from types import SimpleNamespace
    from khepera.app.control import successors
    marks = [{"corridor"}, {"corridor", "load"}, {"load"}, {"corridor", "load"}, {"corridor"},
             {"corridor", "unload"}, {"unload"}]
    run = SimpleNamespace(stages=[SimpleNamespace(marks=frozenset(m)) for m in marks])
    assert successors([run], ("load", "corridor", "unload")) == {"corridor": "unload",
                                                                  "load": "corridor"}


def test_repeated_passes_grow_the_context_a_turn_needs():
    """One pass leaves a context too short to tell which way a turn goes;
    the passes of train_until_settled grow it where the data needs it."""
    from khepera.app.control import train_until_settled
    left, right = "u:-3,3", "u:3,-3"
    a = [STOP, "y:10000000", left, "y:01000000", left, "y:01000000", left, "y:00000000"]
    b = [STOP, "y:00000001", right, "y:01000000", right, "y:01000000", right, "y:00000000"]
    one = PSL().fit([a, b])
    settled = train_until_settled([a, b])
    assert len(settled) > len(one)

    def replay(library, seq):
        tracker = library.tracker()
        wrong = 0
        for i, event in enumerate(seq[:-1]):
            tracker.push(event)
            if seq[i + 1].startswith("u:") and tracker.predict() != seq[i + 1]:
                wrong += 1
        return wrong
    assert replay(one, a) + replay(one, b) > 0   # one pass: the turn flips
    assert replay(settled, a) + replay(settled, b) == 0


def test_the_trained_model_has_the_plans_and_the_task_order(model_path):
    from khepera.app.recognition import RecognitionModel
    control = RecognitionModel.load(model_path).training["control"]
    assert set(control["plans"]) == {"load", "unload"}  # the corridor has no hands
    assert control["plans"]["unload"]["forward"] > 0 and control["plans"]["load"]["moving"] > 0
    assert control["successors"]["load"] == "corridor"


def test_after_the_hands_the_turn_is_held_as_long_and_one_way_as_demonstrated():
    """A library that flips between the two spins (the teacher turns
    around either way) turns one way round for the demonstrations' median
    number of spin stages after the hands, then drives as it predicts."""
    from khepera.app.control import skill_plan
    left, right = "u:-3,3", "u:3,-3"
    turns = [[FORWARD, BLIND] * 5 + [STOP, BLIND] * 8 + [STOP, "y:20000000"] * 4
             + [STOP, BLIND] * 8 + [way, BLIND] * n + [FORWARD, BLIND] * 10
             for way, n in ((right, 30), (right, 34), (left, 40))]
    plan = skill_plan(turns)
    assert plan["turn"] == 34 and plan["turn_way"] == [3, -3]
    # Blind while turning: which way is a coin.
    from khepera.app.control import train_until_settled
    flipping = train_until_settled([collapse_waits(t) for t in turns])
    driver = LibraryDriver({"load": flipping}, Discretizer(), plans={"load": plan},
                           collapse_waits=True)
    actions = _drive_after_hands(driver, "load", 45)
    assert actions[:34] == [(3, -3)] * 34
    assert actions[34:] != [(3, -3)] * 11  # then the library is free again
    plain = LibraryDriver({"load": flipping}, Discretizer(), collapse_waits=True)
    assert _drive_after_hands(plain, "load", 45)[:34] != [(3, -3)] * 34


def test_handovers_come_from_where_the_task_runs_mark_the_next_skill():
    from types import SimpleNamespace
    from khepera.app.control import handovers
    discretizer = Discretizer()
    actions = [(5, 5)] * 5 + [(0, 0)] * 20 + [(3, -3)] * 30 + [(5, 5)] * 20
    levels = [0] * 5 + [0] * 8 + [2] * 4 + [0] * 8 + [0] * 50
    marks = [{"load"}] * 60 + [{"load", "corridor"}] * 10 + [{"corridor"}] * 5
    stages = [Stage(k=k, t=k / 10, action=a, proximity=({0: 0, 2: 1000}[v],) + (0,) * 7,
                    marks=frozenset(m)) for k, (a, v, m) in enumerate(zip(actions, levels, marks))]
    run = SimpleNamespace(stages=stages)
    assert handovers([run], ("load", "corridor", "unload"), discretizer) == {"load": 35}


def test_the_gate_weighs_the_skills_by_what_the_robot_sees_not_by_its_own_actions():
    """Both libraries predict the forward key; only one predicts the wall
    ahead the robot sees: that skill takes over from the one driving."""
    from khepera.app.control import GatedController, ObservationGate
    discretizer = Discretizer()
    libraries = {"open": _library([FORWARD, BLIND] * 30), "wall": _library([FORWARD, FRONT] * 30)}
    gate = ObservationGate(libraries, switch_probability=0.01, epsilon=1e-3, tempering=1.0)
    controller = GatedController(libraries, discretizer, gate=gate)
    controller.next_action(None)
    assert controller.driving == "open"
    action = (5, 5)
    for k in range(10):
        stage = Stage(k=k, t=k / 10, action=action, proximity=(0, 0, 1000, 1000, 0, 0, 0, 0))
        action = controller.next_action(stage)
    lambdas = controller.lambdas()
    assert controller.driving == "wall" and lambdas["wall"] > 0.9
    assert abs(sum(lambdas.values()) - 1) < 1e-9


@given(st.lists(st.dictionaries(st.sampled_from(["a", "b", "c"]),
                                st.floats(0, 1, allow_nan=False), min_size=3, max_size=3),
                max_size=30))
def test_the_observation_gate_keeps_a_distribution(updates):
    from khepera.app.control import ObservationGate
    gate = ObservationGate(("a", "b", "c"), 0.01, 1e-3, 1.0)
    for likelihoods in updates:
        gate.update(likelihoods)
    lambdas = gate.lambdas()
    assert abs(sum(lambdas.values()) - 1) < 1e-9 and all(0 <= v <= 1 for v in lambdas.values())


def test_the_unload_skill_pushes_the_cylinder_as_far_as_demonstrated_on_fixed_seeds(model_path):
    """A floor below the benchmark's figure (docs/control.md; 5 of these
    six with the tests' smaller training set, 3 with the previous round's
    rules): in at least three of six runs the unload library
    sets the cylinder down in the corner and pushes it 70-160 mm (the push
    length from the demonstrations)."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel
    model = RecognitionModel.load(model_path)
    outcomes = []
    for seed in range(100, 106):
        teacher = run_one("unload", seed, "teacher")
        outcomes.append(run_one("unload", seed, "per_skill", model, 3 * teacher.stages))
    assert sum(o.success for o in outcomes) >= 3, [(o.ended, o.push_mm) for o in outcomes]
    assert all(o.push_mm is None or o.push_mm < 200 for o in outcomes)  # never pushed on and on


def test_the_gated_controller_does_the_whole_task_on_fixed_seeds(model_path):
    """The floor (docs/control.md; measured with the tests' smaller
    training set on these eight seeds: 5 done, 7 loaded, 5 set down in the
    room; the gate without the task's order and phase durations: 1 done
    and 1 set down on 100-111): loaded, carried back, unloaded and pushed."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel
    model = RecognitionModel.load(model_path)
    outcomes = []
    for seed in range(100, 108):
        teacher = run_one("task", seed, "teacher")
        outcomes.append(run_one("task", seed, "gated", model, 3 * teacher.stages))
    report = [(o.ended, o.loaded, o.unloaded, o.push_mm) for o in outcomes]
    assert sum(o.loaded for o in outcomes) >= 5, report
    assert sum(o.unloaded for o in outcomes) >= 3, report  # carried back to the room
    assert sum(o.success for o in outcomes) >= 2, report


def test_the_task_order_and_phase_durations_come_from_the_whole_task_runs():
    from types import SimpleNamespace
    from khepera.app.control import phase_durations, task_order
    skills = ("load", "corridor", "unload")
    marks = ([{"corridor"}] * 10 + [{"corridor", "load"}] * 2 + [{"load"}] * 6
             + [{"load", "corridor"}] * 2 + [{"corridor"}] * 20 + [{"corridor", "unload"}] * 2
             + [{"unload"}] * 8)
    actions = [(5, 5)] * 14 + [(0, 0)] * 4 + [(5, 5)] * 36
    stages = [Stage(k=k, t=k / 10, action=a, proximity=(0,) * 8, marks=frozenset(m))
              for k, (a, m) in enumerate(zip(actions, marks))]
    run = SimpleNamespace(stages=stages)
    assert task_order([run], skills) == ["corridor", "load", "corridor", "unload"]
    # corridor until load's mark appears, load (4 of its 8 stages stopped)
    # until the corridor's mark comes back, corridor until unload's, unload.
    assert phase_durations([run], skills, Discretizer()) == [10, 4, 22, 10]
    assert task_order([], skills) == [] and phase_durations([], skills, Discretizer()) == []


def _phased(lambdas, durations, plans=None):
    """A gated controller over three blind libraries whose gate always
    says ``lambdas``, with the task order corridor, load, corridor, unload."""
    from khepera.app.control import GatedController
    libraries = {name: _library([FORWARD, BLIND] * 20) for name in ("corridor", "load", "unload")}
    controller = GatedController(libraries, Discretizer(), oracle=lambda: "corridor",
                                 plans=plans or {}, order=["corridor", "load", "corridor", "unload"],
                                 durations=durations)
    controller.oracle = None

    class Gate:
        def update_one(self, event): pass
        def update(self, likelihoods): pass
        def reset(self): pass
        def lambdas(self): return dict(lambdas)
    controller.gate = Gate()
    return controller


def _drive(controller, stages):
    seen = []
    action = controller.next_action(None)
    for k in range(stages):
        action = controller.next_action(_stage(k, action if action != (0, 0) else (5, 5)))
        seen.append((controller.phase, controller.driving))
    return seen


def test_the_next_phase_takes_over_only_after_the_demonstrated_duration():
    """The gate prefers load from the first stage; the corridor phase (10
    moving stages in the demonstrations) still drives for all of them (a
    minimum dwell), then load takes over."""
    from khepera.app.control import MIN_DWELL
    controller = _phased({"corridor": 0.1, "load": 0.8, "unload": 0.1}, [10, None, 30, None])
    seen = _drive(controller, 20)
    first_load = next(k for k, (_, d) in enumerate(seen) if d == "load")
    assert first_load >= MIN_DWELL * 10 - 1
    assert seen[first_load] == (1, "load") and seen[-1] == (1, "load")
    assert all(driving == "corridor" for _, driving in seen[:first_load])


def test_a_phase_the_gate_never_ends_is_over_after_its_demonstrated_duration():
    """The gate keeps the corridor ahead: at MAX_DWELL times the
    demonstrated 10 moving stages the load phase begins anyway."""
    from khepera.app.control import MAX_DWELL
    controller = _phased({"corridor": 0.9, "load": 0.05, "unload": 0.05}, [10, None, 30, None])
    seen = _drive(controller, 30)
    first_load = next(k for k, (_, d) in enumerate(seen) if d == "load")
    assert first_load <= math.ceil(MAX_DWELL * 10) + 1


def test_after_the_load_s_hands_and_turn_the_corridor_drives_on_the_task_s_clock():
    """The load (no push after its hands) is over when its turn after the
    hands is done: the next corridor phase drives from there, even though
    the whole-task runs mark it only 12 moving stages after the hands; that
    phase's demonstrated duration counts from their mark, so its clock
    starts 12 - 4 stages before zero."""
    plan = {"moving": 50, "forward": 0, "turn": 4, "turn_way": [3, -3],
            "after_forward": None, "demonstrations": 3}
    controller = _phased({"corridor": 0.9, "load": 0.05, "unload": 0.05}, [5, None, 30, None],
                         plans={"load": plan})
    controller.handovers = {"load": 12}
    action = controller.next_action(None)
    k = 0
    while controller.phase == 0:  # the first corridor phase, then load
        action = controller.next_action(_stage(k, (5, 5))); k += 1
    assert controller.driving == "load"
    for value in [0] * 8 + [1000] * 6 + [0] * (SETTLE_STAGES + 4):  # the hands at work
        action = controller.next_action(Stage(k=k, t=k / 10, action=(0, 0),
                                              proximity=(value,) + (0,) * 7)); k += 1
    seen = [(controller.driving, action, controller.phase_moving)]  # the first move
    for _ in range(8):
        action = controller.next_action(_stage(k, action))
        k += 1
        seen.append((controller.driving, action, controller.phase_moving))
    assert [a for _, a, _ in seen[:4]] == [(3, -3)] * 4  # the load's turn, held
    assert [d for d, _, _ in seen[:4]] == ["load"] * 4
    assert seen[4][0] == "corridor" and controller.phase == 2
    assert seen[4][2] == 4 - 12  # handed over 4 moving stages after the hands, not 12


def test_a_skill_of_a_later_part_of_the_task_never_drives_before_the_hands():
    """Before loading, unload may not drive however far ahead the gate
    puts it: the part of the task under way is corridor then load, and
    load (it waits for the hands) ends only with them."""
    plan = {"moving": 5, "forward": 0, "turn": 0, "turn_way": None, "after_forward": None,
            "demonstrations": 3}
    controller = _phased({"corridor": 0.05, "load": 0.05, "unload": 0.9}, [10, None, 30, None],
                         plans={"load": plan, "unload": plan})
    seen = _drive(controller, 60)
    assert {driving for _, driving in seen} == {"corridor", "load"}
    assert seen[-1] == (1, "load")


def test_the_benchmark_starts_the_gated_controller_in_the_scenario_s_phase():
    from types import SimpleNamespace
    from khepera.app.bench.control import start_phase
    model = SimpleNamespace(training={"control": {"order": ["corridor", "load", "corridor",
                                                            "unload"]}})
    assert [start_phase(model, s) for s in ("task", "corridor_up", "load", "corridor_down",
                                             "unload")] == [0, 0, 1, 2, 3]
    assert start_phase(SimpleNamespace(training={}), "unload") is None


# --- before the hands: the approach ------------------------------------------------------

def test_before_hands_keeps_a_demonstration_up_to_its_hand_episode():
    from khepera.app.control import before_hands
    demo = _hand_demo(8)
    approach = before_hands(demo)
    # The drive up and the whole wait for the hands; not the push after them.
    assert approach == demo[:2 * (5 + 20)]
    assert before_hands([FORWARD, BLIND] * 5 + [STOP, BLIND] * 30) == []  # no hands: nothing


def test_before_the_hands_a_skill_is_driven_by_its_approach_library():
    """A skill whose library, from what it did after the hands, turns on the
    spot (the turn-around) drives up with its approach library until the
    hands have acted; after them its own library drives."""
    discretizer = Discretizer()
    whole, approach = _library([SPIN, BLIND] * 20), _library([FORWARD, BLIND] * 20)
    plan = {"moving": 50, "forward": 0, "turn": 0, "turn_way": None, "after_forward": None,
            "demonstrations": 3}

    def first_moves(approach_libraries):
        driver = LibraryDriver({"load": whole}, discretizer, collapse_waits=True,
                               plans={"load": plan}, approach=approach_libraries)
        driver.reset()
        actions, action = [], (5, 5)
        for k in range(5):
            driver.push(_stage(k, action))
            action = driver.predict("load", discretizer.actions.symbol(action))
            actions.append(action)
        return driver, actions

    driver, actions = first_moves({"load": approach})
    assert actions == [(5, 5)] * 5
    assert first_moves(None)[1][-1] == (3, -3)  # without it: the turn-around, before any hands
    after = _drive_after_hands(driver, "load", 5)
    assert driver.hand_owner == "load" and after[-1] == (3, -3)  # its own library, after them


def test_a_skill_does_not_stop_for_the_hands_short_of_where_its_demonstrations_stopped():
    """The library stops as soon as something is ahead; the demonstrations
    stopped only once the front sensors read at least the plan's
    stop_reading (raw): short of that the robot drives on."""
    discretizer = Discretizer()
    library = _library(([FORWARD, BLIND] * 5 + [FORWARD, FRONT] + [STOP, FRONT] * 3) * 3)
    plan = {"moving": 50, "forward": 0, "turn": 0, "turn_way": None, "after_forward": None,
            "demonstrations": 3, "stop_reading": 800}

    def ahead(front):
        driver = LibraryDriver({"load": library}, discretizer, collapse_waits=True,
                               plans={"load": plan})
        driver.reset()
        action = (5, 5)
        for k in range(5):
            driver.push(_stage(k, action))
            action = driver.predict("load", FORWARD)
        driver.push(Stage(k=5, t=0.5, action=action, proximity=(0, 0, front, front, 0, 0, 0, 0)))
        return driver.predict("load", FORWARD)

    assert discretizer.level(600) == discretizer.level(1000)  # the same observation
    assert ahead(600) == (5, 5)   # 600 < 800: farther than any demonstration stopped
    assert ahead(1000) == (0, 0)  # as close as they came: the stop for the hands


def test_two_readings_flickering_at_a_threshold_do_not_hold_a_stopped_robot():
    """A stopped robot waits while something moves next to it (settle).
    Two readings at a threshold flip two levels with the noise alone; with
    the control libraries that is no movement (the raw readings moved by
    less than the noise) and the robot drives on; read from the levels, it
    would wait for ever (seen on training set 2: stopped in the room)."""
    discretizer = Discretizer()
    medium = discretizer.thresholds[0]
    library = _library([FORWARD, BLIND] * 20)

    flicker = [medium - 3 if k % 2 else medium + 3 for k in range(1, 3 * SETTLE_STAGES)]

    def after(readings, collapse):
        driver = LibraryDriver({"x": library}, discretizer, collapse_waits=collapse,
                               calibration=SIM_SENSORS)
        driver.reset()
        driver.push(_stage(0, (5, 5)))
        driver.predict("x", FORWARD)
        for k, value in enumerate(readings, start=1):
            driver.push(Stage(k=k, t=k / 10, action=(0, 0), proximity=(value,) * 2 + (0,) * 6))
        return driver.predict("x", STOP)

    assert after(flicker, True) == (5, 5)
    assert after(flicker, False) == (0, 0)
    # A hand that came and went 3 stages ago still holds it (settle).
    hand = flicker[:14] + [1000] * 3 + [medium - 3] * 3
    assert after(hand, True) == (0, 0)
