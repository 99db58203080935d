"""Rule ``end-cue`` (khepera/app/control/endcue.py): the view part every
demonstration of a skill ended its drive at, and what the rule changes in
the action the driver returns, on and switched off by name."""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given
from hypothesis import strategies as st

from khepera.ambient import AmbientLevels
from khepera.app.control import LibraryDriver, SkillLimits, TaskPlan
from khepera.app.control.aim import other_part
from khepera.app.control.endcue import end_cue, end_cues
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL
from test_control_rules import RULE_NAMES, SIM_SENSORS, without

DISCRETIZER = Discretizer(ambient=AmbientLevels(code="side"))
#: The light dim (where the demonstrations began) and bright (where they ended).
DIM, BRIGHT = (400,) * 8, (100,) * 8
CLOSE_AHEAD = (40, 40, 1000, 1000, 40, 40, 0, 0)
FORWARD, BACK, STOP = (5, 5), (-5, -5), (0, 0)


def _stage(k, action, ambient=DIM, proximity=CLOSE_AHEAD):
    return Stage(k=k, t=k / 10, action=action, proximity=proximity, ambient=ambient)


def _part(ambient):
    return other_part(DISCRETIZER.stage_events(_stage(0, FORWARD, ambient))[1])


def _run(steps):
    """A demonstration from ``[(action, ambient), ...]``."""
    return SimpleNamespace(stages=[_stage(k, a, amb) for k, (a, amb) in enumerate(steps)])


def _push(dim, bright):
    """Drives forward ``dim`` stages in the dim light and ``bright`` in the
    bright, stops, waits, backs away, stops: a push to a lamp."""
    return _run(
        [(FORWARD, DIM)] * dim
        + [(FORWARD, BRIGHT)] * bright
        + [(STOP, BRIGHT)] * 3
        + [(BACK, BRIGHT)] * 4
        + [(STOP, DIM)]
    )


def test_the_cue_is_what_every_demonstration_ended_at_and_none_began_at():
    """end_cue: the other part's values at each demonstration's last forward
    stage, with the most stages in a row one drove forward reading them
    and their first move after it (the stop and wait are no move);
    none where a demonstration began at an end value, for a view without
    another part, or for demonstrations that never drove forward. Stored
    with the task plan and given to the driver as a limit."""
    dim, bright = _part(DIM), _part(BRIGHT)
    assert dim != bright
    runs = [_push(10, 4), _push(6, 7)]
    assert end_cue(runs, DISCRETIZER) == (frozenset({bright}), 7, BACK)
    # One demonstration began in the bright light: no cue tells the end.
    assert end_cue(runs + [_push(0, 5)], DISCRETIZER) is None
    # One ended its drive in the dim light: no cue (it began there too).
    assert end_cue(runs + [_push(5, 0)], DISCRETIZER) is None
    assert end_cue(runs, Discretizer()) is None  # proximity only
    assert end_cue([_run([(STOP, DIM)] * 5)], DISCRETIZER) is None
    found = end_cues({"x": runs, "y": runs + [_push(0, 5)]}, ["x", "y"], DISCRETIZER)
    assert found == {"x": {"views": [bright], "stretch": 7, "after": list(BACK)}}
    task = TaskPlan(order=("x",), end_cues=found)
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert task.limits.end == {"x": (frozenset({bright}), 7, BACK)}
    assert TaskPlan.from_dict({"order": ["x"]}).end_cues == {}


@given(
    st.lists(
        st.lists(st.tuples(st.sampled_from([FORWARD, BACK, STOP]), st.sampled_from([DIM, BRIGHT]))),
        min_size=1,
        max_size=4,
    )
)
def test_every_demonstration_ends_in_the_cue_and_none_begins_in_it(demonstrations):
    runs = [_run(steps) for steps in demonstrations if steps]
    cue = end_cue(runs, DISCRETIZER)
    if cue is None:
        return
    views, stretch, after = cue
    for run in runs:
        parts = [other_part(DISCRETIZER.stage_events(s)[1]) for s in run.stages]
        ahead = [i for i, s in enumerate(run.stages) if s.action == FORWARD]
        if ahead:
            assert parts[ahead[-1]] in views and parts[0] not in views
    assert stretch >= 1
    assert after in (None, FORWARD, BACK)


