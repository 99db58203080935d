"""PSL as the controller: flat, per skill, and gated by the recognizer.

PSL's inverse model: after each stage (u_k, y_k) the library's tracker
takes both events and the head of the best matching hypothesis is
u_{k+1} (the paper's Algorithm 2, used as in its reference [21]). Every
action is one of the action set's pairs, so the robot only ever gets
commands a person could have given with the keys.

Three controllers share one driver (:class:`LibraryDriver`, docs/control.md):

* ``flat``: one library for everything (PSLH's H, trained on every
  demonstration): what the paper says fails on the whole task.
* ``skill``: one skill's own library (trained on that skill's
  demonstrations only).
* ``gated``: one library per skill, all fed every event; a Bayes filter
  over those libraries (no window, so no lag of nu events; its evidence
  the observations only, :class:`ObservationGate`) gives the
  responsibility lambda of every skill after every stage, and the skill with
  the largest lambda (of those not over) drives (HMOSAIC's responsibility signals choosing the
  controller, the paper's reference [2] and its stated next step). A switch
  needs the new skill ahead by :data:`SWITCH_MARGIN` (hysteresis, so two
  nearly equal lambdas do not alternate the driver every stage).
  With the whole-task demonstrations' order of skills (:func:`task_order`:
  corridor, load, corridor, unload, one *phase* each) the gated
  controller goes through the task's phases in that order, never back: a
  phase whose skill waits for the hands (load, unload) ends with the
  hand-over after them; a corridor phase may hand over to the next phase's
  skill only between :data:`MIN_DWELL` and :data:`MAX_DWELL` times the
  moving stages it lasted in those demonstrations
  (:func:`phase_durations`), the gate choosing the moment, and at the
  latter it hands over anyway.
  ``gated_oracle`` is the same with the driving skill given from outside
  (in the simulator: the skill of the region the robot is in), the ceiling
  of any gating.

The control libraries (:func:`add_control_libraries`, stored in the model
as the Bayes filter :data:`CONTROL_METHOD`, also the gate) are trained on
each skill's demonstrations without their idle start and end
(:func:`trim_idle`) and with every run of identical stop stages collapsed
to one (:func:`collapse_waits`; the driver collapses them at run time too):
a wait lasts until something changes. A skill that waits for the
person's hands also has an *approach library*, trained on its
demonstrations up to their first hand episode (:func:`before_hands`),
which drives it until the hands have acted: carrying is invisible, and
the skill's own library drove the approach by what came after the hands
(the turn-around).

Rules on top of Algorithm 2 (docs/control.md has the reasons):

* Idle start: until the controller has moved once, the trackers see only
  the current observation and a predicted stop is replaced by the most
  probable moving action.
* Nearest observation: an observation a library never saw is replaced, for
  that library, by the nearest one it knows (fewest level steps).
* Settle: a stopped robot whose observation changed less than
  :data:`SETTLE_STAGES` stages ago stays stopped (a hand at work). With
  the control libraries "changed" is a raw reading moved by more than the
  IR noise (:data:`RAW_CHANGES`), for the deadlock too.
* Clear of the walls (skill and gated controllers): a forward key with one
  side's sensors close and the other's not becomes the arc away.
* Deadlock: a predicted stop while the robot has been stopped for
  :data:`DEADLOCK_STAGES` stages with an unchanged observation (one
  flicker allowed) is a wait nothing will end: counted, and a moving action
  is taken instead (the one the demonstrations' longest matching hypothesis
  supports, given the history as the wait began), until the observation
  changes or the library predicts a move by itself.

After the person's hands (a hand episode: the robot stopped
:data:`HAND_STOP_STAGES` or more while a raw reading moved by more than
the IR noise, then driving on), the skill follows what its demonstrations
did after theirs (:func:`skill_plan`, medians stored in the model's
``training["control"]``):

* Approach (before the hands): a stop predicted while moving, with the
  front readings below the farthest at which a demonstration stopped for
  the hands (the plan's ``stop_reading``), is not made: the robot drives
  on until it is as close as they were.

* Turn: the first move is a turn on the spot, held one way round (the
  demonstrations' majority way, else the library's first spin) for their
  median number of spin stages, through predicted stops; the robot cannot
  see its heading. A skill that pushes next turns on while the front
  sensor on the turn's side reads more (squaring up to the cylinder).
* Push: then, with something close ahead, the push begins and is held
  (forward, or the arc towards the front sensor that reads more) for the
  demonstrations' median number of pushing stages, then their next action
  (back).
* End: after the demonstrations' median number of moving stages the skill
  is over (in the gated controller a skill that pushes nothing, the load,
  already when its turn is done; the next phase's clock then counts from
  the whole-task runs' mark): a skill controller stops; the gated one hands over to the skill
  that follows in the whole-task runs (:func:`successors`), at the point
  where those runs mark it (:func:`handovers`), and the skill that is over
  may not drive again until the next hand episode.

Counters a display or a benchmark reads: ``fallbacks`` (stages whose action
was not the plain Algorithm 2 prediction), ``deadlocks`` (deadlocks
detected), ``stages``; and ``driving`` (the skill whose library drives, or
``"flat"``), ``lambdas()`` (the gate's lambdas).
"""

from __future__ import annotations

import math
import statistics
from typing import Callable, Mapping

from khepera.app.calibration import Calibration, StillCalibration, calibrate, runs_of
from khepera.errors import ModelError
from khepera.events import TELEOP_KEYS, Discretizer, is_action
from khepera.stage import Stage
from psl.recognizers import switching_prior

__all__ = ["PSLController", "LibraryDriver", "GatedController", "controller_for", "KINDS",
           "DEADLOCK_STAGES", "SWITCH_MARGIN", "CONTROL_METHOD", "trim_idle",
           "add_control_libraries", "known_observations", "ObservationGate", "skill_plan",
           "successors", "handovers", "train_until_settled", "HAND_STOP_STAGES", "task_order",
           "phase_durations", "SWITCH_DWELL", "MIN_DWELL", "MAX_DWELL"]

#: The model's recognizer holding the control libraries (a Bayes filter over
#: the skills' idle-trimmed libraries, :func:`add_control_libraries`); it is
#: also the gate of the gated controller.
CONTROL_METHOD = "control"

#: Controller kinds of :func:`controller_for`.
KINDS = ("flat", "skill", "gated", "gated_oracle")
#: Stages (0.1 s each) stopped with one unchanged observation after which a
#: predicted stop is a deadlock: 3 s. The longest wait a demonstration
#: holds on purpose is the person's pause before the hands act (reaction
#: 0.5-1 s, docs/simulator.md) and the teacher's pauses (at most 2.5 s), and
#: while the hands work the observation changes; a robot stopped 3 s with
#: nothing changing waits for nothing.
DEADLOCK_STAGES = 30
#: Level steps (summed over the sensors) by which the observation may differ
#: from the one a stop began with and still be "unchanged": one sensor
#: flickering across a threshold with the noise is no change.
FLICKER_STEPS = 1
#: A stopped robot whose view changed (a raw reading moved by more than the
#: noise, :func:`_readings_moved`) less than this many stages ago stays
#: stopped, whatever is predicted: something is moving next to it, and a
#: robot never drives into a hand at work. The
#: person's hand is in the sensors' plane up to 0.8 s before it lifts the
#: cylinder (docs/simulator.md), still while it grips: 0.8 s and one stage
#: of sampling. (It was 5 stages, shorter than the grip: a load robot that
#: stopped at the edge of the hands' reach drove off under the hand.)
SETTLE_STAGES = 9
#: The gate weighs the skills by the observations only (:class:`ObservationGate`).
OBSERVATION_GATE = True
#: A gated switch needs the new skill's lambda ahead of the driving one's by
#: this much (lambdas sum to 1).
SWITCH_MARGIN = 0.2
#: ... for this many stages in a row (a minimum dwell of the lead).
SWITCH_DWELL = 1
#: A phase of the task (:func:`task_order`) that does not end with the
#: hands hands over to the next no sooner than this fraction of its
#: demonstrated duration (moving stages, :func:`phase_durations`) ...
MIN_DWELL = 1.0
#: ... and no later than this multiple of it.
MAX_DWELL = 1.1
#: The gated controller follows the whole-task demonstrations' order of
#: skills (:func:`task_order`): only the skill of the next phase may take over.
TASK_ORDER = True

STOP = (0, 0)
#: The keys of a push: the key map's forward and forward arcs.
FORWARD_KEY, ARC_LEFT_KEY, ARC_RIGHT_KEY = TELEOP_KEYS["i"], TELEOP_KEYS["u"], TELEOP_KEYS["o"]
STOP_SYMBOL = "u:0,0"

#: Before the hands, a skill that waits for them is driven by its approach
#: library (:func:`before_hands`): trained on its demonstrations up to the
#: hands only, so it cannot reproduce what they did after them.
APPROACH_LIBRARIES = True
#: ... and it does not stop for the hands short of where its demonstrations
#: stopped (the plan's ``stop_reading``, :func:`approach_stop_readings`).
STOP_SHORT = True
#: Settle and deadlock (rules 3, 4) take "the observation changed" from the
#: raw readings (moved by more than the noise), as the hand episodes do,
#: not from the levels (control libraries only; flat PSL as it was).
RAW_CHANGES = True

