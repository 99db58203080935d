"""Each rule of the controller on its own: small hand-built stage sequences
and libraries, asserting what the rule changes in the action the driver
returns, with the rule on and switched off by name (``rules=``; the names
of ``--without``)."""

from __future__ import annotations

import math

from fakes.sensors import IR_NOISE_COUNTS, IR_NOISE_FRACTION
from khepera.app.calibration import Calibration, NoiseModel
from khepera.app.control import (
    DEADLOCK_STAGES,
    HAND_STOP_STAGES,
    RULE_NAMES,
    SETTLE_STAGES,
    LibraryDriver,
    PSLController,
    ReadingNoise,
    SkillLimits,
    collapse_waits,
)
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import PSL

#: The sensors the synthetic stages of some tests imitate (a driver built
#: directly, not from a model, has no estimate of its own): the simulator's
#: noise at its default scale, as the sd of a difference of two readings,
#: and the stop rules' default stage counts.
SIM_SENSORS = ReadingNoise(
    Calibration(
        NoiseModel(math.sqrt(2) * IR_NOISE_COUNTS, math.sqrt(2) * IR_NOISE_FRACTION),
        HAND_STOP_STAGES,
        SETTLE_STAGES,
        DEADLOCK_STAGES,
    )
)


def without(*names):
    """The rules in force with ``names`` switched off."""
    return frozenset(RULE_NAMES) - set(names)


STOP, FORWARD, BLIND = "u:0,0", "u:5,5", "y:00000000"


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

    def drive(rules):
        controller = PSLController(_library(demo * 2), discretizer, name="corridor", rules=rules)
        action = controller.next_action(None)
        actions = []
        for k in range(3 * DEADLOCK_STAGES):
            action = controller.next_action(_stage(k, action if k else (0, 0)))
            actions.append(action)
        return controller, actions

    controller, actions = drive(RULE_NAMES)
    assert controller.deadlocks >= 1 and controller.fallbacks >= 1
    assert any(a != (0, 0) for a in actions[DEADLOCK_STAGES:])  # it does not wait forever
    # Without the rule the wait is never left: no deadlock, only stops.
    controller, actions = drive(without("deadlock"))
    assert controller.deadlocks == 0 and set(actions[DEADLOCK_STAGES:]) == {(0, 0)}


def test_until_the_robot_has_moved_a_predicted_stop_is_replaced_by_a_move():
    """idle-start: the library stops whenever it sees something ahead; at
    the start, never moved, the robot moves anyway; without the rule it
    stays where it is."""
    library = _library([FORWARD, "y:00220000", STOP, BLIND] * 10)

    def first(rules):
        controller = PSLController(library, Discretizer(), name="x", rules=rules)
        controller.next_action(None)
        stage = Stage(k=0, t=0.0, action=(0, 0), proximity=(0, 0, 1000, 1000, 0, 0, 0, 0))
        return controller.next_action(stage), controller.fallbacks

    assert first(RULE_NAMES) == ((5, 5), 1)
    assert first(without("idle-start")) == ((0, 0), 0)


def test_a_stopped_robot_waits_while_something_moves_next_to_it():
    discretizer = Discretizer()

    def after_a_hand(rules):
        driver = LibraryDriver({"x": _library([FORWARD, BLIND] * 20)}, discretizer, rules=rules)
        driver.reset()
        driver.state.moved = True
        for k, level in enumerate((0, 0, 2, 0)):  # something comes and goes before the still robot
            driver.push(_stage(k, (0, 0), level))
        return driver.predict("x", STOP), driver.state.holds

    assert after_a_hand(RULE_NAMES) == ((0, 0), 1)  # the library says forward; it waits
    assert after_a_hand(without("settle")) == ((5, 5), 0)


def test_an_observation_a_library_never_saw_is_read_as_the_nearest_it_knows():
    discretizer = Discretizer()
    library = _library(
        [
            FORWARD,
            "y:00000000",
            FORWARD,
            "y:00000000",
            "u:3,-3",
            "y:22222222",
            "u:3,-3",
            "y:22222222",
        ]
        * 3
    )

    def driven(proximity, rules=RULE_NAMES):
        driver = LibraryDriver({"x": library}, discretizer, rules=rules)
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(3, -3), proximity=proximity))
        return driver, driver.predict("x", "u:3,-3")

    novel, novel_action = driven((1000,) * 7 + (300,))  # y:22222221, never seen
    known, known_action = driven((1000,) * 8)  # y:22222222
    assert novel.state.substitutions == 1 and known.state.substitutions == 0
    assert novel_action == known_action
    # Without the rule the library is told what it never saw: nothing matches
    # beyond the action, and its prediction is a fallback.
    plain_driver, _ = driven((1000,) * 7 + (300,), without("nearest-observation"))
    assert plain_driver.state.substitutions == 0 and plain_driver.state.fallbacks == 1
    assert novel.state.fallbacks == 0
    plain = library.tracker()
    plain.push("u:3,-3")
    plain.push("y:22222221")
    assert plain.best_match() is None or plain.best_match().length < 2


