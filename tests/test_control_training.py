"""Training the control libraries and what is mined from the
demonstrations: trimming, collapsing, passes, the plans (and their stored
form), successors, hand-overs, the task's order and phase durations."""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given
from hypothesis import strategies as st

from khepera.app.control import PSLController, collapse_waits, trim_idle
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL
from test_control_rules import BLIND, FORWARD, STOP, _hand_demo


@given(
    st.lists(st.sampled_from([STOP, FORWARD, "u:3,-3"]), min_size=0, max_size=30),
    st.lists(st.sampled_from([BLIND, "y:10000000", "y:22000000"]), min_size=30, max_size=30),
)
def test_trimming_and_collapsing_keep_the_moves_and_drop_only_idle_and_repeated_waits(actions, ys):
    events = [e for u, y in zip(actions, ys) for e in (u, y)]
    trimmed = trim_idle(events)
    stages = list(zip(trimmed[::2], trimmed[1::2]))
    moves = [(u, y) for u, y in zip(actions, ys) if u != STOP]
    if not moves:
        assert trimmed == []
        return
    first = next(i for i, u in enumerate(actions) if u != STOP)
    # The idle start's last stage stays (the view at rest before the first
    # move), the rest of it and the idle end go.
    assert stages[0] == (actions[max(0, first - 1)], ys[max(0, first - 1)])
    assert stages[1 if first else 0][0] != STOP and stages[-1][0] != STOP
    assert [s for s in stages if s[0] != STOP] == moves  # every move, in order
    collapsed = collapse_waits(trimmed)
    pairs = list(zip(collapsed[::2], collapsed[1::2]))
    assert all(not (a == b and a[0] == STOP) for a, b in zip(pairs, pairs[1:]))
    assert [s for s in pairs if s[0] != STOP] == moves
    assert collapse_waits(collapsed) == collapsed


def test_the_plan_after_the_hands_is_the_demonstrations_median():
    from khepera.app.control import skill_plan

    plan = skill_plan([_hand_demo(8), _hand_demo(10), _hand_demo(30)])
    assert plan.forward == 10 and plan.moving == 15 and plan.after_forward == (-5, -5)
    # A wait in which nothing changes, or a short one, is no hand episode.
    assert skill_plan([[FORWARD, BLIND] * 5 + [STOP, BLIND] * 30 + [FORWARD, BLIND] * 5]) is None
    assert (
        skill_plan(
            [
                [FORWARD, BLIND] * 5
                + [STOP, BLIND] * 3
                + [STOP, "y:22000000"] * 3
                + [FORWARD, BLIND] * 5
            ]
        )
        is None
    )


def test_successors_come_from_the_whole_task_runs_marks():
    from khepera.app.control import successors

    marks = [
        {"corridor"},
        {"corridor", "load"},
        {"load"},
        {"corridor", "load"},
        {"corridor"},
        {"corridor", "unload"},
        {"unload"},
    ]
    run = SimpleNamespace(stages=[SimpleNamespace(marks=frozenset(m)) for m in marks])
    assert successors([run], ("load", "corridor", "unload")) == {
        "corridor": "unload",
        "load": "corridor",
    }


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

    assert replay(one, a) + replay(one, b) > 0  # one pass: the turn flips
    assert replay(settled, a) + replay(settled, b) == 0


def test_handovers_come_from_where_the_task_runs_mark_the_next_skill():
    from khepera.app.control import handovers

    discretizer = Discretizer()
    actions = [(5, 5)] * 5 + [(0, 0)] * 20 + [(3, -3)] * 30 + [(5, 5)] * 20
    levels = [0] * 5 + [0] * 8 + [2] * 4 + [0] * 8 + [0] * 50
    marks = [{"load"}] * 60 + [{"load", "corridor"}] * 10 + [{"corridor"}] * 5
    stages = [
        Stage(
            k=k, t=k / 10, action=a, proximity=({0: 0, 2: 1000}[v],) + (0,) * 7, marks=frozenset(m)
        )
        for k, (a, v, m) in enumerate(zip(actions, levels, marks))
    ]
    run = SimpleNamespace(stages=stages)
    assert handovers([run], ("load", "corridor", "unload"), discretizer) == {"load": 35}