#: A reading moved only by more than the robot's own noise too, measured
#: from its first still stages at drive time, when that is larger than the
#: demonstrations' (trained at the default noise, run at three times it,
#: the demonstrations' margin made the noise look like a hand for ever).
ROBOT_NOISE = True

#: Commit to a turn (tried, dropped: no gain on the development seeds,
#: docs/control.md): a spin started from standing after the hands is not
#: reversed into the opposite spin until the robot drives on. Off.
COMMIT_TURNS = False


def _is_spin(pair: tuple[int, int]) -> bool:
    """Turning on the spot: the wheels at opposite speeds."""
    return pair[0] == -pair[1] and pair[0] != 0


def _pairs(events: list) -> list:
    """Events (u_0, y_0, u_1, y_1, ...) as their stages' (u, y) pairs."""
    return [(events[i], events[i + 1]) for i in range(0, len(events) - 1, 2)]


def trim_idle(events: list) -> list:
    """A demonstration's events (u_0, y_0, u_1, y_1, ...) without its idle
    start and end: the leading and trailing stages whose action is stop (the
    person getting ready, and the end of the recording), which are no part
    of the skill. A demonstration that never moves is dropped ([])."""
    pairs = _pairs(events)
    first = next((i for i, (u, _) in enumerate(pairs) if u != STOP_SYMBOL), None)
    if first is None:
        return []
    last = max(i for i, (u, _) in enumerate(pairs) if u != STOP_SYMBOL)
    # Keep the observation after the last move: it is what the move led to.
    kept = pairs[first:last + 1]
    return [e for pair in kept for e in pair]


def collapse_waits(events: list) -> list:
    """The events with every run of identical stop stages (stop, y), (stop,
    y), ... collapsed to its first stage: a wait lasts until something
    changes, however long the person happened to wait, so its length is no
    part of the skill (and PSL, which cannot count, need not learn it)."""
    out: list = []
    for i in range(0, len(events) - 1, 2):
        u, y = events[i], events[i + 1]
        if u == STOP_SYMBOL and len(out) >= 2 and out[-2] == STOP_SYMBOL and out[-1] == y:
            continue
        out += [u, y]
    return out


#: Training passes of a control library at most (:func:`train_until_settled`).
MAX_PASSES = 20


def add_control_libraries(model, demonstrations, passes: int | None = None) -> None:
    """Train the control libraries and put them in ``model`` (in place) as
    the recognizer :data:`CONTROL_METHOD`: one PSL library per skill on that
    skill's idle-trimmed demonstrations, inside a Bayes filter with the
    model's chosen parameters (its gate). ``demonstrations``: ``{skill:
    [Recording]}`` as for training; recordings of no skill are ignored."""
    from psl.recognizers import BayesFilterComparison
    demos, plans, trimmed_of = {}, {}, {}
    # The robot's noise and the person's timing, from the demonstrations'
    # raw readings (every recording: the skills' and the whole task's).
    calibration = calibrate(runs_of([r for runs in demonstrations.values() for r in runs or []]),
                            (HAND_STOP_STAGES, SETTLE_STAGES, DEADLOCK_STAGES))
    hand_stop = calibration.hand_stop_stages
    for skill in model.skills:
        runs = demonstrations.get(skill) or []
        trimmed = trimmed_of[skill] = [trim_idle(model.discretizer.events(r.stages))
                                       for r in runs]
        # The plan counts real stages (a hand episode's length), as the
        # driver does at run time: before the waits are collapsed.
        plans[skill] = skill_plan([seq for seq in trimmed if seq], hand_stop)
        stops = approach_stop_readings(runs, model.discretizer, hand_stop)
        if plans[skill] is not None and stops:
            # How close the demonstrations came before they stopped for the
            # hands: the farthest of them, less the readings' noise.
            farthest = min(stops)
            plans[skill]["stop_reading"] = int(farthest - _noise_margin(farthest, calibration))
        sequences = [collapse_waits(seq) for seq in trimmed]
        sequences = [seq for seq in sequences if seq]
        if not sequences:
            raise ModelError(f"no demonstration of {skill!r} moves the robot; nothing to "
                             f"learn a controller from.")
        demos[skill] = sequences
    bayes = model.recognizers.get("bayes")
    parameters = ({"switch_probability": bayes.switch_probability, "tempering": bayes.tempering}
                  if bayes is not None else {})
    libraries = {skill: train_until_settled(sequences, passes) for skill, sequences in demos.items()}
    model.recognizers[CONTROL_METHOD] = BayesFilterComparison(libraries, **parameters)
    # A skill that waits for the hands is two things, told apart by the
    # hands themselves: getting there, and what follows them. Its approach
    # library learns only the first (every demonstration up to its first
    # hand episode), so before the hands the robot is not driven by what the
    # demonstrations did after them (the turn-around; docs/control.md).
    approach = {}
    for skill in model.skills:
        if plans.get(skill) is None:
            continue
        parts = [collapse_waits(before_hands(seq, hand_stop)) for seq in trimmed_of[skill]]
        parts = [seq for seq in parts if seq]
        if parts:
            approach[skill] = train_until_settled(parts, passes).to_dict()
    model.__dict__.pop("_approach_cache", None)  # rebuilt from these by controller_for
    model.training["control"] = {
        "approach": approach,
        "plans": {skill: plan for skill, plan in plans.items() if plan is not None},
        "successors": successors(demonstrations.get(None) or [], model.skills),
        "order": task_order(demonstrations.get(None) or [], model.skills),
        "durations": phase_durations(demonstrations.get(None) or [], model.skills,
                                     model.discretizer),
        "handovers": handovers(demonstrations.get(None) or [], model.skills, model.discretizer,
                               hand_stop),
        "calibration": calibration.to_dict()}


#: A hand episode: the robot stopped at least this many stages (0.1 s) in a
#: row while its observation changed (more than a flicker), then driving
#: on. The person's quickest act is a 0.5 s reaction plus 1.2 s of work
#: (docs/simulator.md): 17 stages; a pause with nothing at work never
#: changes what the robot sees.
HAND_STOP_STAGES = 17


def _is_forward(pair) -> bool:
    return pair[0] > 0 and pair[1] > 0


#: Sensors facing ahead (the Khepera II's 2 and 3, docs/khepera-protocol.md)
#: and the level that is "close" (the discretizer's third level).
FRONT_SENSORS, CLOSE_LEVEL = (2, 3), 2
#: The sensors on either side, at 90 and 45 degrees (Khepera II: 0, 1 left; 4, 5 right).
LEFT_SIDE, RIGHT_SIDE = (0, 1), (4, 5)
#: Keep clear of the walls (:meth:`LibraryDriver.predict`), in the skill and
#: gated controllers (the control libraries); flat PSL is left as it was.
KEEP_CLEAR = True


def _pushing(pair, y: str) -> bool:
    """Driving forward with something close ahead: a push."""
    return _is_forward(pair) and any(int(y[2 + i]) >= CLOSE_LEVEL for i in FRONT_SENSORS)


#: A reading "moved" (something came or went next to the still robot) when
#: it differs from the stop's first by more than the readings' noise can:
#: the noise is estimated from the demonstrations (:mod:`khepera.app.calibration`,
#: stored in the model's ``training["control"]["calibration"]``), the
#: margin is a method choice (:data:`khepera.app.calibration.MOVED_SIGMAS`).


def _noise_margin(reading: float, noise) -> float:
    """How far two noisy readings about ``reading`` (raw counts) may differ
    by noise alone (``noise``: a :class:`~khepera.app.calibration.Calibration`)."""
    return noise.margin(reading)


def _readings_moved(a, b, noise) -> bool:
    """Some raw IR reading differs between ``a`` and ``b`` by more than noise."""
    return noise.moved(a, b)


def _hand_episodes(pairs, stop_stages: int = HAND_STOP_STAGES) -> list[int]:
    """Indices of the first move after each hand episode in a list of
    (u, y) symbol pairs (a stop of ``stop_stages`` or more, see
    :data:`HAND_STOP_STAGES`)."""
    found = []
    run, changed, ref = 0, False, None
    for i, (u, y) in enumerate(pairs):
        if u == STOP_SYMBOL:
            if run and _level_steps(y, ref) > FLICKER_STEPS:
                changed, ref = True, y
            if not run:
                ref = y
            run += 1
        else:
            if run >= stop_stages and changed:
                found.append(i)
            run, changed = 0, False
    return found


def before_hands(events: list, stop_stages: int = HAND_STOP_STAGES) -> list:
    """A demonstration's events (u_0, y_0, ...) up to its first hand
    episode: the approach and the wait for the hands, without the first
    move after them and what follows ([] for a demonstration without
    hands: nothing to tell apart)."""
    pairs = _pairs(events)
    episodes = _hand_episodes(pairs, stop_stages)
    if not episodes:
        return []
    return [e for pair in pairs[:episodes[0]] for e in pair]


def approach_stop_readings(recordings, discretizer,
                           stop_stages: int = HAND_STOP_STAGES) -> list[int]:
    """For each demonstration with a hand episode: the larger raw reading of
    the two front sensors at the first stage of the stop the hands came in
    (how close the robot was to what it stopped at, before any hand)."""
    found = []
    for run in recordings:
        events = discretizer.events(run.stages)
        pairs = _pairs(events)
        first = next((i for i, (u, _) in enumerate(pairs) if u != STOP_SYMBOL), None)
        if first is None:
            continue
        episodes = _hand_episodes(pairs[first:], stop_stages)  # the idle start: no wait for hands
        if not episodes:
            continue
        k = first + episodes[0] - 1
        while k > first and pairs[k - 1][0] == STOP_SYMBOL:
            k -= 1
        found.append(max(run.stages[k].proximity[i] for i in FRONT_SENSORS))
    return found