BACK, SPIN = "u:-5,-5", "u:3,-3"


FRONT = "y:00220000"  # something close ahead (sensors 2 and 3)


def _hand_demo(pushes: int) -> list:
    """Drive up, wait 20 stages while a hand comes and goes (the
    observation changes in the wait), push ``pushes`` stages, back off 5."""
    return (
        [FORWARD, BLIND] * 5
        + [STOP, BLIND] * 8
        + [STOP, "y:22000000"] * 4
        + [STOP, BLIND] * 8
        + [FORWARD, FRONT] * pushes
        + [BACK, BLIND] * 5
    )


def _drive_after_hands(driver, name, stages):
    """Feed the driver a hand episode, then let ``name`` drive (its
    actions applied) for ``stages`` stages; returns the actions."""
    driver.reset()
    k, action = 0, (5, 5)
    for level in [0] * 3:
        driver.push(_stage(k, action, level))
        driver.predict(name, FORWARD)
        k += 1
    action = (0, 0)
    # The robot held still (whatever predicted); the hand has gone for longer
    # than the settle rule waits.
    for level in [0] * 8 + [2] * 4 + [0] * (SETTLE_STAGES + 1):
        driver.push(_stage(k, action, level))
        driver.predict(name, STOP)
        k += 1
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


def test_the_push_lasts_as_demonstrated_and_then_the_robot_backs_off():
    """A library that would push forever (it saw only pushing) pushes as
    long as the demonstrations did and backs off as they did."""
    discretizer = Discretizer()
    library = _library([FORWARD, FRONT] * 40)
    plan = {"moving": 20, "forward": 10, "after_forward": [-5, -5], "demonstrations": 3}
    driver = LibraryDriver({"unload": library}, discretizer, plans={"unload": plan})
    actions = _drive_after_hands(driver, "unload", 30)
    assert driver.hand_episodes == 1 and driver.hand_owner == "unload"
    back = actions.index((-5, -5))
    assert 9 <= actions[:back].count((5, 5)) <= 11  # the pushes: as long as demonstrated
    # Without a plan the same library pushes on.
    plain = LibraryDriver({"unload": library}, discretizer)
    pushes = _drive_after_hands(plain, "unload", 30)
    assert (-5, -5) not in pushes and pushes[-20:] == [(5, 5)] * 20
    # Without back-off the push is held and then the library pushes on: no back.
    no_back = LibraryDriver(
        {"unload": library}, discretizer, plans={"unload": plan}, rules=without("back-off")
    )
    assert (-5, -5) not in _drive_after_hands(no_back, "unload", 30)


def test_a_gated_skill_that_is_over_hands_over_to_the_next_in_the_task():
    from khepera.app.control import GatedController

    discretizer = Discretizer()
    libraries = {"load": _library([FORWARD, BLIND] * 20), "corridor": _library([SPIN, BLIND] * 20)}
    plan = {"moving": 5, "forward": 0, "after_forward": None, "demonstrations": 3}

    class Gate:
        def update_one(self, event):
            pass

        def reset(self):
            pass

        def lambdas(self):
            return {"load": 0.9, "corridor": 0.1}

    def drive(rules):
        controller = GatedController(
            libraries,
            discretizer,
            oracle=lambda: "load",
            plans={"load": plan},
            successors={"load": "corridor"},
            handovers={"load": 5},
            rules=rules,
        )
        controller.oracle = None  # the gate decides (a fake that keeps load ahead)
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
        return controller, action

    controller, action = drive(RULE_NAMES)
    assert controller.driving == "corridor" and "load" in controller.done
    assert action == (3, -3)  # the corridor library drives, although the gate prefers load
    # Without the hand-over the load drives on past the whole-task runs' mark.
    controller, action = drive(without("hand-over"))
    assert controller.driving == "load" and not controller.done and action == (5, 5)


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
    plan = {
        "moving": 50,
        "forward": 0,
        "turn": 10,
        "turn_way": [3, -3],
        "after_forward": None,
        "demonstrations": 3,
    }

    def episodes(readings):
        driver = LibraryDriver(
            {"load": library}, discretizer, plans={"load": plan}, noise=SIM_SENSORS
        )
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
    plans = {
        "load": {
            "moving": 50,
            "forward": 0,
            "turn": 4,
            "turn_way": [-3, 3],
            "after_forward": None,
            "demonstrations": 3,
        },
        "unload": {
            "moving": 50,
            "forward": 0,
            "turn": 4,
            "turn_way": [3, -3],
            "after_forward": None,
            "demonstrations": 3,
        },
    }
    driver = LibraryDriver(libraries, discretizer, plans=plans, noise=SIM_SENSORS)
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
            driver.push(Stage(k=k, t=k / 10, action=(0, 0), proximity=(value,) + (0,) * 7))
            driver.predict(name, STOP)
            k += 1
        return [step(name) for _ in range(4)]

    for _ in range(3):
        step("load")
    assert hands("load") == [(-3, 3)] * 4
    for _ in range(10):
        step("unload")
    assert hands("unload") == [(3, -3)] * 4
    # Without the turn rule the libraries (which only drive ahead) do not turn.
    driver = LibraryDriver(libraries, discretizer, plans=plans, rules=without("turn"))
    driver.reset()
    for _ in range(3):
        step("load")
    assert hands("load") == [(5, 5)] * 4


