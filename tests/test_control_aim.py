"""Rule ``aim-past`` (khepera/app/control/aim.py): where a pushing skill's
demonstrations steered by the view's other part, and what the rule changes
in the action the driver returns, on and switched off by name."""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given
from hypothesis import strategies as st

from khepera.ambient import AmbientLevels
from khepera.app.control import LibraryDriver, SkillLimits, TaskPlan
from khepera.app.control.aim import LEFT, RIGHT, goal_sides, goal_sides_of, other_part
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL
from test_control_rules import RULE_NAMES, SIM_SENSORS, without

DISCRETIZER = Discretizer(ambient=AmbientLevels(code="side"))
#: The light brighter on the left (lower readings are brighter), on the right.
LIGHT_LEFT = (300, 300, 380, 380, 460, 460, 470, 470)
LIGHT_RIGHT = (460, 460, 380, 380, 300, 300, 470, 470)
#: Something close ahead: centred, off to the right (the right 45 deg
#: sensor sees it), off to the left, and nothing close.
CENTRED = (40, 40, 1000, 1000, 40, 40, 0, 0)
OFF_RIGHT = (40, 40, 1000, 1000, 120, 40, 0, 0)
OFF_LEFT = (40, 120, 1000, 1000, 40, 40, 0, 0)
#: Off to the left further than the slip limit (150) lets it.
FAR_LEFT = (40, 200, 1000, 1000, 40, 40, 0, 0)
NOTHING = (40, 40, 60, 60, 40, 40, 0, 0)
ARC_LEFT, ARC_RIGHT, SPIN_LEFT, SPIN_RIGHT = (3, 5), (5, 3), (-3, 3), (3, -3)


def _stage(k, action, proximity=CENTRED, ambient=LIGHT_LEFT):
    return Stage(k=k, t=k / 10, action=action, proximity=proximity, ambient=ambient)


def _run(actions, proximity=CENTRED, ambient=LIGHT_LEFT):
    return SimpleNamespace(stages=[_stage(k, a, proximity, ambient) for k, a in enumerate(actions)])


def test_the_goal_side_of_a_view_is_where_its_pushes_arced_clearly_more_often():
    """goal_sides: per value of the view's other part, the side the
    demonstrations arced to after seeing it with something close ahead,
    where one way beat the other by the sign test; an even split, stages
    with nothing close ahead and a view without another part count for no
    side. Stored with the task plan and given to the driver as a limit."""
    left = other_part(DISCRETIZER.stage_events(_stage(0, (5, 5)))[1])
    right = other_part(DISCRETIZER.stage_events(_stage(0, (5, 5), ambient=LIGHT_RIGHT))[1])
    assert left and right and left != right
    runs = [
        _run([(5, 5)] + [ARC_LEFT, (5, 5)] * 8),
        _run([(5, 5)] + [ARC_RIGHT, ARC_LEFT] * 5, ambient=LIGHT_RIGHT),
        _run([(5, 5)] + [ARC_RIGHT] * 12, proximity=NOTHING, ambient=LIGHT_RIGHT),
    ]
    assert goal_sides(runs, DISCRETIZER) == {left: LEFT}
    assert goal_sides([_run([(5, 5)] + [ARC_RIGHT] * 9, ambient=LIGHT_RIGHT)], DISCRETIZER) == {
        right: RIGHT
    }
    assert goal_sides(runs, Discretizer()) == {}  # proximity only: no other part
    assert goal_sides_of({"x": runs, "y": runs[2:]}, ["x", "y"], DISCRETIZER) == {"x": {left: LEFT}}
    task = TaskPlan(order=("x",), goal_sides={"x": {left: LEFT}})
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert task.limits.goal == {"x": {left: LEFT}}
    assert TaskPlan.from_dict({"order": ["x"]}).goal_sides == {}


@given(st.lists(st.sampled_from([ARC_LEFT, ARC_RIGHT, (5, 5), SPIN_LEFT]), max_size=30))
def test_a_view_never_gets_the_side_its_pushes_arced_to_less_often(actions):
    runs = [_run([(5, 5)] + actions)]
    sides = goal_sides(runs, DISCRETIZER)
    lefts, rights = actions.count(ARC_LEFT), actions.count(ARC_RIGHT)
    for side in sides.values():
        assert (side == LEFT and lefts > rights) or (side == RIGHT and rights > lefts)