def skill_plan(sequences, stop_stages: int = HAND_STOP_STAGES) -> dict | None:
    """What a skill's demonstrations do after the person's hands have come
    and gone (the last hand episode of each demonstration, trimmed and
    collapsed as the libraries see them), as medians over the
    demonstrations that have one: ``moving`` (moving stages until the
    demonstration ends: the skill is then done), ``forward`` (stages with
    both wheels forward: how long the push or the drive away lasts) and
    ``after_forward`` (the action the demonstrations took most often when
    the forward driving ended, or None if it ended the demonstration).
    None for a skill without hands (the corridor)."""
    moving, forward, after, turn, way = [], [], {}, [], {}
    for events in sequences:
        pairs = _pairs(events)
        episodes = _hand_episodes(pairs, stop_stages)
        if not episodes:
            continue
        after_hand = [(_pair_of(u), y) for u, y in pairs[episodes[-1]:]]
        acts = [a for a, _ in after_hand if a != STOP]
        moving.append(len(acts))
        forward.append(sum(_pushing(a, y) for a, y in after_hand))
        spins = next((i for i, a in enumerate(acts) if not _is_spin(a)), len(acts))
        turn.append(spins)
        if spins:
            way[acts[0]] = way.get(acts[0], 0) + 1
        last_forward = max((i for i, a in enumerate(acts) if _is_forward(a)), default=None)
        if last_forward is not None and last_forward + 1 < len(acts):
            nxt = acts[last_forward + 1]
            after[nxt] = after.get(nxt, 0) + 1
    if not moving:
        return None
    # The turn's way round only if the demonstrations agree on it (more
    # than half one way); else the library's first spin chooses.
    ways = max(way, key=lambda a: (way[a], a)) if way else None
    return {"moving": int(statistics.median(moving)), "forward": int(statistics.median(forward)),
            "turn": int(statistics.median(turn)),
            "turn_way": list(ways) if ways is not None and way[ways] * 2 > len(turn) else None,
            "after_forward": list(max(after, key=lambda a: (after[a], a))) if after and
            sum(after.values()) * 2 > len(moving) else None,
            "demonstrations": len(moving)}


def _pair_of(symbol: str) -> tuple[int, int]:
    left, right = symbol[2:].split(",")
    return int(left), int(right)


def handovers(task_runs, skills, discretizer, stop_stages: int = HAND_STOP_STAGES) -> dict:
    """Where, in the whole-task demonstrations, the next skill begins after
    a skill's hand episode: ``{skill: moving stages}`` after the hands until
    a mark of another skill appears (the median over the hand episodes of
    every run). After loading, the task run is marked corridor a few
    stages after the turn-around: driving down the corridor is the
    corridor's skill, which its library learned from far more driving."""
    found: dict = {}
    for run in task_runs:
        events = discretizer.events(run.stages)
        pairs = _pairs(events)
        for start in _hand_episodes(pairs, stop_stages):
            owner = [m for m in run.stages[start].marks if m in skills]
            if len(owner) != 1:
                continue
            moving = 0
            for stage, (u, _) in zip(run.stages[start:], pairs[start:]):
                if any(m in skills and m != owner[0] for m in stage.marks):
                    found.setdefault(owner[0], []).append(moving)
                    break
                moving += u != STOP_SYMBOL
    return {skill: int(statistics.median(counts)) for skill, counts in found.items()}


def _skill_order(run, skills) -> list:
    """The skills one whole-task run shows, in order, from its stages'
    marks (a stage marked twice, at a switch, continues the current one)."""
    order: list = []
    for stage in run.stages:
        for mark in sorted(stage.marks):
            if mark in skills and mark not in (order[-1:] or []) and \
                    not (len(stage.marks) > 1 and order and order[-1] in stage.marks):
                order.append(mark)
    return order


def successors(task_runs, skills) -> dict:
    """Which skill follows which in the whole-task demonstrations (their
    stages' marks): ``{skill: next skill}``, the most frequent successor.
    A skill that ends (its plan's ``moving`` is done) hands over to it."""
    counts: dict = {}
    for run in task_runs:
        order = _skill_order(run, skills)
        for a, b in zip(order, order[1:]):
            counts.setdefault(a, {}).setdefault(b, 0)
            counts[a][b] += 1
    return {a: max(nxt, key=lambda b: (nxt[b], b)) for a, nxt in counts.items()}


def task_order(task_runs, skills) -> list:
    """The order in which the whole-task demonstrations show the skills
    (their stages' marks, as :func:`successors` reads them): e.g.
    ``["corridor", "load", "corridor", "unload"]``, the longest run's
    order where runs disagree (ties: the first). [] without task runs."""
    best: list = []
    for run in task_runs:
        order = _skill_order(run, skills)
        if len(order) > len(best):
            best = order
    return best


def phase_durations(task_runs, skills, discretizer) -> list:
    """How long each phase of :func:`task_order` lasted in the whole-task
    demonstrations: moving stages from the first stage marked with the
    phase's skill (the first after the previous phase's) to the first
    marked with the next phase's skill (the last phase: to the run's end);
    medians over the runs in which every phase was found (None for a phase
    never found). [] without runs."""
    order = task_order(task_runs, skills)
    found: list[list[int]] = [[] for _ in order]
    for run in task_runs:
        starts: list[int] = []
        before: frozenset = frozenset()
        for k, stage in enumerate(run.stages):
            i = len(starts)
            # A phase begins where its skill's mark appears (is marked
            # and was not at the stage before), after the previous one.
            if i < len(order) and order[i] in stage.marks and (i == 0 or order[i] not in before):
                starts.append(k)
            before = stage.marks
        if len(starts) != len(order):
            continue
        events = discretizer.events(run.stages)
        moving = [events[2 * k] != STOP_SYMBOL for k in range(len(run.stages))]
        ends = starts[1:] + [len(run.stages)]
        for i, (a, b) in enumerate(zip(starts, ends)):
            found[i].append(sum(moving[a:b]))
    return [int(statistics.median(v)) if v else None for v in found]


def train_until_settled(sequences, passes: int | None = None):
    """A PSL library learned from ``sequences`` in repeated passes, until a
    pass adds no hypothesis (at most :data:`MAX_PASSES`; ``passes`` fixes
    the number instead). PSL grows a hypothesis by one event only where it
    mispredicted, so one pass over seven demonstrations leaves contexts one
    or two events long; the passes grow them where the demonstrations need
    them (a turn's direction in the action history) and nowhere else."""
    from psl import PSL
    library = PSL()
    limit = MAX_PASSES if passes is None else int(passes)
    for _ in range(max(1, limit)):
        before = len(library)
        library.fit(sequences)
        if passes is None and len(library) == before:
            break
    return library


def known_observations(library) -> frozenset:
    """Every observation symbol a library has seen (as a head, or as the body
    of a one-event hypothesis)."""
    seen = set()
    for hypothesis in library:
        if hypothesis.length == 1:
            seen.add(hypothesis.body[0])
        seen.add(hypothesis.head)
    return frozenset(e for e in seen if isinstance(e, str) and e.startswith("y:"))


#: The name prefix of a skill's approach library inside the driver.
_APPROACH = "approach:"

#: Events of history kept per library for the deadlock's look back.
_KEPT_EVENTS = 400


def _level_steps(a: str, b: str) -> int:
    """Level steps between two observation symbols, summed over the sensors."""
    if len(a) != len(b):
        return 1 << 20
    return sum(abs(int(p) - int(q)) for p, q in zip(a[2:], b[2:]))


def _nearest(observation: str, known: frozenset, cache: dict) -> str:
    """The known observation nearest to ``observation``: the fewest level
    steps summed over the eight sensors (ties: the smallest symbol)."""
    found = cache.get(observation)
    if found is None:
        levels = observation[2:]
        found = min(known, key=lambda k: (sum(abs(int(a) - int(b)) for a, b in zip(levels, k[2:])), k))
        cache[observation] = found
    return found