def test_driving_on_with_a_wall_close_on_one_side_arcs_away_from_it():
    """The skill controllers keep clear of the walls: a forward key with
    the left side close (and the right not) becomes the right arc, and the
    mirror; flat PSL (without the rule) drives on."""
    discretizer = Discretizer()
    library = _library([FORWARD, BLIND] * 20)

    def action(proximity, keep_clear, rules=RULE_NAMES):
        driver = LibraryDriver({"x": library}, discretizer, keep_clear=keep_clear, rules=rules)
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=proximity))
        return driver.predict("x", FORWARD)

    left_wall = (1000, 600, 0, 0, 0, 0, 0, 0)
    right_wall = (0, 0, 0, 0, 600, 1000, 0, 0)
    assert action(left_wall, True) == (5, 3) and action(right_wall, True) == (3, 5)
    assert action((0,) * 8, True) == (5, 5)
    assert action((1000, 0, 0, 0, 0, 1000, 0, 0), True) == (5, 5)  # both sides: the corridor
    assert action(left_wall, False) == (5, 5)
    assert action(left_wall, True, without("keep-clear")) == (5, 5)


def test_keep_clear_leaves_a_forward_key_alone_as_close_as_the_demonstrations_drove_straight_on():
    """A skill whose demonstrations drove the forward key with a wall 250
    counts beside the robot (its side limit, the close level being lower,
    as a model with low thresholds has it): keep-clear leaves the forward
    key alone up to the limit, where the person drove straight on (the
    casual teacher, set 96: its arc there was undone by the library's
    backward arc, for good), and arcs away beyond it; a skill without a
    limit arcs at the close level, as before."""
    discretizer = Discretizer((80, 150))
    library = _library([FORWARD, BLIND] * 20)

    def action(side: int, limits):
        driver = LibraryDriver(
            {"x": library}, discretizer, keep_clear=True, limits=SkillLimits(side=limits)
        )
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=(0, 0, 0, 0, 100, side, 0, 0)))
        return driver.predict("x", FORWARD)

    assert discretizer.level(170) >= 2  # the close level
    assert action(170, {"x": 250}) == (5, 5)
    assert action(300, {"x": 250}) == (3, 5)  # away from the wall on the right
    assert action(170, {}) == (3, 5)
    assert action(170, {"other": 250}) == (3, 5)


def test_the_libraries_are_not_shown_the_stages_keep_clear_steered():
    """clear-unseen: keep-clear's arc away from a wall is no move of the
    skill's. The library below drives on where it sees nothing and has
    learned, as the casual person's corrections teach it, that the forward
    arc left is followed by the arc right; shown keep-clear's left arc away
    from a wall on the right, it answers with the right arc back into the
    wall; with the rule the arc's stage is kept from it and it drives on
    from the history before."""
    discretizer = Discretizer((80, 150))
    right_wall = (0, 0, 0, 0, 100, 400, 0, 0)
    left_seen = (100,) + (0,) * 7
    seen = discretizer.observation(left_seen)
    library = PSL().fit([[FORWARD, BLIND] * 10] * 3 + [["u:3,5", seen, "u:5,3", seen] * 4] * 3)

    def after_the_arc(rules):
        driver = LibraryDriver(
            {"x": library},
            discretizer,
            keep_clear=True,
            rules=rules,
            limits=SkillLimits(side={"x": 250}),
        )
        driver.reset()
        driver.state.moved = True
        for k in range(3):
            driver.push(Stage(k=k, t=0.1 * k, action=(5, 5), proximity=(0,) * 8))
        driver.push(Stage(k=3, t=0.3, action=(5, 5), proximity=right_wall))
        arc = driver.predict("x", FORWARD)
        driver.push(Stage(k=4, t=0.4, action=arc, proximity=left_seen))
        told = "u:3,5" in driver.state.events["x"]
        return arc, told, driver.predict("x", "u:3,5")

    assert after_the_arc(RULE_NAMES) == ((3, 5), False, (5, 5))
    assert after_the_arc(without("clear-unseen")) == ((3, 5), True, (5, 3))