def test_the_task_order_and_phase_durations_come_from_the_whole_task_runs():
    from khepera.app.control import phase_durations, task_order

    skills = ("load", "corridor", "unload")
    marks = (
        [{"corridor"}] * 10
        + [{"corridor", "load"}] * 2
        + [{"load"}] * 6
        + [{"load", "corridor"}] * 2
        + [{"corridor"}] * 20
        + [{"corridor", "unload"}] * 2
        + [{"unload"}] * 8
    )
    actions = [(5, 5)] * 14 + [(0, 0)] * 4 + [(5, 5)] * 36
    stages = [
        Stage(k=k, t=k / 10, action=a, proximity=(0,) * 8, marks=frozenset(m))
        for k, (a, m) in enumerate(zip(actions, marks))
    ]
    run = SimpleNamespace(stages=stages)
    assert task_order([run], skills) == ["corridor", "load", "corridor", "unload"]
    # corridor until load's mark appears, load (4 of its 8 stages stopped)
    # until the corridor's mark comes back, corridor until unload's, unload.
    assert phase_durations([run], skills, Discretizer()) == [10, 4, 22, 10]
    assert task_order([], skills) == [] and phase_durations([], skills, Discretizer()) == []


def test_before_hands_keeps_a_demonstration_up_to_its_hand_episode():
    from khepera.app.control import before_hands

    demo = _hand_demo(8)
    approach = before_hands(demo)
    # The drive up and the whole wait for the hands; not the push after them.
    assert approach == demo[: 2 * (5 + 20)]
    assert before_hands([FORWARD, BLIND] * 5 + [STOP, BLIND] * 30) == []  # no hands: nothing


def test_plans_keep_the_stored_form_and_old_model_files_load():
    """The plans are read from and written to the model's JSON as before:
    a plan of an older file (no turn, no stop_reading) loads with defaults,
    and a full one round-trips unchanged."""
    from khepera.app.control import SkillPlan, TaskPlan

    stored = {
        "plans": {
            "load": {
                "moving": 99,
                "forward": 0,
                "turn": 35,
                "turn_way": [3, -3],
                "after_forward": None,
                "demonstrations": 7,
                "stop_reading": 181,
            },
            "unload": {"moving": 80, "forward": 27, "after_forward": [-5, -5], "demonstrations": 9},
        },
        "successors": {"load": "corridor", "corridor": "unload"},
        "order": ["corridor", "load", "corridor", "unload"],
        "durations": [148, 81, None, 181],
        "handovers": {"load": 50},
    }
    task = TaskPlan.from_dict(stored)
    assert task.plans["load"].turn_way == (3, -3) and task.plans["load"].stop_reading == 181
    old = task.plans["unload"]
    assert (old.turn, old.turn_way, old.stop_reading, old.after_forward) == (
        0,
        None,
        None,
        (-5, -5),
    )
    assert task.order == ("corridor", "load", "corridor", "unload") and task.handovers == {
        "load": 50
    }
    assert task.to_dict()["plans"]["load"] == stored["plans"]["load"]
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert SkillPlan.from_dict(task.plans["load"].to_dict()) == task.plans["load"]
    assert TaskPlan.from_dict(None) == TaskPlan()


def test_a_damaged_plan_is_one_model_error():
    import pytest

    from khepera.app.control import SkillPlan
    from khepera.errors import ModelError

    with pytest.raises(ModelError, match="plan"):
        SkillPlan.from_dict({"forward": 3})


def _run(actions, levels, marks):
    """A recording-like run: front sensor 2 at 1000 counts where ``levels``
    says 2 (a hand), else 0."""
    stages = [
        Stage(
            k=k, t=k / 10, action=a, proximity=({0: 0, 2: 1000}[v],) + (0,) * 7, marks=frozenset(m)
        )
        for k, (a, v, m) in enumerate(zip(actions, levels, marks))
    ]
    return SimpleNamespace(stages=stages)