class LibraryDriver:
    """Algorithm 2 over one or more frozen libraries, with the idle-start and
    deadlock rules. Every library's tracker takes every event, so a library
    that starts driving already knows the recent history."""

    def __init__(self, libraries: Mapping[str, object], discretizer: Discretizer,
                 deadlock_stages: int = DEADLOCK_STAGES, collapse_waits: bool = False,
                 plans: Mapping[str, dict] | None = None, keep_clear: bool = False,
                 approach: Mapping[str, object] | None = None,
                 calibration: Calibration | None = None):
        if not libraries:
            raise ModelError("a controller needs at least one library.")
        #: The readings' noise and the stop rules' stage counts, estimated
        #: from the demonstrations (:mod:`khepera.app.calibration`); None (a
        #: model trained before them): the noise is estimated from the
        #: robot's first still stages (:class:`StillCalibration`), changes
        #: judged by the levels until then, and the stage counts are the
        #: defaults.
        self.calibration = calibration
        self.hand_stop_stages = (calibration.hand_stop_stages if calibration is not None
                                 else HAND_STOP_STAGES)
        self.settle_stages = (calibration.settle_stages if calibration is not None
                              else SETTLE_STAGES)
        self.names = tuple(libraries)
        #: skill -> its approach library (:func:`before_hands`): drives the
        #: skill until the hands it waits for have acted. Its tracker takes
        #: every event too, but it is no evidence for the gate.
        self.approach = {skill: _APPROACH + skill for skill in (approach or {})
                         if skill in libraries}
        libraries = dict(libraries)
        libraries.update({_APPROACH + skill: lib for skill, lib in (approach or {}).items()
                          if skill in self.approach})
        self.libraries = dict(libraries)
        self.trackers = {name: lib.tracker() for name, lib in libraries.items()}
        self._frequent: dict = {}
        # An observation a library never saw matches nothing in it: that
        # library is then told the nearest one it knows (a robot a little
        # closer to a wall than in any demonstration still sees "a wall").
        self.known = {name: known_observations(lib) for name, lib in libraries.items()}
        self._nearest_cache: dict = {name: {} for name in libraries}
        self.substitutions = 0
        self.discretizer = discretizer
        self.deadlock_stages = int(deadlock_stages)
        #: Libraries trained on demonstrations whose waits were collapsed
        #: (:func:`collapse_waits`) see a wait as one stage here too.
        self.collapse_waits = bool(collapse_waits)
        self.policy = "longest"
        #: Commit to a turn (:data:`COMMIT_TURNS`): a spin in progress is not
        #: reversed into the opposite spin.
        self.commit_turns = COMMIT_TURNS
        #: skill -> its plan after the hands (:func:`skill_plan`), or {}.
        self.plans = dict(plans or {})
        #: Steer away from a close wall on one side (:data:`KEEP_CLEAR`).
        self.keep_clear = bool(keep_clear)
        #: Settle and deadlock see a change by the raw readings
        #: (:data:`RAW_CHANGES`), with the control libraries.
        self.raw_changes = RAW_CHANGES and self.collapse_waits
        self.reset()

    def reset(self) -> None:
        for tracker in self.trackers.values():
            tracker.reset()
        self.fallbacks = 0
        #: True after a prediction for which the library had no action at
        #: all (nothing learned matches): the last action was held.
        self.nothing_to_predict = False
        self.deadlocks = 0
        self.stages = 0
        self.moved = False
        self.in_deadlock = False
        self._still = 0
        self._still_from = ""
        self._last_stage = None
        self.repeated_wait = False
        self._events: dict = {name: [] for name in self.libraries}
        self._wait_began: dict = {name: 0 for name in self.libraries}
        self._deadlock_from = ""
        self._was_stopped = False
        self._changed_at = -(1 << 30)
        self._scene_from: tuple = ()
        self._still_readings: tuple = ()
        self.holds = 0
        self._observation: str | None = None
        self.last_symbol: str | None = None
        self.last_pair = STOP
        self.commitments = 0
        self._turn: tuple[int, int] | None = None
        self.likelihoods: dict[str, float] = {}
        # Hand episodes (:data:`HAND_STOP_STAGES`) and what came after.
        self.hand_episodes = 0
        self.hand_owner: str | None = None
        self.after_hand_moving = 0
        self.after_hand_forward = 0
        self.capped = 0
        self.after_hand_turn = 0
        self.turning_after_hand = False
        self._turn_way = None
        self._pending_way = None
        self.turned = 0
        self._stop_run = 0
        self._stop_changed = False
        self._stop_readings: tuple = ()
        self._pushed_last = False
        self._readings: tuple = ()
        self.pushes_held = 0
        self.approached = 0
        self.aligned = 0
        self.steered = 0
        self.driving_now: str | None = None
        self._still_calibration = StillCalibration(
            reference=self.calibration.noise if self.calibration is not None else None)

    def _moved(self, a, b) -> bool:
        """Some raw reading of ``a`` differs from ``b``'s by more than the
        noise: the model's estimate and, once there are enough, the robot's
        own still readings' (the larger margin: a robot noisier now than
        in its demonstrations does not see its own noise as a hand); without
        any estimate yet, more than a flicker of the levels (a single
        reading: any level step)."""
        noise = self.calibration
        own = self._still_calibration.noise  # at least the calibration's, if any
        if own is not None and (noise is None or ROBOT_NOISE):
            noise = own
        if noise is not None:
            return _readings_moved(a, b, noise)
        steps = sum(abs(self.discretizer.level(p) - self.discretizer.level(q))
                    for p, q in zip(a, b))
        return steps > (FLICKER_STEPS if len(a) > 1 else 0)

    def push(self, last: Stage) -> tuple[str, str]:
        """Feed one stage to every tracker; track how long the robot has been
        stopped with one observation."""
        u, y = self.discretizer.stage_events(last)
        idle = not self.moved
        self.repeated_wait = (u == STOP_SYMBOL and self._last_stage == (u, y))
        self._last_stage = (u, y)
        self.likelihoods = {}
        for name, tracker in self.trackers.items():
            known = self.known[name]
            seen = y
            if known and y not in known:
                seen = _nearest(y, known, self._nearest_cache[name])
                self.substitutions += 1
            events = self._events[name]
            if self.collapse_waits and u == STOP_SYMBOL and len(events) >= 2 and \
                    events[-2] == STOP_SYMBOL and events[-1] == seen:
                continue  # the same wait goes on: nothing new for this library
            if idle:
                # The idle start is no part of any skill (the libraries were
                # trained without it): the history starts at the first move,
                # from what the robot sees now.
                tracker.reset()
                events.clear()
            else:
                tracker.push(u)
                events.append(u)
            # The evidence for the gate: how well this library predicted
            # what the robot saw (the raw observation: one it never saw is
            # no evidence for it), never the action, which the controller
            # chose itself.
            if name in self.names:
                self.likelihoods[name] = tracker.predict_proba().get(y, 0.0)
            tracker.push(seen)
            events.append(seen)
            if len(events) > 2 * _KEPT_EVENTS:
                del events[:-_KEPT_EVENTS]
        stopped = tuple(last.action) == STOP
        readings = tuple(last.proximity)
        if self._still_calibration is not None:
            self._still_calibration.push(last.action, readings)
        if stopped:
            # Something was at work next to the robot: a reading moved by
            # more than the sensors' noise can (a level flicker of a reading
            # that sits at a threshold is no hand).
            if self._stop_run == 1:
                # The stop's first reading was taken while the wheels came
                # to rest (noise-free, it differs from the next by up to 23
                # counts): the second is the still robot's view.
                self._stop_readings = readings
            elif self._stop_run and self._moved(readings, self._stop_readings):
                self._stop_changed, self._stop_readings = True, readings
            if not self._stop_run:
                self._stop_readings = readings
                self._pending_way = None
            self._stop_run += 1
        else:
            if self._stop_run >= self.hand_stop_stages and self._stop_changed:
                # The person's hands came and went while the robot waited:
                # what follows is the plan of the skill that waited.
                self.hand_episodes += 1
                self.hand_owner = self.driving_now
                self._turn_way = self._pending_way
                self.after_hand_moving = self.after_hand_forward = 0
                self.after_hand_turn = 0
                self.turning_after_hand = True
            self._stop_run, self._stop_changed = 0, False
            self.after_hand_moving += 1
            self.after_hand_forward += _pushing(tuple(last.action), y)
            if self.turning_after_hand:
                if _is_spin(tuple(last.action)):
                    self.after_hand_turn += 1
                else:
                    self.turning_after_hand = False
        self._pushed_last = _pushing(tuple(last.action), y)
        self._readings = readings
        at_rest = stopped and self._stop_run == 2  # the stop's first reading at rest
        if at_rest and self.calibration is not None:
            self._scene_from = self._still_readings = readings
        elif stopped and self._was_stopped and self._observation is not None and \
                self._changed(y, self._observation, readings, self._scene_from):
            self._changed_at = self.stages  # the scene changed around the still robot
            self._scene_from = readings
        if stopped and not self._was_stopped:
            self._scene_from = readings
        self._was_stopped = stopped
        if stopped and self._still and not self._changed(y, self._still_from, readings,
                                                          self._still_readings):
            self._still += 1
        elif stopped:
            # A stop begins, or something really changed (a hand came, a
            # cylinder was set down): the wait starts over.
            self._still, self._still_from, self._still_readings = 1, y, readings
            self._wait_began = {name: len(events) for name, events in self._events.items()}
        else:
            self._still = 0
        if self.in_deadlock and _level_steps(y, self._deadlock_from) > FLICKER_STEPS:
            self.in_deadlock = False  # the way out changed what the robot sees
        self._observation = y
        return u, y

    def _changed(self, y: str, y_before: str, readings: tuple, before: tuple) -> bool:
        """What the still robot sees changed since (``y_before``, ``before``):
        with the control libraries, a raw reading moved by more than the
        IR noise can (:data:`MOVED_SIGMAS`; two readings that sit at a
        threshold flicker their levels without anything moving); else more
        than a flicker of the levels."""
        if self.raw_changes and before:
            return self._moved(readings, before)
        return _level_steps(y, y_before) > FLICKER_STEPS

    def _library_for(self, name: str) -> str:
        """The library that drives skill ``name`` now: its approach library
        until the hands it waits for have acted, then its own."""
        approach = self.approach.get(name)
        if approach is not None and self.hand_owner != name:
            return approach
        return name

    def _moving_choice(self, name: str) -> str | None:
        """A moving action for a deadlock: the most probable one of library
        ``name``'s predictive distribution given the history; else given the
        last observation alone (what the person did when the robot saw
        this, whatever came before); else the same from the other
        libraries; else the library's most frequent moving action."""
        order = (name,) + tuple(n for n in self.names if n != name)
        # How the demonstrations ended a wait like this one: the history as
        # if the wait had just begun (a run of stops holds no information,
        # and PSL's hypotheses do not span one), then the moving action with
        # the longest matching hypothesis (Algorithm 3's b(i) for each
        # candidate head), most confident on ties.
        tracker = self.libraries[name].tracker()
        events = self._events[name]
        began = min(self._wait_began.get(name, len(events)), len(events))
        for event in events[max(0, began - _KEPT_EVENTS):began]:
            tracker.push(event)
        supported = []
        for symbol in self.discretizer.actions.symbols:
            if self.discretizer.actions.pair(symbol) == STOP:
                continue
            hypothesis = tracker.best_correct(symbol)
            if hypothesis is not None:
                supported.append(((hypothesis.length, hypothesis.confidence, hypothesis.hits),
                                  symbol))
        if supported:
            return max(supported)[1]

        def best_moving(proba):
            moving = {e: p for e, p in proba.items()
                      if is_action(e) and self.discretizer.actions.pair(e) != STOP}
            return max(moving, key=lambda e: (moving[e], e)) if moving else None

        for candidate in order:
            found = best_moving(self.trackers[candidate].predict_proba())
            if found is not None:
                return found
        for candidate in order:
            found = best_moving(self._short_proba(candidate))
            if found is not None:
                return found
        for candidate in order:
            found = self._frequent_moving(candidate)
            if found is not None:
                return found
        return None

    def _short_proba(self, name: str) -> dict:
        """Library ``name``'s prediction from the last observation alone."""
        if self._observation is None:
            return {}
        tracker = self.libraries[name].tracker()
        known = self.known[name]
        y = self._observation
        if known and y not in known:
            y = _nearest(y, known, self._nearest_cache[name])
        tracker.push(y)
        return tracker.predict_proba()

    def _frequent_spin(self, name: str) -> tuple[int, int]:
        """The spin library ``name`` predicts most often (its hypotheses'
        hits), for a turn whose way round nothing else chooses."""
        counts: dict = {}
        for hypothesis in self.libraries[name]:
            head = hypothesis.head
            if is_action(head) and _is_spin(self.discretizer.actions.pair(head)):
                counts[head] = counts.get(head, 0) + hypothesis.hits
        if not counts:
            return (-3, 3)
        return self.discretizer.actions.pair(max(counts, key=lambda e: (counts[e], e)))

    def _frequent_moving(self, name: str) -> str | None:
        if name not in self._frequent:
            counts: dict = {}
            for hypothesis in self.libraries[name]:
                head = hypothesis.head
                if is_action(head) and self.discretizer.actions.pair(head) != STOP:
                    counts[head] = counts.get(head, 0) + hypothesis.hits
            self._frequent[name] = max(counts, key=lambda e: (counts[e], e)) if counts else None
        return self._frequent[name]

    def _close_ahead(self) -> bool:
        """A front sensor reads the close level."""
        return bool(self._readings) and any(
            self.discretizer.level(self._readings[i]) >= CLOSE_LEVEL for i in FRONT_SENSORS)

    def _facing_side_closer(self) -> bool:
        """The front sensor on the side of the turn reads more than the other,
        by more than the readings' noise (the robot does not face it yet)."""
        left, right = FRONT_SENSORS
        side, other = (right, left) if self._turn_way[0] > 0 else (left, right)
        p, q = self._readings[side], self._readings[other]
        return p > q and self._moved((p,), (q,))

    def _push_key(self) -> tuple[int, int]:
        """Forward, or the arc towards the front sensor that reads the
        cylinder closer (by more than the readings' noise): a push that
        meets it off centre turns to it instead of sliding it aside."""
        (left, right), actions = FRONT_SENSORS, self.discretizer.actions
        p, q = self._readings[left], self._readings[right]
        key = FORWARD_KEY
        if self._moved((p,), (q,)):
            key = ARC_LEFT_KEY if p > q else ARC_RIGHT_KEY
        return key if key in actions else FORWARD_KEY

    def _short_of_stop(self, name: str) -> bool:
        """Skill ``name`` waits for hands that have not come yet, the robot
        is moving, and its front sensors read less than the demonstrations'
        did where they stopped for the hands (the plan's ``stop_reading``)."""
        plan = self.plans.get(name)
        threshold = plan.get("stop_reading") if plan else None
        return (STOP_SHORT and threshold is not None and self.hand_owner != name and
                self.last_pair != STOP and bool(self._readings) and
                max(self._readings[i] for i in FRONT_SENSORS) < threshold)

    def plan_done(self, name: str) -> bool:
        """Skill ``name`` has done what its demonstrations do after the
        hands (its plan's moving stages since the hand episode it waited
        for): the skill is over."""
        plan = self.plans.get(name)
        return (plan is not None and self.hand_owner == name
                and self.after_hand_moving >= plan["moving"])

    def predict(self, name: str, u: str) -> tuple[int, int]:
        """The next action from library ``name`` (after :meth:`push`)."""
        self.driving_now = name
        if self.plan_done(name):
            # The skill is over: a controller of this skill alone stops
            # (the gated one hands over before asking).
            self.stages += 1
            self.nothing_to_predict = False
            self.last_symbol, self.last_pair = STOP_SYMBOL, STOP
            return STOP
        tracker = self.trackers[self._library_for(name)]
        fallback = False
        if self.policy == "mixture":
            actions = {e: p for e, p in tracker.predict_proba().items() if is_action(e)}
            predicted = max(actions, key=lambda e: (actions[e], e)) if actions else None
        else:
            predicted = tracker.predict()
        self.nothing_to_predict = False
        if predicted is None or not is_action(predicted):
            fallback = True
            actions = {e: p for e, p in tracker.predict_proba().items() if is_action(e)}
            self.nothing_to_predict = not actions
            predicted = max(actions, key=lambda e: (actions[e], e)) if actions else u
        if self.discretizer.actions.pair(predicted) == STOP and self._short_of_stop(name):
            # Not as close as any demonstration came before it stopped for
            # the hands (out of their reach): the approach goes on.
            last = self.last_pair
            moving = (self.discretizer.actions.symbol(last) if _is_forward(last) else
                      self._moving_choice(self._library_for(name)))
            if moving is not None:
                predicted, fallback = moving, True
                self.approached += 1
        if self.discretizer.actions.pair(predicted) == STOP:
            idle = not self.moved
            stuck = self._still >= self.deadlock_stages
            if stuck and not self.in_deadlock:
                self.in_deadlock = True
                self._deadlock_from = self._observation or ""
                self.deadlocks += 1
            if idle or stuck or self.in_deadlock:
                moving = self._moving_choice(self._library_for(name))
                if moving is not None:
                    predicted, fallback = moving, True
        else:
            self.in_deadlock = False
            if self._was_stopped and self.stages - self._changed_at < self.settle_stages:
                # Something moves around the still robot (a hand at work):
                # wait until it has been still for a moment.
                predicted, fallback = STOP_SYMBOL, True
                self.holds += 1
        pair = self.discretizer.actions.pair(predicted)
        if self.keep_clear and pair == FORWARD_KEY and self._readings:
            # Clear of the walls: driving straight on with one side close
            # and the other not, the robot arcs away from the close side,
            # as a person steering back to the line does (the teacher steers
            # by where it is; the three levels rarely show it a wall that
            # close, so the library drives on into it).
            levels = [self.discretizer.level(v) for v in self._readings]
            left = max(levels[i] for i in LEFT_SIDE)
            right = max(levels[i] for i in RIGHT_SIDE)
            away = (ARC_RIGHT_KEY if left >= CLOSE_LEVEL > right else
                    ARC_LEFT_KEY if right >= CLOSE_LEVEL > left else None)
            if away is not None and away in self.discretizer.actions:
                pair, fallback = away, True
                predicted = self.discretizer.actions.symbol(pair)
                self.steered += 1
        plan = self.plans.get(name)
        # The robot still stands where the hands just worked: this move is
        # the first after them (push() counts the episode at the next stage).
        pending = self._stop_run >= self.hand_stop_stages and self._stop_changed and \
            self._was_stopped and plan is not None
        # A turn after the hands under way (the robot spinning, not standing:
        # no hand can be at work) goes on through a predicted stop.
        turning = (plan is not None and self.hand_owner == name and self.turning_after_hand
                   and self.after_hand_turn > 0)
        turned_now = False
        if plan is not None and (pair != STOP or turning) and plan.get("turn") and (pending or (
                self.hand_owner == name and self.turning_after_hand and
                self.after_hand_turn < plan["turn"])):
            # After the hands the demonstrations first turn on the spot, as
            # far as a median of plan["turn"] spin stages (turning around,
            # turning to the cylinder): the robot cannot see its heading,
            # so the turn is held, one way round, as long as theirs.
            # (At the first move after these hands the way of the previous
            # hand episode is no guide: the load turns one way round, the
            # unload perhaps the other.)
            way = self._pending_way if pending else self._turn_way
            way = way or (tuple(plan["turn_way"]) if plan.get("turn_way") else None)
            if way is None:
                way = pair if _is_spin(pair) else self._frequent_spin(name)
            self._turn_way = way
            if pending:
                self._pending_way = way
            if pair != way:
                fallback = True
                self.turned += 1
            pair, turned_now = way, True
            predicted = self.discretizer.actions.symbol(pair)
        elif turning and plan.get("forward") and self._turn_way is not None and \
                self.after_hand_turn < 2 * plan["turn"] and self._facing_side_closer():
            # A turn to something to push (the demonstrations push after it)
            # goes on while the front sensor on the side it turns to reads
            # that thing closer than the other does: the robot faces it
            # squarely, as a person lines up a push (at most twice the
            # demonstrated turn).
            if pair != self._turn_way:
                fallback = True
                self.aligned += 1
            pair, turned_now = self._turn_way, True
            predicted = self.discretizer.actions.symbol(pair)
        if plan is not None and self.hand_owner == name and plan.get("forward") and (
                # The turn after the hands is done and the thing to push is
                # close ahead: the push begins (the demonstrations' next
                # move), whatever the library predicts (it paused, or backed
                # off, after the turn) ...
                (not turned_now and self.after_hand_forward == 0 and self._close_ahead())
                # ... and, once begun, is held as long as the demonstrations
                # pushed (a person pushing holds the key; the library, which
                # cannot count, stops or backs off early).
                or (self._pushed_last and self.after_hand_forward < plan["forward"]
                    and not self.turning_after_hand)):
            # Steered to keep the cylinder in front of the robot, as the
            # demonstrations did.
            push = self._push_key()
            if push != pair:
                fallback = True
                self.pushes_held += 1
            pair = push
            predicted = self.discretizer.actions.symbol(pair)
        if plan is not None and self.hand_owner == name and _is_forward(pair) and \
                plan["forward"] and self.after_hand_forward >= plan["forward"] and \
                plan["after_forward"] is not None:
            # Driving forward after the hands lasts as long as in the
            # demonstrations (the push: the IR cannot see how far the
            # cylinder went); then what they did next.
            pair = tuple(plan["after_forward"])
            predicted = self.discretizer.actions.symbol(pair)
            fallback = True
            self.capped += 1
        if self.commit_turns and _is_spin(pair):
            if self._turn is not None and pair == (-self._turn[0], -self._turn[1]):
                # A person turning holds the key: the demonstrations never
                # reverse a spin (docs/control.md); the turn goes on.
                pair = self._turn
                predicted = self.discretizer.actions.symbol(pair)
                fallback = True
                self.commitments += 1
            elif self._turn is None and self.last_pair == STOP and self.hand_owner == name:
                # A turn from standing after the hands (turning around):
                # committed. A spin key while driving is a heading
                # correction, free to be corrected back.
                self._turn = pair
        elif pair != STOP:
            self._turn = None  # the robot drives: the turn is over
        if fallback:
            self.fallbacks += 1
        if pair != STOP:
            self.moved = True
        self.stages += 1
        self.last_symbol, self.last_pair = predicted, pair
        return pair


