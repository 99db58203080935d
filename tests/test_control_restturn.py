"""Rule ``rest-turn`` (khepera/app/control/restturn.py): what the
demonstrations show of their moves from rest, and what the rule changes in
the action the driver returns, on, switched off by name, and for a model
without the table."""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given
from hypothesis import strategies as st

from khepera.app.control import LibraryDriver, SkillLimits, TaskPlan
from khepera.app.control.restturn import AT_REST, _moves_from_rest, rest_spins
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL
from test_control_rules import FORWARD, RULE_NAMES, SIM_SENSORS, STOP, without

LEFT, RIGHT = (-3, 3), (3, -3)
#: Three views of a hand-made world: the goal to the left (sensor 0 sees
#: something), ahead (nothing seen), to the right (sensor 5 sees something).
GOAL_LEFT, AHEAD, GOAL_RIGHT = "y:10000000", "y:00000000", "y:00000100"
_READINGS = {GOAL_LEFT: (300,) + (0,) * 7, AHEAD: (0,) * 8, GOAL_RIGHT: (0,) * 5 + (300, 0, 0)}


def _view(h: int) -> str:
    return GOAL_LEFT if h < 0 else AHEAD if h == 0 else GOAL_RIGHT


def _run(steps):
    """A demonstration: (action, view) per stage."""
    return SimpleNamespace(
        stages=[
            Stage(k=k, t=k / 10, action=a, proximity=_READINGS[y]) for k, (a, y) in enumerate(steps)
        ]
    )


def test_the_views_from_rest_and_the_spins_begun_from_them_are_mined_per_skill_without_hands():
    """A move from rest is one after two stop stages or more; a view whose
    moves from rest were mostly one spin gets it; a view whose were mostly
    forward gets none; a skill with hands, or one that never drove forward
    (a turn on the spot itself), gets no table."""
    find = [
        _run(
            [((0, 0), GOAL_LEFT)] * 3
            + [(LEFT, GOAL_LEFT)] * 3
            + [((0, 0), AHEAD)] * 3
            + [((5, 5), AHEAD)] * 4
        ),
        _run(
            [((0, 0), GOAL_RIGHT)] * 4
            + [(RIGHT, GOAL_RIGHT)] * 2
            + [((0, 0), AHEAD), ((5, 5), AHEAD)]
        ),
        _run(
            [((0, 0), GOAL_LEFT)] * 2
            + [(LEFT, AHEAD)]
            + [((0, 0), GOAL_RIGHT)] * 2
            + [(RIGHT, AHEAD)]
        ),
    ]
    # A single stop stage before a move is no move from rest (the wheels
    # are still coming to rest): the spin after it is not counted.
    find.append(
        _run(
            [((0, 0), GOAL_LEFT)] * 2
            + [((5, 5), GOAL_LEFT), ((0, 0), GOAL_LEFT), (RIGHT, GOAL_LEFT)]
        )
    )
    demos = {"find": find, "load": find, "around": find}
    forward = {"find": 90, "load": 90}  # "around" never drove forward
    skills = ["find", "load", "around"]
    table = rest_spins(demos, skills, {"load": object()}, forward, Discretizer())
    assert table == {"find": {GOAL_LEFT: LEFT, GOAL_RIGHT: RIGHT}}
    # Mostly forward from the view on the left: no spin for it.
    demos["find"] = find + [_run([((0, 0), GOAL_LEFT)] * 2 + [((5, 5), GOAL_LEFT)])] * 3
    assert rest_spins(demos, ["find"], {}, forward, Discretizer()) == {"find": {GOAL_RIGHT: RIGHT}}
    task = TaskPlan(order=("find",), rest_spins=table)
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert task.limits.rest == table
    assert TaskPlan.from_dict({"order": ["find"]}).rest_spins == {}


@given(st.lists(st.sampled_from([(0, 0), LEFT, RIGHT, (5, 5)]), max_size=30))
def test_every_move_from_rest_follows_at_least_two_stops(actions):
    events = [("u:0,0" if a == (0, 0) else "u:x", a, AHEAD) for a in actions]
    found = _moves_from_rest(events)
    starts = [
        i
        for i in range(AT_REST, len(actions))
        if actions[i] != (0, 0) and all(a == (0, 0) for a in actions[i - AT_REST : i])
    ]
    assert len(found) == len(starts)
    assert [pair for _, pair in found] == [actions[i] for i in starts]


#: The learned turn of the trace: spins left while the goal is to the
#: left, and stops only after it has seen the goal ahead.
_LIBRARY = PSL().fit(
    [
        ([STOP, GOAL_LEFT] * 3 + ["u:-3,3", GOAL_LEFT] * 3 + ["u:-3,3", AHEAD] + [STOP, AHEAD] * 12)
        * 5
    ]
)


def _turn(driver, h=-3, stages=20, begun=0):
    """Drive the hand-made world: heading ``h`` (one unit a spin stage; the
    goal at 0), moved by each action a stage late (the wheels' lag).
    Returns the headings stage by stage and the actions."""
    driver.reset()
    if begun:  # the skill has turned before (spins count from its take-over)
        driver.state.spin_skill, driver.state.spins_begun = "find", begun
    before, action, headings, actions = (0, 0), (0, 0), [], []
    for k in range(stages):
        h += 1 if before == LEFT else -1 if before == RIGHT else 0
        driver.push(Stage(k=k, t=k / 10, action=action, proximity=_READINGS[_view(h)]))
        before, action = action, driver.predict("find", f"u:{action[0]},{action[1]}")
        headings.append(h)
        actions.append(action)
    return headings, actions