def _with_hands(before: int, marks):
    """``before`` forward stages, a 20-stage stop with a hand in it, 5 more."""
    actions = [(5, 5)] * before + [(0, 0)] * 20 + [(5, 5)] * 5
    levels = [0] * before + [0] * 8 + [2] * 4 + [0] * 8 + [0] * 5
    return _run(actions, levels, marks or [{"load"}] * len(actions))


def test_a_phase_s_lead_is_how_much_earlier_its_skill_s_own_demonstrations_began():
    """The whole-task run reaches load's hands 6 moving stages after load's
    mark; load's own demonstrations drove 15 and 20 before theirs: the load
    phase's skill knew the 15 - 6 = 9 stages before the mark. The corridor
    (no hands) has no anchor: 0."""
    from khepera.app.control.training import phase_leads

    skills = ("load", "corridor", "unload")
    marks = [{"corridor"}] * 10 + [{"load"}] * 31
    task = _with_hands(16, marks)
    demos = {None: [task], "load": [_with_hands(15, None), _with_hands(20, None)]}
    assert phase_leads([task], demos, skills, Discretizer()) == [0, 9]
    # Demonstrations that began no earlier than the task's mark: no lead.
    demos["load"] = [_with_hands(4, None)]
    assert phase_leads([task], demos, skills, Discretizer()) == [0, 0]
    assert phase_leads([], demos, skills, Discretizer()) == []


def test_leads_are_stored_with_the_plans_and_old_files_have_none():
    from khepera.app.control import TaskPlan

    task = TaskPlan(order=("corridor", "load"), durations=(10, None), leads=(0, 9))
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert TaskPlan.from_dict({"order": ["corridor", "load"]}).leads == ()


def test_the_approach_limit_is_the_closest_forward_drive_before_the_hands():
    """Front sensor 2 reads 1000 in the hand's stages only; the approach
    drove forward at 0 then: the limit is the largest forward reading
    before the first hand episode, never the hand's."""
    from khepera.app.control.training import approach_forward_readings

    run = _with_hands(16, None)
    assert approach_forward_readings([run], Discretizer()) == [0]
    assert (
        approach_forward_readings([_run([(5, 5)] * 5, [0] * 5, [{"load"}] * 5)], Discretizer())
        == []
    )


def test_a_move_undone_at_once_is_dropped_and_nothing_else():
    """An arc held 3 stages and backed out of as long is no part of the
    skill; an arc undone by a shorter reverse, a straight drive and its
    reverse (a push and the backing off), and a spin followed by the other
    spin of another length stay."""
    from khepera.app.control.training import drop_undone

    def events(*runs):
        return [e for action, n, y in runs for _ in range(n) for e in (action, y)]

    slip = events(
        ("u:5,5", 2, "y:a"), ("u:5,3", 3, "y:b"), ("u:-5,-3", 3, "y:c"), ("u:5,5", 2, "y:a")
    )
    assert drop_undone(slip) == events(("u:5,5", 2, "y:a"), ("u:5,5", 2, "y:a"))
    for kept in (
        events(("u:5,3", 3, "y:b"), ("u:-5,-3", 2, "y:c")),
        events(("u:5,5", 3, "y:b"), ("u:-5,-5", 3, "y:c")),
        events(("u:3,-3", 4, "y:b"), ("u:-3,3", 2, "y:c")),
    ):
        assert drop_undone(kept) == kept
    assert drop_undone([]) == []


def test_the_first_move_is_learned_from_what_the_robot_sees_at_rest():
    """The person sets off by what the robot sees at rest (something on its
    left: turn left), while later, driving, the same view means drive on.
    The demonstrations keep their idle start's last stage (``trim_idle``)
    and rule ``idle-start`` gives the robot at rest the same history, so
    the library's first move is the turn, not the drive on."""
    from khepera.app.control import train_until_settled

    side, spin_left = "y:10000000", "u:-3,3"
    demo = (
        [STOP, side] * 4
        + [spin_left, side]
        + [spin_left, BLIND] * 2
        + [FORWARD, BLIND] * 2
        + [FORWARD, side] * 5
        + [FORWARD, BLIND] * 2
    )
    assert trim_idle(demo)[:4] == [STOP, side, spin_left, side]
    library = train_until_settled([collapse_waits(trim_idle(demo))] * 3)
    controller = PSLController(library, Discretizer(), name="x")
    controller.next_action(None)
    at_rest = Stage(k=0, t=0.0, action=(0, 0), proximity=(300,) + (0,) * 7)
    assert controller.next_action(at_rest) == (-3, 3)