class _DrivenByLibraries:
    """What a controller over a :class:`LibraryDriver` (``self.driver``)
    reports: its counters, and whether the last prediction found nothing."""

    driver: "LibraryDriver"

    @property
    def nothing_to_predict(self) -> bool:
        """True when the last prediction found no action in the library."""
        return self.driver.nothing_to_predict

    @property
    def fallbacks(self) -> int:
        return self.driver.fallbacks

    @property
    def deadlocks(self) -> int:
        return self.driver.deadlocks

    @property
    def stages(self) -> int:
        return self.driver.stages

    @property
    def last_symbol(self) -> str | None:
        return self.driver.last_symbol

    def marks(self) -> frozenset[str]:
        return frozenset()


class PSLController(_DrivenByLibraries):
    """Drive with one PSL library (``psl.PSL``) and the discretizer it was
    trained with: ``kind`` "flat" (the library of everything) or "skill"."""

    def __init__(self, library, discretizer: Discretizer, *, name: str = "flat",
                 deadlock_stages: int = DEADLOCK_STAGES, collapse_waits: bool = False,
                 plans: Mapping[str, dict] | None = None, keep_clear: bool = False,
                 approach: Mapping[str, object] | None = None,
                 calibration: Calibration | None = None):
        self.driver = LibraryDriver({name: library}, discretizer, deadlock_stages,
                                    collapse_waits, plans, keep_clear, approach, calibration)
        self.kind = "flat" if name == "flat" else "skill"
        self.driving = name
        self.discretizer = discretizer

    def next_action(self, last: Stage | None) -> tuple[int, int]:
        if last is None:
            self.driver.reset()
            return STOP
        u, _ = self.driver.push(last)
        return self.driver.predict(self.driving, u)

    def lambdas(self) -> dict[str, float]:
        return {}

    def status(self) -> dict:
        """What a display shows: who drives and the counters."""
        return {"kind": self.kind, "driving": self.driving, "lambdas": {},
                "fallbacks": self.fallbacks, "deadlocks": self.deadlocks,
                "in_deadlock": self.driver.in_deadlock, "stages": self.stages,
                "switches": 0}