def test_after_the_hands_the_robot_turns_and_pushes_the_cylinder_steered_to_it():
    """The unload plan: turn one way as long as demonstrated; then, with the
    cylinder close ahead, push, steered towards the front sensor that reads
    it closer, held as long as demonstrated (forward stages), then back off,
    even though the library would back off at once."""
    discretizer = Discretizer()
    right, back = "u:3,-3", "u:-5,-5"
    library = _library([right, BLIND] * 5 + [back, "y:00220000"] * 10)
    plan = {
        "moving": 40,
        "forward": 8,
        "turn": 5,
        "turn_way": [3, -3],
        "after_forward": [-5, -5],
        "demonstrations": 3,
    }

    def after_hands(rules=RULE_NAMES):
        driver = LibraryDriver(
            {"unload": library}, discretizer, plans={"unload": plan}, rules=rules, noise=SIM_SENSORS
        )
        k = _drive_then_stop(
            driver,
            "unload",
            [
                (0,) * 5 + (value, 0, 0)
                for value in [0] * 8 + [1000] * 6 + [0] * (SETTLE_STAGES + 2)
            ],
        )
        # The cylinder, after the hands: on the right; the robot turns to it.
        seen = (
            [(0, 0, 0, 300, 900, 0, 0, 0)] * 5
            + [(0, 0, 400, 1000, 200, 0, 0, 0)] * 3
            + [(0, 0, 1000, 1000, 0, 0, 0, 0)] * 20
        )
        actions = [driver.predict("unload", STOP)]
        for proximity in seen:
            driver.push(Stage(k=k, t=k / 10, action=actions[-1], proximity=proximity))
            k += 1
            actions.append(driver.predict("unload", discretizer.actions.symbol(actions[-1])))
        return actions

    actions = after_hands()
    assert actions[:5] == [(3, -3)] * 5  # the 5 spins demonstrated
    assert actions[5] == (-5, -5)  # nothing close ahead yet: the library backs off
    # Close ahead, the right front sensor reading more: the arc towards it,
    # then straight on; 8 forward stages as demonstrated, then back.
    assert actions[6:9] == [(5, 3)] * 3 and actions[9:14] == [(5, 5)] * 5
    assert actions[14:] == [(-5, -5)] * len(actions[14:])
    # Without push the library backs off after the turn, never pushing.
    assert not any(a[0] > 0 and a[1] > 0 for a in after_hands(without("push"))[5:])
    # Without the plan the library backs off straight after its turn.
    plain = LibraryDriver({"unload": library}, discretizer)
    plain.reset()
    plain.state.moved = True
    plain.push(Stage(k=0, t=0.0, action=(3, -3), proximity=(0, 0, 1000, 1000, 0, 0, 0, 0)))
    assert plain.predict("unload", right) != (5, 5)


def test_after_the_hands_the_turn_is_held_as_long_and_one_way_as_demonstrated():
    """A library that flips between the two spins (the teacher turns
    around either way) turns one way round for the demonstrations' median
    number of spin stages after the hands, then drives as it predicts."""
    from khepera.app.control import skill_plan

    left, right = "u:-3,3", "u:3,-3"
    turns = [
        [FORWARD, BLIND] * 5
        + [STOP, BLIND] * 8
        + [STOP, "y:20000000"] * 4
        + [STOP, BLIND] * 8
        + [way, BLIND] * n
        + [FORWARD, BLIND] * 10
        for way, n in ((right, 30), (right, 34), (left, 40))
    ]
    plan = skill_plan(turns)
    assert plan.turn == 34 and plan.turn_way == (3, -3)
    # Blind while turning: which way is a coin.
    from khepera.app.control import train_until_settled

    flipping = train_until_settled([collapse_waits(t) for t in turns])
    driver = LibraryDriver(
        {"load": flipping}, Discretizer(), plans={"load": plan}, collapse_waits=True
    )
    actions = _drive_after_hands(driver, "load", 45)
    assert actions[:34] == [(3, -3)] * 34
    assert actions[34:] != [(3, -3)] * 11  # then the library is free again
    plain = LibraryDriver({"load": flipping}, Discretizer(), collapse_waits=True)
    assert _drive_after_hands(plain, "load", 45)[:34] != [(3, -3)] * 34