def test_the_forward_limit_is_the_closest_forward_drive_of_a_skill_without_hands():
    """A skill that never waits for the hands gets the largest front reading
    at which any of its demonstrations drove forward, plus the noise's
    margin; spins and stops do not count, and a skill with a plan (hands)
    gets none (rule no-closer is its own)."""
    from khepera.app.calibration import Calibration, NoiseModel
    from khepera.app.control.training import forward_limits, forward_readings

    def run(actions, fronts):
        stages = [
            Stage(k=k, t=k / 10, action=a, proximity=(0, 0, f, f, 0, 0, 0, 0))
            for k, (a, f) in enumerate(zip(actions, fronts))
        ]
        return SimpleNamespace(stages=stages)

    runs = [run([(5, 5), (3, -3), (0, 0)], [100, 900, 950]), run([(5, 3), (5, 5)], [250, 180])]
    assert forward_readings(runs) == [100, 250]
    assert forward_readings([run([(3, -3)], [500])]) == []
    calibration = Calibration(NoiseModel(2.0, 0.0), 17, 9, 30)
    demos = {"corridor": runs, "load": runs}
    limits = forward_limits(demos, ["corridor", "load"], {"load": object()}, calibration)
    assert limits == {"corridor": int(250 + calibration.margin(250))}
    assert limits["corridor"] > 250


def test_forward_limits_are_stored_with_the_plans_and_old_files_have_none():
    from khepera.app.control import TaskPlan

    task = TaskPlan(order=("corridor", "load"), forward_limits={"corridor": 132})
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert TaskPlan.from_dict({"order": ["corridor", "load"]}).forward_limits == {}


def test_the_side_limit_is_the_closest_a_skills_demonstrations_drove_straight_on_beside_a_wall():
    """Per skill: the largest reading of the side sensors (0, 1, 4, 5) at a
    stage driving the forward key with nothing close ahead, plus the
    noise's margin (rule keep-clear); arcs, spins, stops, pushes (the side
    sensors see the pushed object) and the front and back sensors do not
    count, and a skill that never drives the forward key gets none."""
    from khepera.app.calibration import Calibration, NoiseModel
    from khepera.app.control.training import side_limits

    def run(actions, proximities):
        stages = [
            Stage(k=k, t=k / 10, action=a, proximity=p)
            for k, (a, p) in enumerate(zip(actions, proximities))
        ]
        return SimpleNamespace(stages=stages)

    corridor = [
        run(
            [(5, 5), (5, 5), (5, 3), (5, 5), (3, -3)],
            [
                (0, 120, 50, 50, 0, 0, 900, 900),
                (0, 800, 900, 900, 0, 0, 0, 0),
                (0, 0, 0, 0, 0, 700, 0, 0),
                (0, 0, 0, 0, 180, 90, 0, 0),
                (800, 0, 0, 0, 0, 0, 0, 0),
            ],
        )
    ]
    spins = [run([(3, -3), (0, 0), (5, 5)], [(500,) * 8, (500,) * 8, (500,) * 8])]
    calibration = Calibration(NoiseModel(2.0, 0.0), 17, 9, 30)
    demos = {"corridor": corridor, "turn": spins}
    limits = side_limits(demos, ["corridor", "turn", "none"], Discretizer(), calibration)
    assert limits == {"corridor": int(180 + calibration.margin(180))}
    assert limits["corridor"] > 180


def test_side_limits_are_stored_with_the_plans_and_old_files_have_none():
    from khepera.app.control import TaskPlan

    task = TaskPlan(order=("corridor", "load"), side_limits={"corridor": 240})
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert TaskPlan.from_dict({"order": ["corridor", "load"]}).side_limits == {}