class ObservationGate:
    """The gate: a Bayes filter over the skills (the same recursion as
    :class:`psl.recognizers.BayesFilterComparison`, with its parameters)
    whose evidence is only the observations, as each skill's library
    predicted them (:attr:`LibraryDriver.likelihoods`). The actions are left
    out: while a library drives, the actions are its own predictions, so
    counting them makes the driving skill confirm itself (measured: in the
    unloading room the corridor library drove on with lambda 1.00, the
    unload library's 0.00). In HMOSAIC too, responsibility is how well a
    module predicts the sensed consequences."""

    def __init__(self, skills, switch_probability: float, epsilon: float, tempering: float):
        self.skills = tuple(skills)
        self.switch_probability = float(switch_probability)
        self.epsilon = float(epsilon)
        self.tempering = float(tempering)
        self.reset()

    def reset(self) -> None:
        self._posterior = {s: 1.0 / len(self.skills) for s in self.skills}

    def update(self, likelihoods: Mapping[str, float]) -> None:
        """One observation: ``likelihoods`` skill -> P(y | that library)."""
        prior = switching_prior([self._posterior[s] for s in self.skills], self.switch_probability)
        weighted = {s: p * max(likelihoods.get(s, 0.0), self.epsilon) ** self.tempering
                    for s, p in zip(self.skills, prior)}
        total = math.fsum(weighted.values())
        self._posterior = {s: w / total for s, w in weighted.items()}

    def lambdas(self) -> dict[str, float]:
        return dict(self._posterior)