def test_the_gate_hands_the_driving_to_the_skill_that_predicts_what_the_robot_sees():
    """Both libraries predict the forward key; only one predicts the wall
    ahead the robot sees: the gate (the Bayes filter) puts that skill ahead
    and it takes over from the one driving."""
    from khepera.app.control import GatedController
    from psl.recognizers import BayesFilterComparison

    discretizer = Discretizer()
    libraries = {"open": _library([FORWARD, BLIND] * 30), "wall": _library([FORWARD, FRONT] * 30)}
    gate = BayesFilterComparison(libraries, switch_probability=0.01, epsilon=1e-3, tempering=1.0)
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


def _phased(lambdas, durations, plans=None, rules=RULE_NAMES):
    """A gated controller over three blind libraries whose gate always
    says ``lambdas``, with the task order corridor, load, corridor, unload."""
    from khepera.app.control import GatedController

    libraries = {name: _library([FORWARD, BLIND] * 20) for name in ("corridor", "load", "unload")}
    controller = GatedController(
        libraries,
        Discretizer(),
        oracle=lambda: "corridor",
        plans=plans or {},
        order=["corridor", "load", "corridor", "unload"],
        durations=durations,
        rules=rules,
    )
    controller.oracle = None

    class Gate:
        def update_one(self, event):
            pass

        def update(self, likelihoods):
            pass

        def reset(self):
            pass

        def lambdas(self):
            return dict(lambdas)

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
    plan = {
        "moving": 50,
        "forward": 0,
        "turn": 4,
        "turn_way": [3, -3],
        "after_forward": None,
        "demonstrations": 3,
    }

    def after_hands(rules=RULE_NAMES):
        controller = _phased(
            {"corridor": 0.9, "load": 0.05, "unload": 0.05},
            [5, None, 30, None],
            plans={"load": plan},
            rules=rules,
        )
        controller.handovers = {"load": 12}
        action = controller.next_action(None)
        k = 0
        while controller.phase == 0:  # the first corridor phase, then load
            action = controller.next_action(_stage(k, (5, 5)))
            k += 1
        assert controller.driving == "load"
        for value in [0] * 8 + [1000] * 6 + [0] * (SETTLE_STAGES + 4):  # the hands at work
            action = controller.next_action(
                Stage(k=k, t=k / 10, action=(0, 0), proximity=(value,) + (0,) * 7)
            )
            k += 1
        seen = [(controller.driving, action, controller.phase_moving)]  # the first move
        for _ in range(12):
            action = controller.next_action(_stage(k, action))
            k += 1
            seen.append((controller.driving, action, controller.phase_moving))
        return controller, seen

    controller, seen = after_hands()
    assert [a for _, a, _ in seen[:4]] == [(3, -3)] * 4  # the load's turn, held
    assert [d for d, _, _ in seen[:4]] == ["load"] * 4
    assert seen[4][0] == "corridor" and controller.phase == 2
    assert seen[4][2] == 4 - 12  # handed over 4 moving stages after the hands, not 12
    # Without hand-over-at-turn the load drives on to the whole-task runs' mark.
    controller, seen = after_hands(without("hand-over-at-turn"))
    assert [d for d, _, _ in seen[:12]] == ["load"] * 12 and seen[12][0] == "corridor"
    assert seen[12][2] == 0


def test_a_skill_of_a_later_part_of_the_task_never_drives_before_the_hands():
    """Before loading, unload may not drive however far ahead the gate
    puts it: the part of the task under way is corridor then load, and
    load (it waits for the hands) ends only with them."""
    plan = {
        "moving": 5,
        "forward": 0,
        "turn": 0,
        "turn_way": None,
        "after_forward": None,
        "demonstrations": 3,
    }
    controller = _phased(
        {"corridor": 0.05, "load": 0.05, "unload": 0.9},
        [10, None, 30, None],
        plans={"load": plan, "unload": plan},
    )
    seen = _drive(controller, 60)
    assert {driving for _, driving in seen} == {"corridor", "load"}
    assert seen[-1] == (1, "load")
    # Without the phases the gate alone chooses: unload drives at once.
    controller = _phased(
        {"corridor": 0.05, "load": 0.05, "unload": 0.9},
        [10, None, 30, None],
        plans={"load": plan, "unload": plan},
        rules=without("phases"),
    )
    seen = _drive(controller, 5)
    assert controller.order == [] and seen[0] == (None, "unload")


