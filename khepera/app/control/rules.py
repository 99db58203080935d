"""The rules on top of Algorithm 2, each one small unit with its name for
``--without``, what it assumes and which demonstrations justify it
(docs/control.md has one section per rule, with the measurements).

Two kinds:

* *Action rules* (:data:`ACTION_RULES`): functions ``rule(driver,
  decision)`` that may change the action the library predicted. The
  driver walks them in exactly the listed order after every prediction;
  each sees what the rules before it made of the action.
* *Switches* acting elsewhere: on what a library is told it sees
  (``nearest-observation``), on which library drives (``approach``), on
  what counts as a change (``raw-changes``, ``robot-noise``) and on the gated controller's
  phases (``phases``, ``hand-over``, ``hand-over-at-turn``).

:data:`RULES` lists every rule; :func:`enabled` turns ``--without NAMES``
into the set of rules in force (ConfigError, one sentence, for a name no
rule has).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from khepera.errors import ConfigError

from ._events import (
    ARC_LEFT_KEY,
    ARC_RIGHT_KEY,
    CLOSE_LEVEL,
    FORWARD_KEY,
    MEDIUM_LEVEL,
    FRONT_SENSORS,
    LEFT_SIDE,
    RIGHT_SIDE,
    STOP,
    STOP_SYMBOL,
    SLIP_SENSORS,
    is_forward,
    is_spin,
)
from .decision import Decision, LibraryDriver
from .aim import aim_past
from .spins import spin_cap, spin_hold
from .restturn import rest_turn
from .endcue import end_cue_rule


# --- the action rules, in the order the driver applies them ----------------------


def settle(driver: LibraryDriver, d: Decision) -> None:
    """``settle``: a stopped robot whose view changed less than the driver's
    settle stages (the model's estimate, else :data:`~khepera.app.control.training.SETTLE_STAGES`) ago
    stays stopped: something moves next to it (a hand at work), and a robot
    never drives into it."""
    s = driver.state
    if d.pair != STOP and s.was_stopped and s.stages - s.changed_at < driver.settle_stages:
        d.take_symbol(STOP_SYMBOL)
        d.fallback, d.held = True, True
        s.holds += 1


def deadlock(driver: LibraryDriver, d: Decision) -> None:
    """``deadlock``: a predicted stop while the robot has stood
    ``deadlock_stages`` stages with an unchanged view is a wait nothing will
    end: counted, and the moving action the demonstrations' longest match
    supports is taken, until the view changes or the library moves."""
    s = driver.state
    if d.held or d.pair != STOP:
        s.in_deadlock = False
        return
    stuck = s.still >= driver.deadlock_stages
    if stuck and not s.in_deadlock:
        s.in_deadlock, s.deadlock_from = True, s.observation or ""
        s.deadlocks += 1
    if stuck or s.in_deadlock:
        moving = driver.moving_choice(driver.library_for(d.name))
        if moving is not None:
            d.take_symbol(moving)
            d.fallback = d.way_out = True


def idle_start(driver: LibraryDriver, d: Decision) -> None:
    """``idle-start``: until the robot has moved once a predicted stop is
    replaced by the most supported moving action (the libraries were trained
    without the demonstrations' idle start; with the rule on, their trackers
    also start from the first move, :meth:`LibraryDriver.push`)."""
    if not d.held and d.pair == STOP and not driver.state.moved:
        moving = driver.moving_choice(driver.library_for(d.name))
        if moving is not None:
            d.take_symbol(moving)
            d.fallback = True


def keep_clear(driver: LibraryDriver, d: Decision) -> None:
    """``keep-clear``: a forward key with one side's sensors at the close
    level and the other's not becomes the forward arc away from the close
    side, if that side reads more than the skill's side limit: the largest
    side reading at which its demonstrations still drove the forward key
    with nothing close ahead, plus the noise's margin (a model without side
    limits: at the close level). *Assumes* the libraries have nothing to
    say that close to a wall, so they drove on into it (the steady
    teacher's starts a few degrees off the line). The close level is the
    discretizer's, chosen for recognition; where the demonstrations drove
    straight on at it, they contradict that: casual teacher, training set
    96 (close level 150 counts): a skill's demonstrations drove the forward
    key at side readings of 145 (median) up to 221, and at test seed 2500
    the rule's arc at 150-175 counts was undone by the library's backward
    arc (the casual person's correction of a slip), the two alternating
    for 400 stages."""
    s = driver.state
    if d.pair == FORWARD_KEY and s.readings:
        left, right = (max(s.readings[i] for i in side) for side in (LEFT_SIDE, RIGHT_SIDE))
        level = driver.discretizer.level
        away = (
            ARC_RIGHT_KEY
            if level(left) >= CLOSE_LEVEL > level(right)
            else ARC_LEFT_KEY
            if level(right) >= CLOSE_LEVEL > level(left)
            else None
        )
        limit = driver.limits.side.get(d.name)
        if limit is not None and max(left, right) <= limit:
            return  # the demonstrations drove straight on this close
        if away is not None and away in d.actions:
            d.take_pair(away)
            d.fallback = d.kept_clear = True
            s.steered += 1


def _spins(d: Decision, *, left: bool) -> list[tuple[int, int]]:
    """The decision's turns on the spot to the left (the right wheel ahead)
    or, ``left`` False, to the right."""
    return [p for p in d.actions.pairs if is_spin(p) and (p[1] > 0) == left]


def face_ahead(driver: LibraryDriver, d: Decision) -> None:
    """``face-ahead``: in a skill whose demonstrations push (it has a slip
    limit), the forward key while something is seen ahead (a front sensor
    at the medium level or more) but not yet close (neither at the close
    level) becomes the forward arc towards the front sensor that reads it
    closer, when the two differ by more than the noise. *Assumes* what such
    a skill drives up to is what it will push, and the person drives at its
    middle. *Justified* by training set 80 (docs/control.md): the
    demonstrations of the skill that drives up to the object, at those
    readings with the front pair unequal, arced towards the closer sensor
    10 times and never away (79 forward keys); the learned skill, 6-16 deg
    off the object on its last 100 mm, touched it off its middle, and the
    push that began so (the object 10-16 deg off the robot's axis, wider
    than any push demonstration began) curved into a wall (training set 81,
    test seeds 1901, 1903, 1906, 1912, 1917)."""
    if d.pair != FORWARD_KEY or driver.limits.slip.get(d.name) is None:
        return
    readings = driver.state.readings
    if not readings:
        return
    levels = [driver.discretizer.level(readings[i]) for i in FRONT_SENSORS]
    if max(levels) < MEDIUM_LEVEL or max(levels) >= CLOSE_LEVEL:
        return
    key = push_key(driver)
    if key != d.pair:
        d.take_pair(key)
        d.fallback = True
        driver.state.faced += 1


def keep_ahead(driver: LibraryDriver, d: Decision) -> None:
    """``keep-ahead``: a forward key or arc with something close ahead (a
    push) while one 45 deg sensor reads more than the skill's slip limit (the
    widest slip its demonstrations pushed with, plus the noise's margin),
    the other one no more than it, becomes the turn on the spot towards the
    one. A round object slides off the robot's front; the person corrected
    the slip by sight while it was small, so the demonstrations never show
    it grown, and the library, with nothing to go on there, steered either
    way and lost the object. The turn is on the spot: a round robot turning
    so does not push (its rim moves along itself), where an arc drives the
    object on along the slipped contact, and the arc's turn follows it round
    (docs/control.md). Both 45 deg sensors beyond the limit is no slip to
    one side (something wide ahead: the object against a wall), and the
    rule leaves it. A skill whose demonstrations never push has no limit:
    the rule does not act for it."""
    s = driver.state
    limit = driver.limits.slip.get(d.name)
    if limit is None or not is_forward(d.pair) or not close_ahead(driver):
        return
    left, right = (s.readings[i] for i in SLIP_SENSORS)
    if max(left, right) <= limit or min(left, right) > limit:
        return
    if not driver.moved((left,), (right,)):
        return
    spins = _spins(d, left=left > right)  # towards the slipped side
    if not spins:
        return
    key = min(spins, key=lambda p: abs(p[0]))
    if key != d.pair:
        d.take_pair(key)
        d.fallback = d.kept_ahead = True
        s.kept_ahead += 1


def turn_away(driver: LibraryDriver, d: Decision) -> None:
    """``turn-away``: a skill that never waits for the hands never drives
    forward with a front reading above its forward limit (the closest any
    of its demonstrations drove up to something ahead, plus the noise's
    margin): it turns on the spot away from the side that reads closer (by
    more than the noise; sides alike, the library's move stands: it may be
    the turn the demonstrations made there). Such a skill's demonstrations
    show nothing that close ahead, so its library, told the nearest
    observation it knows, chose a move from somewhere else (training set
    90: past the turn every demonstration had made, a library turned into
    the dead end; docs/control.md, rule ``turn-away``)."""
    s = driver.state
    limit = driver.limits.forward.get(d.name)
    if limit is None or not s.readings or not is_forward(d.pair):
        return
    if max(s.readings[i] for i in FRONT_SENSORS) <= limit:
        return
    left = max(s.readings[i] for i in LEFT_SIDE)
    right = max(s.readings[i] for i in RIGHT_SIDE)
    if not driver.moved((left,), (right,)):
        return
    spins = _spins(d, left=left <= right)  # away from the closer side
    if not spins:
        return
    way = max(spins, key=lambda p: abs(p[0]))
    d.take_pair(way)
    d.fallback = True
    s.turned_away += 1


def no_closer(driver: LibraryDriver, d: Decision) -> None:
    """``no-closer``: before its hands, a skill that waits for them never
    drives forward with a front reading above its plan's approach limit
    (the closest any of its demonstrations drove up before the hands, plus
    the noise's margin): it stops there, for the hands. The approach
    library, which cannot see the distance it has left, drove on into what
    the demonstrations stopped at. After ``turn`` (the first move after
    the hands is their turn, no forward move); a deadlock's way out is left
    alone (held, a robot stopped where no hands will come would stand for
    good)."""
    s, plan = driver.state, driver.plans.get(d.name)
    if (
        d.way_out
        or plan is None
        or plan.approach_limit is None
        or s.hand_owner == d.name
        or not s.readings
        or not (d.pair[0] > 0 and d.pair[1] > 0)
    ):
        return
    if max(s.readings[i] for i in FRONT_SENSORS) > plan.approach_limit:
        d.take_symbol(STOP_SYMBOL)
        d.fallback = True


def _hands_just_done(driver) -> bool:
    """The robot still stands where the hands just worked: this move is the
    first after them (the driver counts the episode at the next stage)."""
    s = driver.state
    return s.stop_run >= driver.hand_stop_stages and s.stop_changed and s.was_stopped


def _turning_after_hands(driver, name: str) -> bool:
    s = driver.state
    return s.hand_owner == name and s.turning_after_hand and s.after_hand_turn > 0


def turn(driver: LibraryDriver, d: Decision) -> None:
    """``turn``: the first move after the hands is a turn on the spot held
    one way round (the plan's way, else the library's) for the plan's spin
    stages, through predicted stops. The robot cannot see its heading; a
    person turning around holds the key."""
    s, plan = driver.state, driver.plans.get(d.name)
    if plan is None or not plan.turn:
        return
    pending = _hands_just_done(driver)
    turning = _turning_after_hands(driver, d.name)
    if (d.pair != STOP or turning) and (
        pending
        or (s.hand_owner == d.name and s.turning_after_hand and s.after_hand_turn < plan.turn)
    ):
        # At the first move after these hands the previous episode's way is
        # no guide: one skill turns one way round after its hands, another perhaps the other.
        way = (s.pending_way if pending else s.turn_way) or plan.turn_way
        if way is None:
            way = d.pair if is_spin(d.pair) else driver.frequent_spin(d.name)
        s.turn_way = way
        if pending:
            s.pending_way = way
        if d.pair != way:
            d.fallback = True
            s.turned += 1
        d.take_pair(way)
        d.turned_now = True


def push_key(driver: LibraryDriver) -> tuple[int, int]:
    """Forward, or the arc towards the front sensor that reads the object
    closer (by more than the readings' noise)."""
    (left, right), actions = FRONT_SENSORS, driver.discretizer.actions
    p, q = driver.state.readings[left], driver.state.readings[right]
    key = FORWARD_KEY
    if driver.moved((p,), (q,)):
        key = ARC_LEFT_KEY if p > q else ARC_RIGHT_KEY
    return key if key in actions else FORWARD_KEY


def close_ahead(driver: LibraryDriver) -> bool:
    """A front sensor reads the close level."""
    readings = driver.state.readings
    return bool(readings) and any(
        driver.discretizer.level(readings[i]) >= CLOSE_LEVEL for i in FRONT_SENSORS
    )


def push(driver: LibraryDriver, d: Decision) -> None:
    """``push``: after the turn, with something close ahead, the push begins
    whatever the library predicts, and once begun is held for the plan's
    pushing stages, steered to keep the object in front. The IR cannot
    see how far the object went; the push's duration is what the
    demonstrations show of its length."""
    s, plan = driver.state, driver.plans.get(d.name)
    if plan is None or s.hand_owner != d.name or not plan.forward:
        return
    begin = not d.turned_now and s.after_hand_forward == 0 and close_ahead(driver)
    hold = s.pushed_last and s.after_hand_forward < plan.forward and not s.turning_after_hand
    if begin or hold:
        key = push_key(driver)
        if key != d.pair:
            d.fallback = True
            s.pushes_held += 1
        d.take_pair(key)


def back_off(driver: LibraryDriver, d: Decision) -> None:
    """``back-off``: driving forward after the hands lasts as long as the
    plan's push; then the action the demonstrations took next (back)."""
    s, plan = driver.state, driver.plans.get(d.name)
    if (
        plan is not None
        and s.hand_owner == d.name
        and is_forward(d.pair)
        and plan.forward
        and s.after_hand_forward >= plan.forward
        and plan.after_forward is not None
    ):
        d.take_pair(plan.after_forward)
        d.fallback = True
        s.capped += 1


# --- the registry ------------------------------------------------------------------

#: Controller kinds of the benchmark (``per_skill`` is :func:`controller_for`'s "skill").
_ALL = ("flat", "per_skill", "gated", "gated_oracle")
_LIBRARIES = ("per_skill", "gated", "gated_oracle")  # the control libraries' controllers
_GATED = ("gated",)


@dataclass(frozen=True)
class Rule:
    """A rule: its name (for ``--without``), one line of what it does, the
    benchmark's controller kinds it can act in (in the others switching it
    off changes nothing), and for an action rule the function the driver
    applies."""

    name: str
    summary: str
    controllers: tuple[str, ...]
    apply: Callable | None = None


#: Every rule, in the order the documentation and the ablation list them;
#: the action rules among them in the order the driver applies them.
RULES = (
    Rule(
        "idle-start",
        "until the robot has moved, no stop; histories start at the first move",
        _ALL,
        idle_start,
    ),
    Rule(
        "nearest-observation",
        "an observation a library never saw is read as the nearest it knows",
        _ALL,
    ),
    Rule(
        "raw-changes",
        "a change of the still robot's view is a raw reading moved by more "
        "than the noise (else the levels)",
        _LIBRARIES,
    ),
    #: ``robot-noise``: a model's noise was estimated from its demonstrations;
    #: a robot noisier now than then (trained at the default noise, run at
    #: three times it) would see its own noise as a hand for ever. The
    #: driver measures the robot's noise from its first still stages
    #: (:class:`khepera.app.calibration.StillCalibration`, the model's noise
    #: scaled by at least 1) and judges by that once it has it
    #: (:class:`khepera.app.control.noise.ReadingNoise`).
    Rule(
        "robot-noise",
        "a calibrated model's noise widened to the robot's own, when that is "
        "larger (measured from its first still stages)",
        _LIBRARIES,
    ),
    #: ``rejudge-stop`` (:mod:`khepera.app.control.rejudge`): the first stop's
    #: changes seen before the robot's own noise was measured are judged
    #: again with it; a robot noisier than its demonstrations took its noise
    #: for hands in its first stop (training set 60, test noise 3, seeds 800, 801).
    Rule(
        "rejudge-stop",
        "a stop's changes seen before the robot's noise was measured are judged again with it",
        _LIBRARIES,
    ),
    Rule("settle", "a stopped robot whose view just changed stays stopped", _ALL, settle),
    Rule(
        "rest-turn",
        "a skill's first spin ends at rest; there the still view turns on as its "
        "demonstrations did from rest",
        _LIBRARIES,
        rest_turn,
    ),
    Rule("deadlock", "a wait nothing ends is left by the best supported move", _ALL, deadlock),
    Rule(
        "keep-clear",
        "a forward key with a wall close on one side arcs away",
        _LIBRARIES,
        keep_clear,
    ),
    #: ``face-ahead``: justified by training sets 80 and 81 (test seeds
    #: 1900-1919, development): the skill driving up to the object touched
    #: it off its middle, and the push that began so curved into a wall.
    Rule(
        "face-ahead",
        "driving up to something seen ahead, a skill that pushes arcs to face its middle",
        _LIBRARIES,
        face_ahead,
    ),
    #: ``keep-ahead``: justified by training set 70, test seed 1700: the
    #: pushed cylinder slid to the right (its 45 deg sensor rising from 45
    #: to 900 counts) while the push library arced left, and lost it.
    Rule(
        "keep-ahead",
        "a push whose object slipped further than demonstrated turns after it on the spot",
        _LIBRARIES,
        keep_ahead,
    ),
    Rule(
        "aim-past",
        "a push with the goal seen to one side and the object off to the other "
        "turns on the spot past the object",
        _LIBRARIES,
        aim_past,
    ),
    #: ``no-closer``: justified by training set 21, test seed 519: in the
    #: right place, creeping up, the approach library drove into the wall
    #: and pushed it for good (front readings 1023; its demonstrations never
    #: drove forward above 335 before the hands).
    #: ``slip-unseen``: justified by training sets 75-77, test seeds
    #: 1800-1819 (development): the push library took ``keep-ahead``'s arc
    #: as its own history and went on arcing, so the push curved away from
    #: its goal after the slipping object (set 75: 14 of 20 pushes done).
    Rule(
        "slip-unseen",
        "the stages keep-ahead steered are not shown to the libraries",
        _LIBRARIES,
    ),
    #: ``clear-unseen``: justified by training set 107, second teacher style
    #: (test seeds 2701, 2702, 2704, development): shown keep-clear's arc
    #: away from a wall on the right, the library answered it at once with
    #: the reverse arc (its demonstrations' correction of a slip follows an
    #: arc), back into the wall and round its end into the room.
    Rule(
        "clear-unseen",
        "the stages keep-clear steered are not shown to the libraries",
        _LIBRARIES,
    ),
    #: ``spin-cap`` and ``spin-hold`` (:mod:`khepera.app.control.spins`):
    #: justified by laps training sets 80-82, test seeds 1900-1919
    #: (development): the corner libraries spun 12-22 stages in a row where
    #: their demonstrations never spun more than 3; set 82's turn-around
    #: library took the demonstrations' closing correction after 4-6 stages
    #: and turned back and forth on the spot.
    Rule(
        "spin-cap",
        "a skill that drives forward spins one way no longer than its demonstrations did",
        _LIBRARIES,
        spin_cap,
    ),
    Rule(
        "spin-hold",
        "a skill that is a turn on the spot holds its first spin as long as its "
        "demonstrations' shortest",
        _LIBRARIES,
        spin_hold,
    ),
    Rule(
        "no-closer",
        "before the hands, no forward move closer than the demonstrations drove",
        _LIBRARIES,
        no_closer,
    ),
    Rule(
        "turn-away",
        "a skill without hands never drives closer ahead than its demonstrations "
        "did: it turns away on the spot",
        _LIBRARIES,
        turn_away,
    ),
    #: ``end-cue`` (:mod:`khepera.app.control.endcue`): justified by lamp
    #: training set 93, test seeds 2106, 2108, 2110, 2114: the push read
    #: the lamp's glare, drove on and pinned the cylinder in the corner.
    Rule(
        "end-cue",
        "a forward drive reading the view part every demonstration ended at, "
        "longer than they drove reading it, stops",
        _LIBRARIES,
        end_cue_rule,
    ),
    Rule("turn", "after the hands, the plan's turn, held one way round", _LIBRARIES, turn),
    Rule(
        "push",
        "the push begins after the turn and is held as long as demonstrated",
        _LIBRARIES,
        push,
    ),
    Rule(
        "back-off", "after the push, the demonstrations' next action (back)", _LIBRARIES, back_off
    ),
    Rule("approach", "before the hands, the skill's approach library drives", _LIBRARIES),
    Rule("hand-over", "a skill that did its part after the hands hands over to the next", _GATED),
    Rule("hand-over-at-turn", "a skill that pushes nothing is over when its turn is done", _GATED),
    Rule("phases", "the gated controller follows the whole-task runs' phases in order", _GATED),
    #: ``own-span``: justified by training set 70, test seed 1702: the find
    #: put down 330 mm from the cylinder was ended by the clock of the
    #: whole-task runs' find (67 moving stages, from their nearer start)
    #: 100 mm short of it, and the push library drove off.
    Rule(
        "own-span",
        "a phase without hands is not ended by the clock before its skill has "
        "driven as long as its longest own demonstration",
        _GATED,
    ),
    #: ``overlap``: a phase without hands hands over within the stretch the
    #: next skill's own demonstrations drove before the whole-task runs mark
    #: it, at the latest in its middle (:func:`khepera.app.control.phases.window`).
    #: One whole-task run fixes the phases' lengths; a robot a few per cent
    #: faster than that run reached the next skill's ground with the phase
    #: not over, and the skill of the way there turned around in it (training set 21,
    #: test seeds 500-519: 9 of 20).
    Rule(
        "overlap",
        "a phase without hands ends where the next skill's demonstrations also drove",
        _GATED,
    ),
    #: ``spot-turn``: justified by laps training sets 2 and 75 (test seeds
    #: 120-139, 1800-1819): own-span held the straight before the turn-around
    #: (168 moving stages in the whole-task runs of set 75) to the straight's
    #: longest own demonstration (259), the gate never led the turn-around,
    #: the robot turned round about 400 mm past the whole-task runs' place,
    #: and the return lap's first corner was taken on the stretch. Ending it
    #: at the window's end instead (1.1 x) still left the robot 100-150 mm
    #: late on set 76 (test seeds 1800-1816: 6 of 17 against 10 of 16).
    Rule(
        "spot-turn",
        "a phase before a skill that never drove forward in its demonstrations (it "
        "turns on the spot; the gate cannot see it coming) ends at its demonstrated "
        "duration: no window, no own-span hold",
        _GATED,
    ),
)
RULE_NAMES = tuple(rule.name for rule in RULES)
_ORDER = (
    "settle",
    "rest-turn",
    "deadlock",
    "idle-start",
    "keep-clear",
    "face-ahead",
    "spin-cap",
    "spin-hold",
    "keep-ahead",
    "aim-past",
    "turn-away",
    "turn",
    "no-closer",
    "push",
    "back-off",
    "end-cue",
)
#: The action rules, in the order the driver applies them.
ACTION_RULES = tuple(next(r for r in RULES if r.name == name) for name in _ORDER)


def rule(name: str) -> Rule:
    """The rule called ``name`` (KeyError if none is)."""
    return next(r for r in RULES if r.name == name)


def parse_without(text: str | None) -> frozenset[str]:
    """The rule names of ``--without A,B`` (ConfigError, one sentence, for
    a name no rule has)."""
    names = frozenset(n.strip() for n in (text or "").split(",") if n.strip())
    unknown = sorted(names - set(RULE_NAMES))
    if unknown:
        raise ConfigError(
            f"--without: no rule is called {', '.join(map(repr, unknown))}; "
            f"the rules are {', '.join(RULE_NAMES)}."
        )
    return names


def enabled(without: Iterable[str] = frozenset()) -> frozenset[str]:
    """The rules in force when those named in ``without`` are off."""
    without = frozenset(without)
    unknown = sorted(without - set(RULE_NAMES))
    if unknown:
        raise ConfigError(
            f"no rule is called {', '.join(map(repr, unknown))}; the rules are "
            f"{', '.join(RULE_NAMES)}."
        )
    return frozenset(RULE_NAMES) - without
