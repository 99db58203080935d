"""Rules ``spin-cap`` and ``spin-hold`` (khepera/app/control/spins.py): what
the demonstrations show of their spins, and what the rules change in the
action the driver returns, on and switched off by name."""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given
from hypothesis import strategies as st

from khepera.app.control import LibraryDriver, SkillLimits, TaskPlan
from khepera.app.control.spins import first_spin, spin_holds, spin_limits, spin_runs
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL
from test_control_rules import BLIND, FORWARD, RULE_NAMES, STOP, SIM_SENSORS, without

LEFT, RIGHT = (-3, 3), (3, -3)


def _run(actions):
    return SimpleNamespace(
        stages=[Stage(k=k, t=k / 10, action=a, proximity=(0,) * 8) for k, a in enumerate(actions)]
    )


@given(st.lists(st.sampled_from([LEFT, RIGHT, (0, 0), (5, 5), (5, 3)]), max_size=40))
def test_spin_runs_cover_every_spin_stage_once(actions):
    runs = spin_runs(actions)
    assert sum(runs) == sum(1 for a in actions if a in (LEFT, RIGHT))
    assert all(n >= 1 for n in runs)


def test_the_demonstrations_spins_give_a_cap_to_skills_that_drive_and_a_hold_to_turns():
    """The longest run of one spin for a skill that drove forward (it has a
    forward limit); the shortest first spin for a skill that only turned on
    the spot, if every demonstration began so; skills with hands get neither."""
    corner = [_run([(5, 5)] * 3 + [RIGHT] * 2 + [(5, 3)] * 4 + [RIGHT] * 3), _run([(5, 3), RIGHT])]
    around = [
        _run([(0, 0)] * 5 + [LEFT] * 35 + [(0, 0)] * 2 + [RIGHT] * 3),
        _run([(0, 0)] * 3 + [LEFT] * 33 + [(0, 0)]),
    ]
    demos = {"corner": corner, "around": around, "load": corner, "straight": [_run([(5, 5)] * 9)]}
    skills = ["corner", "around", "load", "straight"]
    forward = {"corner": 130, "load": 130, "straight": 90}
    plans = {"load": object()}
    assert spin_limits(demos, skills, plans, forward) == {"corner": 3}
    assert spin_holds(demos, skills, plans, forward) == {"around": 33}
    assert first_spin([(0, 0), (5, 5), LEFT]) == 0
    # One demonstration that began otherwise: no hold.
    demos["around"] = around + [_run([(5, 3)] + [LEFT] * 30)]
    assert spin_holds(demos, skills, plans, forward) == {}
    task = TaskPlan(order=("corner",), spin_limits={"corner": 3}, spin_holds={"around": 33})
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert task.limits.spin == {"corner": 3} and task.limits.hold == {"around": 33}
    assert TaskPlan.from_dict({"order": ["corner"]}).spin_limits == {}


def _drive(driver, name, stages, first=(5, 5)):
    """Drive ``stages`` stages blind after a stage of ``first``, each the
    action the driver returned."""
    driver.reset()
    driver.state.moved = True
    driver.state.spin_skill = name  # it drives from the start
    action, out = first, []
    for k in range(stages):
        driver.push(Stage(k=k, t=k / 10, action=action, proximity=(0,) * 8))
        action = driver.predict(name, f"u:{action[0]},{action[1]}")
        out.append(action)
    return out


def test_a_skill_that_drives_spins_no_longer_than_its_demonstrations_did():
    """A library that, blind, spins on and on: with ``spin-cap`` (the
    demonstrations' longest spin 3 stages) the fourth becomes the forward
    arc the same way round; without the rule, or without a limit, it spins on."""
    library = PSL().fit([[FORWARD, BLIND] + ["u:3,-3", BLIND] * 30])

    def driver(rules=RULE_NAMES, spin=None):
        return LibraryDriver(
            {"corner": library},
            Discretizer(),
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(spin={"corner": 3} if spin is None else spin),
        )

    capped = _drive(driver(), "corner", 12)
    assert RIGHT in capped
    runs = spin_runs(capped)
    assert max(runs) <= 3 and (5, 3) in capped
    assert max(spin_runs(_drive(driver(rules=without("spin-cap")), "corner", 12))) > 3
    assert max(spin_runs(_drive(driver(spin={}), "corner", 12))) > 3


def test_a_turn_on_the_spot_holds_its_first_spin_as_long_as_its_shortest_demonstration():
    """A turn-around library that, blind, turns left a few stages, stops and
    turns back (the demonstrations' closing correction, which looks the same
    as their start): with ``spin-hold`` (shortest first spin 20) the robot
    turns left 20 stages in a row, then the library is free; without the
    rule it turns back early."""
    dither = ["u:-3,3", BLIND] * 4 + [STOP, BLIND] + ["u:3,-3", BLIND] * 3
    library = PSL().fit([[STOP, BLIND] + dither * 6])

    def driver(rules=RULE_NAMES):
        return LibraryDriver(
            {"around": library},
            Discretizer(),
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(hold={"around": 20}),
        )

    held = _drive(driver(), "around", 30, first=LEFT)
    assert held[:19] == [LEFT] * 19  # with the first stage, 20 in a row
    plain = _drive(driver(rules=without("spin-hold")), "around", 30, first=LEFT)
    assert RIGHT in plain[:19]