def test_before_the_hands_a_skill_is_driven_by_its_approach_library():
    """A skill whose library, from what it did after the hands, turns on the
    spot (the turn-around) drives up with its approach library until the
    hands have acted; after them its own library drives."""
    discretizer = Discretizer()
    whole, approach = _library([SPIN, BLIND] * 20), _library([FORWARD, BLIND] * 20)
    plan = {
        "moving": 50,
        "forward": 0,
        "turn": 0,
        "turn_way": None,
        "after_forward": None,
        "demonstrations": 3,
    }

    def first_moves(approach_libraries, rules=RULE_NAMES):
        driver = LibraryDriver(
            {"load": whole},
            discretizer,
            collapse_waits=True,
            plans={"load": plan},
            approach=approach_libraries,
            rules=rules,
        )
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
    assert first_moves({"load": approach}, without("approach"))[1][-1] == (3, -3)
    after = _drive_after_hands(driver, "load", 5)
    assert driver.hand_owner == "load" and after[-1] == (3, -3)  # its own library, after them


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

    def after(readings, collapse, rules=RULE_NAMES):
        driver = LibraryDriver(
            {"x": library}, discretizer, collapse_waits=collapse, rules=rules, noise=SIM_SENSORS
        )
        driver.reset()
        driver.push(_stage(0, (5, 5)))
        driver.predict("x", FORWARD)
        for k, value in enumerate(readings, start=1):
            driver.push(Stage(k=k, t=k / 10, action=(0, 0), proximity=(value,) * 2 + (0,) * 6))
        return driver.predict("x", STOP)

    assert after(flicker, True) == (5, 5)
    assert after(flicker, False) == (0, 0)
    assert after(flicker, True, without("raw-changes")) == (0, 0)  # as the levels
    # A hand that came and went 3 stages ago still holds it (settle).
    hand = flicker[:14] + [1000] * 3 + [medium - 3] * 3
    assert after(hand, True) == (0, 0)


def test_a_robot_noisier_than_its_demonstrations_is_not_held_by_its_own_noise():
    """Rule ``robot-noise``: a model calibrated at the default noise, on a
    robot three times as noisy, standing still with nothing near. With the
    rule the driver measures the robot's noise from its first still stages
    and the settle rule lets it drive on; switched off, the noise looks
    like a hand at work at stage after stage and settle holds the robot."""
    import random

    library = _library([FORWARD, BLIND] * 20)
    rng = random.Random(7)
    sd = 3 * (IR_NOISE_COUNTS + IR_NOISE_FRACTION * 40)  # one reading's, three times the default
    still = [tuple(max(0, round(40 + rng.gauss(0, sd))) for _ in range(8)) for _ in range(60)]

    def held_at_the_end(rules):
        driver = LibraryDriver(
            {"x": library}, Discretizer(), collapse_waits=True, rules=rules, noise=SIM_SENSORS
        )
        _drive_then_stop(driver, "x", still)
        return driver.state.holds, driver.predict("x", STOP)

    holds_on, action_on = held_at_the_end(RULE_NAMES)
    holds_off, action_off = held_at_the_end(without("robot-noise"))
    assert action_on != (0, 0) and action_off == (0, 0)
    assert holds_off > holds_on


def test_with_a_lead_the_next_phase_takes_over_inside_the_stretch_it_knows():
    """The gate keeps the corridor ahead; the load's own demonstrations
    began 6 moving stages before the whole-task runs' mark (its lead):
    with rule ``overlap`` the load phase begins half way through that
    stretch (10 - 3 moving stages), without it only past the duration."""

    def first_load(rules):
        controller = _phased(
            {"corridor": 0.9, "load": 0.05, "unload": 0.05}, [10, None, 30, None], rules=rules
        )
        controller.leads = [0, 6, 0, 0] if "overlap" in rules else []
        seen = _drive(controller, 30)
        return next(k for k, (_, d) in enumerate(seen) if d == "load")

    assert first_load(RULE_NAMES) <= 10 - 3 + 1
    assert first_load(without("overlap")) >= 10


