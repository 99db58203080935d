"""The gated controller's phases as a transition table: every allowed
transition, a forbidden one refused, and the state each phase is in."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from khepera.app.control.phases import (
    DWELL,
    EVENTS,
    HANDS,
    LAST,
    MAX_DWELL,
    MIN_DWELL,
    NEXT,
    STATES,
    TRANSITIONS,
    WINDOW,
    PhaseError,
    phase_state,
    step,
)

ALLOWED = {
    (DWELL, "min-dwell"): WINDOW,
    (HANDS, "over"): NEXT,
    (DWELL, "over"): NEXT,
    (WINDOW, "over"): NEXT,
    (DWELL, "hands"): NEXT,
    (WINDOW, "hands"): NEXT,
    (WINDOW, "gate"): NEXT,
    (WINDOW, "max-dwell"): NEXT,
}


@pytest.mark.parametrize("state, event", sorted(ALLOWED))
def test_each_allowed_transition_leads_where_the_table_says(state, event):
    assert step(state, event) == ALLOWED[(state, event)]


@pytest.mark.parametrize(
    "state, event",
    [
        (HANDS, "gate"),
        (HANDS, "max-dwell"),
        (DWELL, "gate"),
        (DWELL, "max-dwell"),
        (LAST, "over"),
        (LAST, "gate"),
        (HANDS, "hands"),
    ],
)
def test_a_forbidden_transition_is_refused(state, event):
    """A phase that waits for the hands never ends by the gate or the clock;
    a corridor phase is not cut short by the gate; nothing follows the last."""
    with pytest.raises(PhaseError, match=event):
        step(state, event)


def test_the_table_is_exactly_the_allowed_transitions():
    assert TRANSITIONS == ALLOWED
    assert {s for s, _ in TRANSITIONS} <= set(STATES) and {e for _, e in TRANSITIONS} <= set(EVENTS)


@given(
    st.booleans(), st.booleans(), st.integers(-100, 400), st.one_of(st.none(), st.integers(1, 300))
)
def test_a_phase_s_state_follows_from_what_it_waits_for_and_its_clock(
    has_plan, is_last, moving, demonstrated
):
    state = phase_state(has_plan, is_last, moving, demonstrated)
    if is_last:
        assert state == LAST
    elif has_plan:
        assert state == HANDS  # however long it has lasted
    elif demonstrated is not None and moving < MIN_DWELL * demonstrated:
        assert state == DWELL
    else:
        assert state == WINDOW
    assert MIN_DWELL <= MAX_DWELL


def test_the_gated_controller_refuses_a_phase_change_the_table_forbids():
    """Entering the next phase's skill while the phase under way waits for the
    hands (the load, before them) is a bug the table catches."""
    from khepera.app.control import GatedController
    from khepera.events import Discretizer
    from psl import PSL

    libraries = {name: PSL().fit([["u:5,5", "y:00000000"] * 5]) for name in ("corridor", "load")}
    plan = {"moving": 5}
    controller = GatedController(
        libraries,
        Discretizer(),
        oracle=lambda: "corridor",
        plans={"load": plan},
        order=["corridor", "load", "corridor"],
        durations=[10, None, 10],
        start=1,
    )
    assert controller.phase_state() == HANDS
    with pytest.raises(PhaseError):
        controller._enter("corridor", "gate")
    controller._enter("corridor", "over")
    assert controller.phase == 2 and controller.phase_state() == LAST


def test_the_window_is_the_stretch_both_skills_drove_when_the_next_one_has_a_lead():
    """With a lead (rule ``overlap``) the window opens that many moving
    stages before the demonstrated end and closes half way through it;
    without one it is MIN_DWELL to MAX_DWELL times the duration."""
    from khepera.app.control.phases import window

    assert window(100, 20) == (80, 90)
    assert window(100) == (MIN_DWELL * 100, MAX_DWELL * 100)
    assert phase_state(False, False, 79, 100, lead=20) == DWELL
    assert phase_state(False, False, 80, 100, lead=20) == WINDOW


def test_a_phase_without_hands_lasts_at_least_its_skill_s_longest_own_demonstration():
    """own-span: the whole-task runs' first phase lasted 10 moving stages,
    its skill's own demonstrations drove up to 30 (put down farther from
    its goal): with the rule the clock does not end the phase before 30
    moving stages; without it, or before a skill with hands, at the
    window's end (11)."""
    from khepera.app.control import RULE_NAMES, GatedController
    from khepera.events import Discretizer
    from khepera.stage import Stage
    from psl import PSL
    from psl.recognizers import BayesFilterComparison

    libraries = {name: PSL().fit([["u:5,5", "y:00000000"] * 5]) for name in ("a", "b")}

    def phase_after(moving: int, rules, plans=None) -> int | None:
        controller = GatedController(
            libraries,
            Discretizer(),
            gate=BayesFilterComparison(libraries),
            order=["a", "b"],
            durations=[10, 10],
            spans={"a": 30},
            rules=rules,
            plans=plans,
        )
        controller.next_action(None)
        for k in range(moving):
            controller.next_action(Stage(k=k, t=k / 10, action=(5, 5), proximity=(0,) * 8))
        return controller.phase

    assert phase_after(25, RULE_NAMES) == 0
    assert phase_after(31, RULE_NAMES) == 1
    assert phase_after(25, frozenset(RULE_NAMES) - {"own-span"}) == 1
    assert MAX_DWELL * 10 < 25
    # A next skill that waits for hands has its approach library: the clock
    # hands over to it as before.
    assert phase_after(25, RULE_NAMES, plans={"b": {"moving": 5}}) == 1


def test_a_phase_before_a_skill_that_turns_on_the_spot_ends_at_its_demonstrated_duration():
    """spot-turn: the whole-task runs' first phase lasted 10 moving stages,
    its skill's own demonstrations drove up to 30. Before a next skill that
    drove forward in its demonstrations (it has a forward limit) own-span
    holds the phase to 30; before one that never did (it turns on the spot,
    as laps' turn-around: no forward limit) the phase ends at 10, where the
    window opens; without spot-turn it is held to 30."""
    from khepera.app.control import RULE_NAMES, GatedController
    from khepera.app.control.plans import SkillLimits
    from khepera.events import Discretizer
    from khepera.stage import Stage
    from psl import PSL
    from psl.recognizers import BayesFilterComparison

    libraries = {name: PSL().fit([["u:5,5", "y:00000000"] * 5]) for name in ("a", "b")}

    def phase_after(moving: int, rules, forward: dict) -> int | None:
        controller = GatedController(
            libraries,
            Discretizer(),
            gate=BayesFilterComparison(libraries),
            order=["a", "b"],
            durations=[10, 10],
            spans={"a": 30},
            rules=rules,
            limits=SkillLimits(forward=forward),
        )
        controller.next_action(None)
        for k in range(moving):
            controller.next_action(Stage(k=k, t=k / 10, action=(5, 5), proximity=(0,) * 8))
        return controller.phase

    drives_on, turns_on_the_spot = {"a": 100, "b": 100}, {"a": 100}
    assert phase_after(25, RULE_NAMES, drives_on) == 0
    assert phase_after(31, RULE_NAMES, drives_on) == 1
    assert phase_after(9, RULE_NAMES, turns_on_the_spot) == 0
    assert phase_after(10, RULE_NAMES, turns_on_the_spot) == 1
    assert phase_after(25, frozenset(RULE_NAMES) - {"spot-turn"}, turns_on_the_spot) == 0