def _driver(rules, cue=None):
    bright = _part(BRIGHT)
    driver = LibraryDriver(
        # A library that only ever drives forward, whatever it sees.
        {"x": PSL().fit([["u:5,5", f"y:00220000{_part(a)}"] * 10 for a in (DIM, BRIGHT)])},
        DISCRETIZER,
        rules=rules,
        noise=SIM_SENSORS,
        limits=SkillLimits(end={"x": (frozenset({bright}), 3, BACK)} if cue is None else cue),
        deadlock_stages=DEADLOCK,
    )
    driver.reset()
    driver.state.moved = True
    return driver


#: The driver's deadlock stages: a wait nothing ends.
DEADLOCK = 4


def _step(driver, k, ambient, action=FORWARD):
    driver.push(_stage(k, action, ambient))
    return driver.predict("x", "u:5,5")


def test_a_drive_reading_the_cue_longer_than_demonstrated_stops_until_the_cue_is_gone():
    """end-cue: the library drives forward in the bright light; with the
    rule the drive goes on as long as the demonstrations drove reading it
    (3 stages), then stops, and stays stopped while the cue is read; out of
    it the library's forward move stands. Without the rule, or for a skill
    without a cue, the forward move stays."""
    driver = _driver(RULE_NAMES)
    assert _step(driver, 0, DIM) == FORWARD
    assert [_step(driver, k, BRIGHT) for k in range(1, 3)] == [FORWARD] * 2
    assert _step(driver, 3, BRIGHT) == STOP  # three stages driven in it: as demonstrated
    assert driver.state.cue_ends == 1
    assert _step(driver, 5, BRIGHT, STOP) == STOP  # not resumed in the cue
    assert _step(driver, 6, BRIGHT, STOP) == STOP
    assert _step(driver, 7, DIM, STOP) == FORWARD  # the cue is gone
    off = _driver(without("end-cue"))
    assert [_step(off, k, BRIGHT) for k in range(8)] == [FORWARD] * 8
    none = _driver(RULE_NAMES, cue={})
    assert [_step(none, k, BRIGHT) for k in range(8)] == [FORWARD] * 8


def test_a_flicker_out_of_the_cue_starts_the_stretch_again():
    """The stretch counts forward stages in a row reading the cue: one
    stage out of it (the light's level flickering) starts it over."""
    driver = _driver(RULE_NAMES)
    for k, ambient in enumerate([BRIGHT, BRIGHT, DIM, BRIGHT, BRIGHT]):
        assert _step(driver, k, ambient) == FORWARD
    assert _step(driver, 5, BRIGHT) == STOP


def test_a_drive_asked_for_after_a_wait_nothing_ends_is_the_demonstrations_next_move():
    """The library asks to drive on in the cue for ever: after the robot
    has stood the deadlock stages with one view, its forward move becomes
    what the demonstrations did after their last forward move (back); with
    no such move the robot stays stopped."""
    driver = _driver(RULE_NAMES)
    drive = [DIM, BRIGHT, BRIGHT, BRIGHT]
    assert [_step(driver, k, a) for k, a in enumerate(drive)] == [FORWARD] * 3 + [STOP]
    moves = [_step(driver, k, BRIGHT, STOP) for k in range(4, 4 + DEADLOCK)]
    assert moves[: DEADLOCK - 1] == [STOP] * (DEADLOCK - 1) and moves[-1] == BACK
    bright = _part(BRIGHT)
    stays = _driver(RULE_NAMES, cue={"x": (frozenset({bright}), 3, None)})
    for k, ambient in enumerate([DIM, BRIGHT, BRIGHT, BRIGHT]):
        _step(stays, k, ambient)
    assert [_step(stays, k, BRIGHT, STOP) for k in range(4, 13)] == [STOP] * 9