def test_before_its_hands_a_skill_drives_no_closer_than_its_demonstrations_did():
    """The library drives forward whatever it sees; the plan says the
    demonstrations never drove forward before the hands with a front
    reading above 400: with rule ``no-closer`` the robot stops when its
    front sensors read more, without it drives on; after its own hands
    (its plan's turn first) the rule leaves it alone."""
    from khepera.app.control import SkillPlan

    plan = SkillPlan(moving=10, forward=3, turn=2, approach_limit=400)

    def forward_with(front: int, rules=RULE_NAMES, owner=None):
        driver = LibraryDriver(
            {"x": _library([FORWARD, BLIND] * 20)},
            Discretizer(),
            plans={"x": plan},
            rules=rules,
        )
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=(0, 0, front, front, 0, 0, 0, 0)))
        driver.state.hand_owner = owner
        return driver.predict("x", FORWARD)

    assert forward_with(300) == (5, 5)
    assert forward_with(500) == (0, 0)
    assert forward_with(500, without("no-closer")) == (5, 5)
    assert forward_with(500, owner="x") != (0, 0)  # after its hands: its push is its own


#: A pushed object slipping to the right: both front sensors close, the
#: right 45 deg sensor reading it too; and the same slipped to the left.
SLIPPED_RIGHT = (40, 40, 1000, 1000, 600, 40, 0, 0)
SLIPPED_LEFT = (40, 600, 1000, 1000, 40, 40, 0, 0)


#: Both 45 deg sensors beyond the slip limit: something wide ahead (the
#: object against a wall), no slip to one side.
WIDE_AHEAD = (40, 600, 1000, 1000, 600, 40, 0, 0)


def test_a_push_turns_after_an_object_slipped_further_than_demonstrated():
    """keep-ahead: the library arcs left while the object it pushes has
    slipped to the right further than the skill's demonstrations ever let
    it (its slip limit); with the rule the robot turns right on the spot,
    after it (and left after one slipped to the left); without the rule,
    below the limit, with both 45 deg sensors beyond it, or for a skill
    whose demonstrations never pushed (no limit), the library's arc stays."""
    discretizer = Discretizer()

    def push(rules, limits=None, proximity=SLIPPED_RIGHT):
        seen = discretizer.observation(proximity)
        limits = {"x": 150} if limits is None else limits
        driver = LibraryDriver(
            {"x": _library(["u:3,5", seen] * 10)},
            discretizer,
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(slip=limits),
        )
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(3, 5), proximity=proximity))
        return driver.predict("x", "u:3,5"), driver.state.kept_ahead

    assert push(RULE_NAMES) == ((3, -3), 1)
    assert push(RULE_NAMES, proximity=SLIPPED_LEFT) == ((-3, 3), 1)
    assert push(without("keep-ahead")) == ((3, 5), 0)
    assert push(RULE_NAMES, {"x": 700}) == ((3, 5), 0)
    assert push(RULE_NAMES, proximity=WIDE_AHEAD) == ((3, 5), 0)
    assert push(RULE_NAMES, {}) == ((3, 5), 0)


#: Something seen ahead, not yet close (the default levels: medium 200,
#: close 450), nearer the right front sensor; and the same nearer the left.
SEEN_RIGHT = (40, 40, 220, 420, 40, 40, 0, 0)
SEEN_LEFT = (40, 40, 420, 220, 40, 40, 0, 0)


def test_driving_up_to_something_a_pushing_skill_arcs_to_face_its_middle():
    """face-ahead: the library drives straight on at something seen ahead,
    nearer its right front sensor; for a skill whose demonstrations push (a
    slip limit) the rule arcs right, towards it (left for one nearer the
    left); without the rule, for a skill that never pushed, with the front
    pair alike, with nothing seen ahead or with it already close ahead, the
    library's forward key stays."""
    discretizer = Discretizer()

    def drive(rules, proximity=SEEN_RIGHT, limits=None):
        seen = discretizer.observation(proximity)
        driver = LibraryDriver(
            {"x": _library(["u:5,5", seen] * 10)},
            discretizer,
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(slip={"x": 150} if limits is None else limits),
        )
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=proximity))
        return driver.predict("x", "u:5,5"), driver.state.faced

    assert drive(RULE_NAMES) == ((5, 3), 1)
    assert drive(RULE_NAMES, SEEN_LEFT) == ((3, 5), 1)
    assert drive(without("face-ahead")) == ((5, 5), 0)
    assert drive(RULE_NAMES, limits={}) == ((5, 5), 0)
    assert drive(RULE_NAMES, (40, 40, 300, 300, 40, 40, 0, 0)) == ((5, 5), 0)
    assert drive(RULE_NAMES, (40, 40, 120, 180, 40, 40, 0, 0)) == ((5, 5), 0)
    assert drive(RULE_NAMES, (40, 40, 500, 900, 40, 40, 0, 0)) == ((5, 5), 0)