def _driver(rules=RULE_NAMES, back=None):
    table = {"find": {GOAL_LEFT: LEFT, GOAL_RIGHT: RIGHT}} if back is None else back
    return LibraryDriver(
        {"find": _LIBRARY},
        Discretizer(),
        rules=rules,
        noise=SIM_SENSORS,
        limits=SkillLimits(rest=table),
    )


def test_a_turn_that_stopped_past_its_goal_turns_back_one_stage_and_stands_on_it():
    """The learned turn comes to rest one unit past the goal (it stopped on
    seeing the goal ahead, and the wheels answered a stage late); at rest
    the view reads the goal's far side, from which the demonstrations spun
    the other way: with the rule, one stage back, and the robot stands on
    the goal. Without the rule, or without the table, it stands past it."""
    headings, actions = _turn(_driver())
    assert max(headings) == 1  # the learned turn went one past
    assert actions.count(RIGHT) == 1 and headings[-1] == 0
    assert all(a == (0, 0) for a in actions[actions.index(RIGHT) + 1 :])  # then it stands
    for driver in (_driver(rules=without("rest-turn")), _driver(back={})):
        headings, actions = _turn(driver)
        assert RIGHT not in actions and headings[-1] == 1


def test_the_still_views_turn_goes_on_while_the_view_asks_and_no_longer_than_the_turn_made():
    """Told a table in which the view past the goal asks for more of the
    same turn, the rule turns on one stage at a time, at rest between them,
    while the view asks, and stops after as many stages as the learned turn
    made (4): the bound holds even where the view would ask for ever."""
    headings, actions = _turn(_driver(back={"find": {GOAL_RIGHT: LEFT}}), stages=40)
    assert actions.count(LEFT) == 4 + 4 and headings[-1] == 5
    turned = [k for k, a in enumerate(actions) if a == LEFT][4:]
    assert all(b - a >= 1 + AT_REST for a, b in zip(turned, turned[1:]))  # at rest between
    assert all(a == (0, 0) for a in actions[turned[-1] + 1 :])


def test_a_turn_the_library_ends_by_driving_on_ends_at_rest_and_the_view_turns_it_back():
    """A library that drives on at once after its first turn (every
    demonstrated turn ended in a stop): with the rule the forward key becomes a stop
    until the robot is at rest, then the still view (the goal's far side)
    turns it back one stage, and the library drives on facing the goal.
    Without the rule it drives on one unit past the goal."""
    library = PSL().fit(
        [
            (
                [STOP, GOAL_LEFT] * 3
                + ["u:-3,3", GOAL_LEFT] * 3
                + ["u:-3,3", AHEAD]
                + [FORWARD, AHEAD] * 12
            )
            * 5
        ]
    )

    def driver(rules=RULE_NAMES):
        return LibraryDriver(
            {"find": library},
            Discretizer(),
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(rest={"find": {GOAL_LEFT: LEFT, GOAL_RIGHT: RIGHT}}),
        )

    headings, actions = _turn(driver())
    first = actions.index(RIGHT)
    assert actions[first - AT_REST : first] == [(0, 0)] * AT_REST  # at rest before it
    assert actions.count(RIGHT) == 1 and (5, 5) in actions[first:] and headings[-1] == 0
    headings, actions = _turn(driver(rules=without("rest-turn")))
    assert RIGHT not in actions and headings[-1] == 1 and (0, 0) not in actions[3:]
    # A later turn of the skill (not its first since it took over) that the
    # library ends by driving on is its own: the rule leaves it.
    headings, actions = _turn(driver(), begun=1)
    assert RIGHT not in actions and headings[-1] == 1 and (0, 0) not in actions[3:]


def test_a_skill_whose_demonstrations_turned_and_drove_on_without_a_stop_gets_no_table():
    turned_and_drove = _run(
        [((0, 0), GOAL_LEFT)] * 3 + [(LEFT, GOAL_LEFT)] * 3 + [((5, 5), AHEAD)] * 3
    )
    stopped = _run([((0, 0), GOAL_LEFT)] * 3 + [(LEFT, GOAL_LEFT)] * 3 + [((0, 0), AHEAD)] * 3)
    forward = {"find": 90}
    assert rest_spins({"find": [stopped]}, ["find"], {}, forward, Discretizer()) == {
        "find": {GOAL_LEFT: LEFT}
    }
    assert (
        rest_spins({"find": [stopped, turned_and_drove]}, ["find"], {}, forward, Discretizer())
        == {}
    )


def test_the_ltu_demonstrations_give_no_table_so_the_rule_never_acts_there(control_model):
    """The ltu task's demonstrations (the control tests' model): no skill
    without hands that drives forward moved from rest mostly by a turn on
    the spot from any view, so the model has no table and the rule cannot
    act (bench control's ltu sets 95 and 96 have none either, CHANGELOG)."""
    from khepera.app.recognition import RecognitionModel

    model = RecognitionModel.load(control_model.path)
    stored = model.training["control"]
    assert "rest_spins" in stored and stored["forward_limits"]  # mined, with skills that drive
    assert TaskPlan.from_dict(stored).rest_spins == {}
