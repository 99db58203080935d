"""PSL drives: the person's hands in the world, the controllers' rules, the
task judged from ground truth, ``khepera drive`` and ``khepera bench control``.

Success is judged in virtual time on a fixed small seed set with a floor far
below the benchmark's figure (docs/control.md), so these cannot flake but
fail when control is broken. No timing assertions.
"""

from __future__ import annotations

import functools
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fakes.arena import ROBOT_RADIUS, load_arena
from fakes.person import HAND_RADIUS, LOAD_TIMELINE, REACTION_S, UNLOAD_TIMELINE
from fakes.world import World
from khepera.app.cli import main
from khepera.app.control import controller_for

#: Any worker may run any of these tests (tests/conftest.py).
SPREAD_OVER_WORKERS = True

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
            ((hx, hy, radius),) = seen.hand_bodies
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


# --- control on the simulated task, judged from ground truth ------------------------------


@pytest.fixture(scope="module")
def model_path(control_model):
    """A model trained on a short demonstration set of one dataset seed
    (tests/conftest.py: made once per run, shared with the ablation's test)."""
    assert not control_model.seeds & set(TEST_SEEDS)
    return control_model.path


TEST_SEEDS = (100, 101, 102)


@pytest.fixture(scope="session")
def shared_run(shared_artifact, control_model):
    """``shared_run(scenario, seed, kind, budget=None)``: bench control's
    ``run_one`` of ``kind`` (the teacher, or a controller of the tests'
    model) with every rule on, made once per test run whichever worker asks
    first (tests/conftest.py, :func:`shared_artifact`): a run is
    deterministic, and several tests budget by the same teacher's run or
    judge the same controller's (any worker runs them, SPREAD_OVER_WORKERS)."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel

    @functools.cache
    def run(scenario: str, seed: int, kind: str, budget: int | None = None):
        def build(folder: Path) -> None:
            model = None if kind == "teacher" else RecognitionModel.load(control_model.path)
            outcome = run_one(scenario, seed, kind, model, budget)
            (folder / "outcome.pickle").write_bytes(pickle.dumps(outcome))

        folder = shared_artifact(f"control-run-{scenario}-{seed}-{kind}-{budget}", build)
        return pickle.loads((folder / "outcome.pickle").read_bytes())

    return run


@pytest.fixture(scope="session")
def teacher_stages(shared_run):
    """``teacher_stages(scenario, seed)``: the stages the scripted teacher
    takes for ``scenario`` on ``seed`` (the budgets' unit)."""
    return lambda scenario, seed: shared_run(scenario, seed, "teacher").stages


def test_each_skill_library_reproduces_loading_and_the_corridor_on_fixed_seeds(
    model_path, shared_run
):
    """A floor far below the benchmark's figure (docs/control.md): at least
    one of three runs loads the cylinder, and one passes the corridor."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel

    model = RecognitionModel.load(model_path)
    for scenario in ("load", "corridor_down"):
        outcomes = []
        for seed in TEST_SEEDS:
            teacher = shared_run(scenario, seed, "teacher")
            assert teacher.success
            outcomes.append(run_one(scenario, seed, "per_skill", model, 3 * teacher.stages))
        assert sum(o.success for o in outcomes) >= 1, (scenario, [o.ended for o in outcomes])


def test_a_controller_that_only_waits_never_succeeds(teacher_stages):
    """The judge is not fooled: without moving, nothing is loaded."""
    from khepera.stream import ConstantController

    assert not _run_with("load", 100, ConstantController((0, 0)), 3 * teacher_stages("load", 100))


def _run_with(scenario, seed, controller, budget) -> bool:
    import random

    from fakes.teacher import Teacher
    from khepera.app.bench.control import _Episode
    from khepera.app.bench.judge import Judge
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


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--port", "loop://", "--seed", "3"], "--seed"),
        (["--port", "sim://?arena=ltu&realtime=0", "--speed", "2"], "--speed"),
        (["--port", "sim://?arena=ltu&realtime=0", "--seed", "2"], "--seed"),
    ],
)
def test_drive_refuses_options_that_do_not_apply(model_path, capsys, argv, words):
    assert main(["drive", str(model_path), "--no-hud", *argv]) == 1
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and err.count("\n") == 1


def test_drive_without_an_unknown_rule_is_one_sentence_and_exit_2(model_path, capsys):
    assert main(["drive", str(model_path), "--no-hud", "--without", "magic"]) == 2
    err = capsys.readouterr().err
    assert "'magic'" in err and "phases" in err and err.count("\n") == 1


def test_drive_gated_and_flat_are_exclusive(model_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["drive", str(model_path), "--gated", "--flat"])
    assert exit_.value.code == 2


@pytest.mark.parametrize(
    "signum, words, code",
    [
        (signal.SIGTERM, "terminated (signal 15)", 128 + 15),
        (signal.SIGINT, "interrupted (Ctrl-C)", None),
    ],
)
def test_drive_summary_and_stop_on_a_signal(model_path, tmp_path, signum, words, code):
    wire = tmp_path / "wire.log"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "khepera",
            "drive",
            str(model_path),
            "--no-hud",
            "--port",
            f"sim://?arena=ltu&seed=4&realtime=1&log={wire}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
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
    assert (
        main(
            [
                "bench",
                "control",
                "--seeds",
                "100-101",
                "--controllers",
                "teacher",
                "--scenarios",
                "load,unload",
                "--json",
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    for scenario in ("load", "unload"):
        cell = result["controllers"]["teacher"][scenario]
        assert cell["success_rate"] == 1.0 and cell["runs"] == 2
        assert {
            "median_time_s",
            "wall_contacts_per_run",
            "stuck_episodes_per_run",
            "fallback_rate",
        } <= set(cell)


def test_bench_control_refuses_unknown_names(capsys):
    assert main(["bench", "control", "--controllers", "teacher,magic"]) == 1
    assert "magic" in capsys.readouterr().err


def test_bench_control_without_an_unknown_rule_is_one_sentence_and_exit_2(capsys):
    from khepera.app.control import RULE_NAMES

    assert main(["bench", "control", "--without", "settle,nosuchrule", "--seeds", "100"]) == 2
    err = capsys.readouterr().err
    assert "nosuchrule" in err and err.count("\n") == 1 and "Traceback" not in err
    assert all(name in err for name in RULE_NAMES)  # it lists the valid names
    assert "settle'" not in err  # only the unknown one is named as unknown


def test_bench_control_json_is_the_same_with_jobs(model_path, capsys):
    argv = [
        "bench",
        "control",
        "--model",
        str(model_path),
        "--seeds",
        "100-101",
        "--controllers",
        "per_skill",
        "--scenarios",
        "load",
        "--json",
    ]
    assert main(argv) == 0
    one = json.loads(capsys.readouterr().out)
    assert main(argv + ["--jobs", "2"]) == 0
    two = json.loads(capsys.readouterr().out)
    # The meta block names the command as typed (--jobs included) and the time.
    assert two.pop("meta")["command"].endswith("--jobs 2")
    one.pop("meta")
    assert two == one
    assert one["controllers"]["per_skill"]["load"]["runs"] == 2


@pytest.mark.parametrize("rule", ["phases", "hand-over"])
def test_without_a_rule_that_matters_the_gated_task_is_judged_differently(
    model_path, rule, shared_run, teacher_stages
):
    """Measured with the tests' training set on seed 100: done with every
    rule on; stuck, loaded but never set down, without the task's phases or
    without the hand-over."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel

    model = RecognitionModel.load(model_path)
    budget = 3 * teacher_stages("task", 100)
    on = shared_run("task", 100, "gated", budget)  # the same run for every rule
    off = run_one("task", 100, "gated", model, budget, without={rule})
    assert on.success and not off.success, (on.ended, off.ended)


def test_trained_at_the_default_noise_and_run_at_three_times_it_the_task_is_done(
    model_path, teacher_stages
):
    """Rule ``rejudge-stop``: the tests' model, trained at the default noise,
    on a robot three times as noisy (seeds 100-102). A floor far below the
    benchmark's figure (docs/control.md): at least one of the three runs
    does the task."""
    from khepera.app.bench.control import run_one
    from khepera.app.recognition import RecognitionModel

    model = RecognitionModel.load(model_path)
    outcomes = [
        run_one("task", seed, "gated", model, 3 * teacher_stages("task", seed), noise=3.0)
        for seed in TEST_SEEDS
    ]
    assert sum(o.success for o in outcomes) >= 1, [o.ended for o in outcomes]


def test_the_controller_never_imports_the_simulator():
    code = (
        "import sys, khepera.app.control, khepera.app.control.build; "
        "print(sorted(m for m in sys.modules if m == 'fakes' or m.startswith('fakes.') "
        "or m.startswith('khepera.app.bench')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True
    ).stdout
    assert out.strip() == "[]"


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
    assert (
        main(
            [
                "drive",
                str(model_path),
                "--no-hud",
                "--stages",
                "10",
                "--port",
                "sim://?arena=box&realtime=0",
            ]
        )
        == 0
    )
    assert "loaded / delivered: unknown" in capsys.readouterr().out


# --- khepera train and khepera sim --pty ---------------------------------------------------


def test_khepera_train_adds_the_control_libraries_drive_uses(teacher_model, teacher_model_output):
    from khepera.app.control import CONTROL_METHOD
    from khepera.app.recognition import RecognitionModel

    # The shared model of ``khepera train`` on a quick set (tests/conftest.py).
    assert "control libraries: one per skill" in teacher_model_output
    model = RecognitionModel.load(teacher_model)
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


def test_the_trained_model_has_the_plans_and_the_task_order(model_path):
    from khepera.app.recognition import RecognitionModel

    control = RecognitionModel.load(model_path).training["control"]
    assert set(control["plans"]) == {"load", "unload"}  # the corridor has no hands
    assert control["plans"]["unload"]["forward"] > 0 and control["plans"]["load"]["moving"] > 0
    assert control["successors"]["load"] == "corridor"


def test_the_unload_skill_pushes_the_cylinder_as_far_as_demonstrated_on_fixed_seeds(
    model_path, teacher_stages
):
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
        budget = 3 * teacher_stages("unload", seed)
        outcomes.append(run_one("unload", seed, "per_skill", model, budget))
    assert sum(o.success for o in outcomes) >= 3, [(o.ended, o.push_mm) for o in outcomes]
    assert all(o.push_mm is None or o.push_mm < 200 for o in outcomes)  # never pushed on and on


def test_the_gated_controller_does_the_whole_task_on_fixed_seeds(shared_run, teacher_stages):
    """The floor (docs/control.md; measured with the tests' smaller
    training set on these eight seeds: 5 done, 7 loaded, 5 set down in the
    room; the gate without the task's order and phase durations: 1 done
    and 1 set down on 100-111): loaded, carried back, unloaded and pushed.
    Each run is bench control's ``run_one`` with every rule on, made once
    per test run (seed 100's is the one the rules' tests compare with)."""
    outcomes = []
    for seed in range(100, 108):
        outcomes.append(shared_run("task", seed, "gated", 3 * teacher_stages("task", seed)))
    report = [(o.ended, o.loaded, o.unloaded, o.push_mm) for o in outcomes]
    assert sum(o.loaded for o in outcomes) >= 5, report
    assert sum(o.unloaded for o in outcomes) >= 3, report  # carried back to the room
    assert sum(o.success for o in outcomes) >= 2, report


def test_the_benchmark_starts_the_gated_controller_in_the_scenario_s_phase():
    from types import SimpleNamespace

    from khepera.app.bench.control import start_phase

    model = SimpleNamespace(
        training={"control": {"order": ["corridor", "load", "corridor", "unload"]}}
    )
    assert [
        start_phase(model, s) for s in ("task", "corridor_up", "load", "corridor_down", "unload")
    ] == [0, 0, 1, 2, 3]
    assert start_phase(SimpleNamespace(training={}), "unload") is None


@pytest.mark.parametrize(
    "kind, scenario", [("flat", "load"), ("per_skill", "unload"), ("gated_oracle", "unload")]
)
def test_rules_off_change_nothing_in_a_controller_they_do_not_act_in(
    model_path, kind, scenario, teacher_stages
):
    """The ablation runs a rule only with the controllers it can act in
    (Rule.controllers) and copies the others' cells: switching off every
    rule that does not act in a controller leaves its run the same."""
    from khepera.app.bench.control import run_one
    from khepera.app.control import RULES
    from khepera.app.recognition import RecognitionModel

    model = RecognitionModel.load(model_path)
    idle = {r.name for r in RULES if kind not in r.controllers}
    assert idle  # there is something to switch off
    budget = 2 * teacher_stages(scenario, 101)
    assert run_one(scenario, 101, kind, model, budget) == run_one(
        scenario, 101, kind, model, budget, without=idle
    )