#: The pushed object in front, slipped to neither side.
CENTRED = (40, 40, 1000, 1000, 40, 40, 0, 0)


def test_the_libraries_are_not_shown_the_stages_keep_ahead_steered():
    """slip-unseen: keep-ahead's turn is no move of the skill's; with the
    rule the stage it turned is kept from the libraries (their history has
    no turn) and the library drives ahead from the history before the slip;
    without it the turn is part of the library's history."""
    discretizer = Discretizer()
    centred = discretizer.observation(CENTRED)
    library = _library(["u:3,-3", centred] * 10 + ["u:5,5", centred] * 10)

    def after_the_turn(rules):
        driver = LibraryDriver(
            {"x": library},
            discretizer,
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(slip={"x": 150}),
        )
        driver.reset()
        driver.state.moved = True
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=CENTRED))
        driver.push(Stage(k=1, t=0.1, action=(5, 5), proximity=SLIPPED_RIGHT))
        turn = driver.predict("x", "u:5,5")
        driver.push(Stage(k=2, t=0.2, action=turn, proximity=CENTRED))
        told = "u:3,-3" in driver.state.events["x"]
        return turn, driver.predict("x", "u:3,-3"), told, driver.state.unseen

    assert after_the_turn(RULE_NAMES) == ((3, -3), (5, 5), False, 1)
    assert after_the_turn(without("slip-unseen"))[2:] == (True, 0)
    # keep-ahead off: nothing steered, nothing kept from the libraries.
    assert after_the_turn(without("keep-ahead"))[3] == 0


def test_the_slip_limit_is_the_widest_slip_the_demonstrations_pushed_with():
    """slip_limit: the largest 45 deg reading at a push (forward, a front
    sensor close), plus the noise's margin; stages with nothing close ahead
    or not driving forward do not count; no push, no limit. Stored with the
    plans."""
    from types import SimpleNamespace

    from khepera.app.control import TaskPlan
    from khepera.app.control.training import slip_limit

    def run(*stages):
        return SimpleNamespace(
            stages=[Stage(k=k, t=k / 10, action=a, proximity=p) for k, (a, p) in enumerate(stages)]
        )

    calibration, discretizer = SIM_SENSORS.calibration, Discretizer()
    pushes = run(((5, 5), (40, 90, 1000, 1000, 40, 40, 0, 0)), ((5, 3), SLIPPED_LEFT))
    other = run(((0, 0), SLIPPED_RIGHT), ((5, 5), (0, 900, 100, 100, 0, 0, 0, 0)))
    assert slip_limit([pushes, other], discretizer, calibration) == int(
        600 + calibration.margin(600)
    )
    assert slip_limit([other], discretizer, calibration) is None
    task = TaskPlan(slip_limits={"push": 200})
    assert TaskPlan.from_dict(task.to_dict()) == task
    assert TaskPlan.from_dict({}).slip_limits == {}
    assert task.limits == SkillLimits(slip={"push": 200})


def test_a_skill_without_hands_turns_away_where_its_demonstrations_never_drove_up():
    """The library drives forward whatever it sees; its demonstrations never
    drove forward with a front reading above 400 (its forward limit). With
    rule ``turn-away`` the robot facing something closer turns on the spot
    away from the side that reads closer (the left here: it turns right),
    without it drives on; below the limit the rule leaves it alone, and a
    skill without a limit (one with hands) too, and so it does when both
    sides read alike (the library's move may be the demonstrated turn)."""

    def forward_with(front: int, left: int = 300, right: int = 0, rules=RULE_NAMES, limits=None):
        driver = LibraryDriver(
            {"x": _library([FORWARD, BLIND] * 20)},
            Discretizer(),
            rules=rules,
            noise=SIM_SENSORS,
            limits=SkillLimits(forward={"x": 400} if limits is None else limits),
        )
        driver.reset()
        driver.state.moved = True
        proximity = (left, left, front, front, right, right, 0, 0)
        driver.push(Stage(k=0, t=0.0, action=(5, 5), proximity=proximity))
        return driver.predict("x", FORWARD)

    assert forward_with(300) == (5, 5)
    assert forward_with(500) == (3, -3)  # away from the wall on the left
    assert forward_with(500, left=0, right=300) == (-3, 3)
    assert forward_with(500, left=110, right=100) == (5, 5)
    assert forward_with(500, rules=without("turn-away")) == (5, 5)
    assert forward_with(500, limits={}) == (5, 5)