class GatedController(_DrivenByLibraries):
    """One library per skill; the recognizer's lambdas (or an oracle) choose
    which drives.

    Args:
        libraries: skill -> frozen PSL library (the skill's demonstrations).
        discretizer: the model's.
        gate: a recognizer with ``update_one(event)``, ``lambdas()`` and
            ``reset()`` over the same skills (the Bayes filter), used when
            ``oracle`` is None.
        oracle: zero-argument callable returning the skill that should drive
            now (ground truth); replaces the gate.
    """

    def __init__(self, libraries: Mapping[str, object], discretizer: Discretizer, *,
                 gate=None, oracle: Callable[[], str] | None = None,
                 switch_margin: float = SWITCH_MARGIN, deadlock_stages: int = DEADLOCK_STAGES,
                 collapse_waits: bool = False, plans: Mapping[str, dict] | None = None,
                 successors: Mapping[str, str] | None = None,
                 handovers: Mapping[str, int] | None = None,
                 order: list | None = None, durations: list | None = None,
                 start: int | None = None, dwell: int | None = None,
                 keep_clear: bool = False, approach: Mapping[str, object] | None = None,
                 calibration: Calibration | None = None):
        if gate is None and oracle is None:
            raise ModelError("a gated controller needs a recognizer or an oracle.")
        self.driver = LibraryDriver(libraries, discretizer, deadlock_stages, collapse_waits,
                                    plans, keep_clear, approach, calibration)
        #: skill -> the skill that follows it in the whole-task demonstrations.
        self.successors = dict(successors or {})
        #: skill -> moving stages after its hands at which the next begins.
        self.handovers = dict(handovers or {})
        #: Skills that are over (their plan done) and may not drive until
        #: the next hand episode.
        self.done: set[str] = set()
        self._episodes_seen = 0
        self.skills = tuple(libraries)
        self.gate = gate
        self.oracle = oracle
        self.kind = "gated_oracle" if oracle is not None else "gated"
        self.switch_margin = float(switch_margin)
        self.discretizer = discretizer
        self.driving = self.skills[0]
        self.switches = 0
        self._lambdas = {s: 1.0 / len(self.skills) for s in self.skills}
        #: The whole-task demonstrations' order of skills, one phase each
        #: (:func:`task_order`), or [] (then the gate chooses among all).
        self.order = [s for s in (order or []) if s in self.skills] if TASK_ORDER else []
        if self.order and start is not None and not 0 <= int(start) < len(self.order):
            raise ModelError(f"the task has phases 0-{len(self.order) - 1} "
                             f"({', '.join(self.order)}), not {start!r}.")
        #: Moving stages each phase lasted in the whole-task demonstrations
        #: (:func:`phase_durations`), None where unknown.
        self.durations = list(durations or [])
        self._start_phase = int(start or 0) if self.order else None
        #: The phase under way (an index into :attr:`order`), or None.
        self.phase: int | None = self._start_phase
        #: Moving stages since the phase began.
        self.phase_moving = 0
        self.dwell = max(1, int(SWITCH_DWELL if dwell is None else dwell))
        self._lead = (None, 0)

    def _duration(self, phase: int) -> int | None:
        if phase < len(self.durations) and self.durations[phase]:
            return int(self.durations[phase])
        return None

    def _following(self) -> str | None:
        """The skill of the phase after the one under way, or None (no
        task order, or the last phase)."""
        if self.phase is None or self.phase + 1 >= len(self.order):
            return None
        return self.order[self.phase + 1]

    def _next_skill(self) -> str | None:
        """The skill of the next phase, if it may take over now: the
        phase under way ends with the hands (its skill has a plan) only
        through the hand-over; else only after its minimum dwell."""
        if self._following() is None:
            return None
        if self.driver.plans.get(self.order[self.phase]) is not None:
            return None
        demonstrated = self._duration(self.phase)
        if demonstrated is not None and self.phase_moving < MIN_DWELL * demonstrated:
            return None
        return self._following()

    def _allowed(self) -> list[str]:
        """The skills that may drive now: with a task order the phase's
        skill and, once it may take over, the next phase's; else all."""
        if self.phase is None or self.phase >= len(self.order):
            return list(self.skills)
        nxt = self._next_skill()
        return [self.order[self.phase]] + ([nxt] if nxt not in (None, self.order[self.phase])
                                           else [])

    def _enter(self, skill: str) -> None:
        """``skill`` drives from now on; the next phase begins when it is
        the next phase's skill."""
        if skill == self._following():
            self.phase += 1
            self.phase_moving = 0
        if skill != self.driving:
            self.switches += 1
            self.driving = skill
        self._lead = (None, 0)

    def _over(self, skill: str) -> bool:
        """The driving skill is over: a skill without a push after its
        hands, with a phase after its own, once its turn after them is
        done; else as far after the hands as the whole-task demonstrations
        hand over to the next skill (:func:`handovers`), else when its plan
        is done."""
        d = self.driver
        plan = d.plans.get(skill)
        if self._following() is not None and d.hand_owner == skill and plan is not None and \
                not plan.get("forward") and plan.get("turn") and d.after_hand_turn >= plan["turn"]:
            # A skill that pushes nothing after its hands (the load) has
            # done its part when its turn after them is done: what its
            # demonstrations do next is drive off down the corridor, the
            # next phase's skill, whose library learned it from far more
            # driving. (Waiting for the whole-task runs' mark, 50-57 moving
            # stages after the hands, the load library, in control after the
            # held turn, spun on past it or stopped and was turned back by
            # the deadlock's way out: seed 2's model, development seeds 100
            # and 102.)
            return True
        if skill in self.handovers and d.hand_owner == skill:
            return d.after_hand_moving >= self.handovers[skill]
        return d.plan_done(skill)

    def next_action(self, last: Stage | None) -> tuple[int, int]:
        if last is None:
            self.driver.reset()
            if self.gate is not None:
                self.gate.reset()
            self._lambdas = {s: 1.0 / len(self.skills) for s in self.skills}
            self.switches = 0
            self.driving = self.oracle() if self.oracle is not None else self.skills[0]
            self.done = set()
            self._episodes_seen = 0
            self.phase, self.phase_moving = self._start_phase, 0
            if self.order and self.oracle is None:
                self.driving = self.order[self.phase]
            self._lead = (None, 0)
            return STOP
        u, y = self.driver.push(last)
        if self.phase is not None and tuple(last.action) != STOP:
            self.phase_moving += 1
        if self.driver.hand_episodes != self._episodes_seen:
            # The hands acted: a new part of the task begins, every skill
            # may drive again.
            self._episodes_seen = self.driver.hand_episodes
            self.done = set()
            following = self._following()
            if self.oracle is None and following is not None and \
                    self.driver.plans.get(self.driving) is None and \
                    self.driver.plans.get(following) is not None:
                # The hands came while a skill without hands drove (the
                # corridor library stopped at the cylinder): they were the
                # next phase's, whose plan goes on from here.
                self._enter(following)
                self.driver.hand_owner = self.driving
        if self.oracle is None and self._over(self.driving):
            # The driving skill did what its demonstrations do after the
            # hands: it is over, and the skill that follows it in the
            # whole-task demonstrations drives.
            self.done.add(self.driving)
            if self.phase is not None:
                nxt = self._following()
            else:
                nxt = self.successors.get(self.driving)
            if nxt is None or nxt in self.done:
                free = [s for s in self._allowed() if s not in self.done]
                nxt = max(free, key=lambda s: self._lambdas.get(s, 0.0)) if free else None
            if nxt is not None:
                ended, owner = self.driving, self.driver.hand_owner
                phase = self.phase
                self._enter(nxt)
                mark = self.handovers.get(ended)
                if phase is not None and self.phase == phase + 1 and owner == ended and \
                        mark is not None and self.driver.after_hand_moving < mark:
                    # Handed over before the point where the whole-task
                    # runs mark the next phase: that phase's demonstrated
                    # duration counts from their mark, so its clock starts
                    # as far before zero.
                    self.phase_moving = self.driver.after_hand_moving - mark
        if self.gate is not None and not (self.driver.collapse_waits and
                                          self.driver.repeated_wait):
            if isinstance(self.gate, ObservationGate):
                if len(self.driver.likelihoods) == len(self.skills):
                    # (a library for which the same wait goes on has seen
                    # nothing new: no stage of evidence for any of them)
                    self.gate.update(self.driver.likelihoods)
            else:
                self.gate.update_one(u)
                self.gate.update_one(y)
            self._lambdas = dict(self.gate.lambdas())
        if self.oracle is not None:
            wanted = self.oracle()
            if wanted != self.driving:
                self.switches += 1
                self.driving = wanted
            return self.driver.predict(self.driving, u)
        nxt = self._next_skill()
        demonstrated = self._duration(self.phase) if self.phase is not None else None
        if nxt is not None and demonstrated is not None and \
                self.phase_moving >= MAX_DWELL * demonstrated:
            # The phase has lasted well beyond the demonstrations' (the
            # gate never saw the next skill clearly ahead): it is over.
            self._enter(nxt)
            return self.driver.predict(self.driving, u)
        free = [s for s in self._allowed() if s not in self.done] or self._allowed()
        # The responsibilities among the skills that may drive: a skill
        # that is over keeps its lambda in the filter, but no share of
        # the decision (else nothing could get ahead by the margin).
        total = sum(self._lambdas.get(s, 0.0) for s in free) or 1.0
        share = {s: self._lambdas.get(s, 0.0) / total for s in free}
        best = max(free, key=lambda s: share[s])
        if best != self.driving and share[best] - share.get(self.driving, 0.0) > \
                self.switch_margin:
            # A switch needs the lead to hold for the dwell.
            leader, count = self._lead
            self._lead = (best, count + 1 if leader == best else 1)
            if self._lead[1] >= self.dwell:
                self._enter(best)
        else:
            self._lead = (None, 0)
        return self.driver.predict(self.driving, u)

    def lambdas(self) -> dict[str, float]:
        return dict(self._lambdas)

    def status(self) -> dict:
        return {"kind": self.kind, "driving": self.driving, "lambdas": self.lambdas(),
                "over": sorted(self.done), "hand_episodes": self.driver.hand_episodes,
                "phase": self.phase, "phase_moving": self.phase_moving,
                "order": list(self.order),
                "fallbacks": self.fallbacks, "deadlocks": self.deadlocks,
                "in_deadlock": self.driver.in_deadlock, "stages": self.stages,
                "switches": self.switches}


def _skill_libraries(model) -> dict[str, object]:
    """Each skill's own library: the control libraries if the model has them
    (idle-trimmed), else the Bayes filter's (or PSLE's, the same training)."""
    for method in (CONTROL_METHOD, "bayes", "psle"):
        recognizer = model.recognizers.get(method)
        if recognizer is not None:
            libraries = recognizer.libraries
            return {skill: libraries[skill] for skill in model.skills}
    raise ModelError("this model has no per-skill libraries (train it with the psle or bayes "
                     "method) to drive skill by skill.")


def _approach_libraries(model, control) -> dict:
    """The approach libraries stored with the plans (``training["control"]
    ["approach"]``, :func:`add_control_libraries`), rebuilt once per model."""
    from psl import PSL
    stored = control.get("approach") or {}
    cache = model.__dict__.setdefault("_approach_cache", {})
    for skill, state in stored.items():
        if skill not in cache and skill in model.skills:
            try:
                cache[skill] = PSL.from_dict(state, f"the model's approach library of {skill!r}")
            except Exception as error:  # a damaged model file: say which part
                raise ModelError(str(error)) from None
    return {skill: cache[skill] for skill in stored if skill in cache}


def _calibration(model, control) -> Calibration | None:
    """The model's estimates of the noise and the stop rules' stage counts
    (``training["control"]["calibration"]``), or None with a one-line
    warning for a model trained before them (the driver then estimates the
    noise from the robot's first still stages)."""
    stored = control.get("calibration")
    if stored is None:
        import sys
        print("warning: this model has no calibration (trained before it existed): the IR "
              "noise is estimated from the robot's first still stages, the stop rules keep "
              "their defaults; retrain it for estimates from the demonstrations.",
              file=sys.stderr)
        return None
    try:
        return Calibration.from_dict(stored)
    except (KeyError, TypeError, ValueError) as error:
        raise ModelError(f"the model's control calibration is damaged ({error}).") from None