def _driver(rules, goal=None, slip=None):
    seen = DISCRETIZER.stage_events(_stage(0, (5, 5)))[1]
    sides = {other_part(seen): LEFT} if goal is None else goal
    driver = LibraryDriver(
        {"x": PSL().fit([["u:5,5", seen] * 10])},
        DISCRETIZER,
        rules=rules,
        noise=SIM_SENSORS,
        limits=SkillLimits(slip={"x": 150} if slip is None else slip, goal={"x": sides}),
    )
    driver.reset()
    driver.state.moved = True
    return driver


def _step(driver, k, proximity, action=(5, 5)):
    driver.push(_stage(k, action, proximity))
    return driver.predict("x", "u:5,5")


def test_a_push_with_the_goal_to_one_side_and_the_object_off_to_the_other_turns_past_it():
    """aim-past: the library drives straight on while the view reads the
    goal on the left and the pushed object is off to the right; with the
    rule the robot turns right on the spot, towards the object, and holds
    the turn while the object is centred and while it is off to the goal's
    side no further than the skill's pushes let it slip (its slip limit),
    until it is further (then keep-ahead turns back after it);
    without the rule, with the object on the goal's side, for a view with
    no goal side or a skill that never pushed, the forward key stays."""
    driver = _driver(RULE_NAMES)
    assert _step(driver, 0, OFF_RIGHT) == SPIN_RIGHT
    assert _step(driver, 1, CENTRED, SPIN_RIGHT) == SPIN_RIGHT  # held past the middle
    assert _step(driver, 2, OFF_LEFT, SPIN_RIGHT) == SPIN_RIGHT  # within the slip limit
    # Further than demonstrated: the turn ends (keep-ahead turns back after it).
    assert _step(driver, 3, FAR_LEFT, SPIN_RIGHT) == SPIN_LEFT
    assert driver.state.aimed == 3
    assert _step(_driver(without("aim-past")), 0, OFF_RIGHT) == (5, 5)
    assert _step(_driver(RULE_NAMES), 0, OFF_LEFT) == (5, 5)
    assert _step(_driver(RULE_NAMES), 0, CENTRED) == (5, 5)
    assert _step(_driver(RULE_NAMES, goal={}), 0, OFF_RIGHT) == (5, 5)
    assert _step(_driver(RULE_NAMES, slip={}), 0, OFF_RIGHT) == (5, 5)


def test_aim_past_turns_once_per_push_and_again_after_letting_go():
    """Once the object read on the goal's side, a later slip to the other
    side is keep-ahead's (the 45 deg sensors beside a push see walls too);
    after nothing was close ahead the next push may turn again."""
    driver = _driver(RULE_NAMES)
    _step(driver, 0, OFF_RIGHT)
    _step(driver, 1, FAR_LEFT, SPIN_RIGHT)
    assert _step(driver, 2, OFF_RIGHT) == (5, 5)
    _step(driver, 3, NOTHING)
    assert _step(driver, 4, OFF_RIGHT) == SPIN_RIGHT


def test_the_turn_is_held_through_a_view_with_no_goal_side_and_ends_on_the_object_s_side():
    """A view the demonstrations read no side from (the goal's brightness
    changed, say) does not end the turn; one that reads the goal on the
    object's side does."""
    seen = DISCRETIZER.stage_events(_stage(0, (5, 5)))[1]
    driver = _driver(RULE_NAMES, goal={other_part(seen): LEFT})
    assert _step(driver, 0, OFF_RIGHT) == SPIN_RIGHT
    driver.push(_stage(1, SPIN_RIGHT, CENTRED, ambient=(400,) * 8))
    assert driver.predict("x", "u:5,5") == SPIN_RIGHT
    driver = _driver(RULE_NAMES, goal={other_part(seen): LEFT, RIGHT_VIEW: RIGHT})
    assert _step(driver, 0, OFF_RIGHT) == SPIN_RIGHT
    driver.push(_stage(1, SPIN_RIGHT, CENTRED, ambient=LIGHT_RIGHT))
    assert driver.predict("x", "u:5,5") == (5, 5)


RIGHT_VIEW = other_part(DISCRETIZER.stage_events(_stage(0, (5, 5), ambient=LIGHT_RIGHT))[1])


def test_the_libraries_are_not_shown_the_turn_aim_past_made():
    """The turn is a correction, kept from the libraries as keep-ahead's is
    (rule slip-unseen)."""
    driver = _driver(RULE_NAMES)
    turn = _step(driver, 0, OFF_RIGHT)
    driver.push(_stage(1, turn, OFF_LEFT))
    assert "u:3,-3" not in driver.state.events["x"] and driver.state.unseen == 1