def _gate(model, libraries):
    """A fresh Bayes filter over the skill libraries, with the model's chosen
    parameters (its own copy: the live recognizers keep theirs)."""
    from psl.recognizers import BayesFilterComparison
    bayes = model.recognizers.get(CONTROL_METHOD) or model.recognizers.get("bayes")
    if bayes is None:
        bayes = BayesFilterComparison(libraries)
    if OBSERVATION_GATE:
        return ObservationGate(libraries, bayes.switch_probability, bayes.epsilon,
                               bayes.tempering)
    return bayes.with_parameters()


def controller_for(model, kind: str = "gated", *, skill: str | None = None,
                   oracle: Callable[[], str] | None = None,
                   deadlock_stages: int | None = None, start: int | None = None):
    """A controller for a :class:`khepera.app.recognition.RecognitionModel`.

    ``kind``: ``"flat"`` (PSLH's H drives), ``"skill"`` (``skill``'s own
    library drives), ``"gated"`` (the Bayes filter's lambdas choose the
    skill library), ``"gated_oracle"`` (``oracle()`` names the skill).
    The object has ``next_action(last_stage)``, ``status()`` (a dict:
    kind, driving, lambdas, fallbacks, deadlocks, stages, switches) and the
    counters as attributes. ModelError for a model that lacks what ``kind``
    needs. ``deadlock_stages``: None for the model's estimate
    (:mod:`khepera.app.calibration`), else :data:`DEADLOCK_STAGES`.
    """
    if kind not in KINDS:
        raise ModelError(f"unknown controller kind {kind!r}; choose from {', '.join(KINDS)}.")
    if kind == "flat":
        return PSLController(model.controller_library(), model.discretizer, name="flat",
                             deadlock_stages=deadlock_stages or DEADLOCK_STAGES)
    libraries = _skill_libraries(model)
    collapse = CONTROL_METHOD in model.recognizers  # trained by add_control_libraries
    control = (model.training.get("control") or {}) if collapse else {}
    plans = control.get("plans") or {}
    follows = control.get("successors") or {}
    clear = KEEP_CLEAR and collapse  # the control libraries' controllers
    approach = _approach_libraries(model, control) if APPROACH_LIBRARIES else {}
    calibration = _calibration(model, control) if collapse else None
    if deadlock_stages is None:
        deadlock_stages = (calibration.deadlock_stages if calibration is not None
                           else DEADLOCK_STAGES)
    if kind == "skill":
        if skill not in libraries:
            raise ModelError(f"the model has no skill {skill!r} (it has "
                             f"{', '.join(model.skills)}).")
        return PSLController(libraries[skill], model.discretizer, name=skill,
                             deadlock_stages=deadlock_stages, collapse_waits=collapse,
                             plans={skill: plans[skill]} if skill in plans else None,
                             keep_clear=clear,
                             approach={skill: approach[skill]} if skill in approach else None,
                             calibration=calibration)
    if kind == "gated_oracle":
        if oracle is None:
            raise ModelError("a gated_oracle controller needs the oracle (the true skill).")
        return GatedController(libraries, model.discretizer, oracle=oracle,
                               deadlock_stages=deadlock_stages, collapse_waits=collapse,
                               plans=plans, keep_clear=clear, approach=approach,
                               calibration=calibration)
    return GatedController(libraries, model.discretizer, gate=_gate(model, libraries),
                           deadlock_stages=deadlock_stages, collapse_waits=collapse,
                           plans=plans, successors=follows,
                           handovers=control.get("handovers") or {},
                           order=control.get("order") or [],
                           durations=control.get("durations") or [], start=start,
                           keep_clear=clear, approach=approach, calibration=calibration)


# --- the task judged from the simulator's ground truth ------------------------------

#: Seconds without moving (10 mm, 0.1 rad) that count as one stuck episode.
STUCK_S = 5.0
#: Seconds without moving after which a run is given up ("stuck").
GIVE_UP_S = 20.0
#: A wall contact: the rim within this of a wall, mm.
CONTACT_MM = 0.5
#: "Push it about 10 cm": the cylinder ends this far from where it was set down, mm.
PUSH_MIN_MM, PUSH_MAX_MM = 70.0, 160.0


def _free_cylinder(w):
    """The free cylinder nearest to the robot."""
    free = [c for c in w.cylinders if not c.carried]
    x, y, _ = w.pose
    return min(free, key=lambda c: math.hypot(c.x - x, c.y - y))


def region_skill(world) -> str:
    """The skill of the region the robot is in (the oracle's gate): ``world``
    is a zero-argument callable returning the simulated world."""
    w = world()
    x, y, _ = w.pose
    if w.arena.region("load").contains(x, y):
        return "load"
    if w.arena.region("unload").contains(x, y):
        return "unload"
    return "corridor"


class Judge:
    """A stage subscriber that judges the load-transport-unload task from
    the simulator's ground truth after every stage (docs/control.md):
    loaded, where the cylinder was set down, how far it was pushed, wall
    contacts, stuck episodes; ``finished`` and ``ended`` ("done", "stuck",
    "budget") say when a run is over. ``scenario``: "load", "corridor_up",
    "corridor_down" (the ``teacher``'s corridor path is the goal), "unload"
    or "task". ``budget``: stages, or None."""

    def __init__(self, scenario: str, world, teacher=None, budget: int | None = None,
                 rate_hz: float = 10.0):
        self.rate_hz = float(rate_hz)
        self.scenario = scenario
        self.world = world
        self.budget = budget
        self.path = getattr(teacher, "_corridor_path", None)
        w = world()
        self.unload_region = w.arena.region("unload")
        self.start_carrying = w.carrying
        self.loaded = False
        self.placed: tuple[float, float] | None = None
        self.unloaded_in_region = False
        self.push_mm: float | None = None
        self.stages = 0
        self.completed_at: int | None = None
        self.contacts = 0
        self._touching = False
        self.stuck = 0
        self._anchor = (w.pose, 0)
        self._stuck_now = False
        self.finished = False
        self.ended = "budget"

    def on_stage(self, stage) -> None:
        from fakes.teacher import wall_clearance
        w = self.world()
        self.stages += 1
        RATE_HZ = self.rate_hz
        x, y, th = w.pose
        touching = wall_clearance(w.walls, x, y) < CONTACT_MM
        if touching and not self._touching:
            self.contacts += 1
        self._touching = touching
        if w.carrying and not self.start_carrying:
            self.loaded = True
        if w.carrying:
            self.start_carrying = True  # a later unload counts
        if self.start_carrying and not w.carrying and self.placed is None:
            c = _free_cylinder(w)
            self.placed = (c.x, c.y)
            self.unloaded_in_region = self.unload_region.contains(c.x, c.y)
        if self.placed is not None:
            c = _free_cylinder(w)
            self.push_mm = math.hypot(c.x - self.placed[0], c.y - self.placed[1])
        # Not moving: stuck episodes and giving up.
        anchor, since = self._anchor
        if math.hypot(x - anchor.x, y - anchor.y) > 10 or abs(
                math.remainder(th - anchor.theta, math.tau)) > 0.1:
            self._anchor = (w.pose, self.stages)
            self._stuck_now = False
        else:
            still = (self.stages - since) / RATE_HZ
            if still >= STUCK_S and not self._stuck_now:
                self.stuck += 1
                self._stuck_now = True
            if still >= GIVE_UP_S:
                self.finished, self.ended = True, "stuck"
        self._check_done(w)
        if self.budget is not None and self.stages >= self.budget and not self.finished:
            self.finished, self.ended = True, "budget"

    def _check_done(self, w) -> None:
        s = self.scenario
        done = False
        if s == "load":
            done = self.loaded
        elif s.startswith("corridor"):
            x, y, _ = w.pose
            along = self.path.project(x, y)
            px, py = self.path.point_at(along)
            done = along >= self.path.length - 5.0 and math.hypot(px - x, py - y) < 90.0
        elif s in ("unload", "task"):
            if (s == "unload" or self.loaded) and self.unloaded_in_region and \
                    self.push_mm is not None and self.push_mm >= PUSH_MIN_MM:
                if self.completed_at is None:
                    self.completed_at = self.stages
                c = _free_cylinder(w)
                gap = math.hypot(c.x - w.pose.x, c.y - w.pose.y) - w.robot_radius - c.radius
                if gap >= 20.0:
                    self.finished, self.ended = True, "done"
            return
        if done:
            self.completed_at = self.stages
            self.finished, self.ended = True, "done"

    def success(self) -> bool:
        s = self.scenario
        if s in ("load",) or s.startswith("corridor"):
            return self.completed_at is not None
        ok = (self.unloaded_in_region and self.push_mm is not None
              and PUSH_MIN_MM <= self.push_mm <= PUSH_MAX_MM)
        return ok and (s == "unload" or self.loaded)

    def close(self) -> None:
        pass


def _free_cylinder(w):
    free = [c for c in w.cylinders if not c.carried]
    x, y, _ = w.pose
    return min(free, key=lambda c: math.hypot(c.x - x, c.y - y))
