"""Training the control libraries and mining the plans from the demonstrations.

:func:`add_control_libraries` puts into a model one PSL library per skill
(:func:`train_until_settled` over the skill's demonstrations without their
idle start and end, :func:`trim_idle`, every wait collapsed to one stage,
:func:`collapse_waits`), an approach library for each skill that waits for
the hands (:func:`before_hands`), and the plans (:class:`TaskPlan`) read
from the demonstrations: what each skill does after the hands
(:func:`skill_plan`), which skill follows which (:func:`successors`), where
(:func:`handovers`), the task's order (:func:`task_order`) and how long its
phases last (:func:`phase_durations`).
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, cast

from khepera.app.calibration import Calibration, calibrate, runs_of
from khepera.errors import ModelError

from ._events import (
    CLOSE_LEVEL,
    FLICKER_STEPS,
    FORWARD_KEY,
    FRONT_SENSORS,
    LEFT_SIDE,
    RIGHT_SIDE,
    SLIP_SENSORS,
    STOP,
    STOP_SYMBOL,
    is_forward,
    is_spin,
    level_steps,
    pair_of,
    pairs_of,
    pushing,
)
from .plans import SkillPlan, TaskPlan
from .aim import goal_sides_of
from .endcue import end_cues
from .spins import spin_holds, spin_limits
from .restturn import rest_spins

if TYPE_CHECKING:
    from khepera.app.recognition import RecognitionModel
    from khepera.events import Discretizer
    from khepera.recording import Recording
    from psl import PSL

    from .library import ControlLibrary

#: The model's recognizer holding the control libraries (a Bayes filter over
#: the skills' idle-trimmed libraries, :func:`add_control_libraries`); it is
#: also the gate of the gated controller.
CONTROL_METHOD = "control"
#: Training passes of a control library at most (:func:`train_until_settled`).
MAX_PASSES = 20
#: A hand episode: the robot stopped at least this many stages (0.1 s) in a
#: row while its observation changed (more than a flicker), then driving
#: on: the default where the demonstrations show no hand episode (the
#: model's estimate, :func:`khepera.app.calibration.estimate_stops`, is what
#: the controller uses): a 0.5 s reaction plus 1.2 s of work, 17 stages; a
#: pause with nothing at work never changes what the robot sees.
HAND_STOP_STAGES = 17
#: A stopped robot whose view changed (a raw reading moved by more than the
#: noise) less than this many stages ago stays stopped, whatever is
#: predicted (rule ``settle``): the default where the demonstrations show
#: no hand at work (the model's estimate, the longest still stretch of a
#: hand at work plus one, :func:`khepera.app.calibration.estimate_stops`, is
#: what the driver uses): 0.8 s and one stage of sampling.
SETTLE_STAGES = 9
#: Stages (0.1 s each) stopped with one unchanged observation after which a
#: predicted stop is a deadlock (rule ``deadlock``), where the model has no
#: estimate (:func:`khepera.app.calibration.estimate_stops`, the longest
#: still stretch of any demonstrated stop plus one): 3 s. The longest wait a
#: demonstration holds on purpose is the person's pause before the hands act
#: (reaction 0.5-1 s, docs/simulator.md) and the teacher's pauses (at most
#: 2.5 s), and while the hands work the observation changes.
DEADLOCK_STAGES = 30


def trim_idle(events: list) -> list:
    """A demonstration's events (u_0, y_0, u_1, y_1, ...) without its idle
    start and end: the leading and trailing stages whose action is stop (the
    person getting ready, and the end of the recording), which are no part
    of the skill, except the idle start's last stage: the view at rest
    before the first move, from which the person chose which way to set
    off (a turn towards what the robot sees; rule ``idle-start`` gives the
    library the same history until the robot moves). A demonstration that
    never moves is dropped ([])."""
    pairs = pairs_of(events)
    first = next((i for i, (u, _) in enumerate(pairs) if u != STOP_SYMBOL), None)
    if first is None:
        return []
    last = max(i for i, (u, _) in enumerate(pairs) if u != STOP_SYMBOL)
    # Keep the observation after the last move: it is what the move led to.
    kept = pairs[max(0, first - 1) : last + 1]
    return [e for pair in kept for e in pair]


def drop_undone(events: list) -> list:
    """The events without the moves undone at once: a run of a turning
    action (an arc or a spin, the wheels unequal) followed straight away by
    a run as long of the same action reversed (both wheels negated) leaves
    the robot about where it was, so both are dropped with what was seen
    during them. A person's slip corrected at once is no part of the skill;
    a library that learned it repeats slip and correction for ever (the
    casual teacher's demonstrations, training set 22)."""
    pairs = pairs_of(events)
    runs: list[list] = []  # [action, first index, length]
    for i, (u, _) in enumerate(pairs):
        if runs and runs[-1][0] == u:
            runs[-1][2] += 1
        else:
            runs.append([u, i, 1])
    dropped: set[int] = set()
    for (u, first, n), (v, _, m) in zip(runs, runs[1:]):
        if u == STOP_SYMBOL or n != m or first in dropped:
            continue
        left, right = pair_of(u)
        if left != right and pair_of(v) == (-left, -right):
            dropped.update(range(first, first + 2 * n))
    return [e for i, pair in enumerate(pairs) if i not in dropped for e in pair]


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


def train_until_settled(sequences: Sequence[Sequence[str]], passes: int | None = None) -> PSL:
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


def known_observations(library: ControlLibrary) -> frozenset:
    """Every observation symbol a library has seen (as a head, or as the body
    of a one-event hypothesis)."""
    seen = set()
    for hypothesis in library:
        if hypothesis.length == 1:
            seen.add(hypothesis.body[0])
        seen.add(hypothesis.head)
    return frozenset(e for e in seen if isinstance(e, str) and e.startswith("y:"))


def _hand_episodes(pairs, stop_stages: int = HAND_STOP_STAGES) -> list[int]:
    """Indices of the first move after each hand episode in a list of
    (u, y) symbol pairs (a stop of ``stop_stages`` or more, see
    :data:`HAND_STOP_STAGES`)."""
    found = []
    run, changed, ref = 0, False, None
    for i, (u, y) in enumerate(pairs):
        if u == STOP_SYMBOL:
            if run and level_steps(y, cast(str, ref)) > FLICKER_STEPS:  # ref: the stop's first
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
    pairs = pairs_of(events)
    episodes = _hand_episodes(pairs, stop_stages)
    if not episodes:
        return []
    return [e for pair in pairs[: episodes[0]] for e in pair]


def approach_stop_readings(
    recordings: Sequence[Recording], discretizer: Discretizer, stop_stages: int = HAND_STOP_STAGES
) -> list[int]:
    """For each demonstration with a hand episode: the larger raw reading of
    the two front sensors at the first stage of the stop the hands came in
    (how close the robot was to what it stopped at, before any hand)."""
    found = []
    for run in recordings:
        pairs = pairs_of(discretizer.events(run.stages))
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


def approach_forward_readings(
    recordings: Sequence[Recording], discretizer: Discretizer, stop_stages: int = HAND_STOP_STAGES
) -> list[int]:
    """For each demonstration with a hand episode: the largest raw reading
    of the two front sensors at a stage driving forward (both wheels
    ahead) before the hands (how close the person ever drove up to what
    the robot stops at)."""
    found = []
    for run in recordings:
        pairs = pairs_of(discretizer.events(run.stages))
        episodes = _hand_episodes(pairs, stop_stages)
        first = next((i for i, (u, _) in enumerate(pairs) if u != STOP_SYMBOL), None)
        episodes = [e for e in episodes if first is not None and e > first]
        if not episodes:
            continue
        closest = _closest_forward(run.stages[: episodes[0]])
        if closest is not None:
            found.append(closest)
    return found


def _closest_forward(stages: Sequence) -> int | None:
    """The largest raw reading (counts) of the two front sensors at a stage
    driving forward (both wheels ahead), None if none drove forward."""
    return max(
        (
            max(stage.proximity[i] for i in FRONT_SENSORS)
            for stage in stages
            if is_forward(stage.action)
        ),
        default=None,
    )


def slip_limit(
    recordings: Sequence[Recording], discretizer: Discretizer, calibration: Calibration
) -> int | None:
    """How far a skill's demonstrations let an object they pushed slip off
    to one side: the largest reading of the 45 deg sensors
    (:data:`~khepera.app.control._events.SLIP_SENSORS`) at a stage driving
    forward (both wheels ahead) with a front sensor close, plus the noise's
    margin (raw counts; rule ``keep-ahead``); None for a skill whose
    demonstrations never push."""
    slipped = [
        max(stage.proximity[i] for i in SLIP_SENSORS)
        for run in recordings
        for stage in run.stages
        if is_forward(stage.action)
        and max(discretizer.level(stage.proximity[i]) for i in FRONT_SENSORS) >= CLOSE_LEVEL
    ]
    if not slipped:
        return None
    widest = max(slipped)
    return calibration.beyond(widest)


def longest_span(sequences: Sequence[Sequence[str]]) -> int | None:
    """The most moving stages any of a skill's demonstrations (events,
    idle-trimmed) drove: how long the skill can take when put down where
    its demonstrations began (rule ``own-span``); None without any."""
    spans = [sum(u != STOP_SYMBOL for u, _ in pairs_of(seq)) for seq in sequences]
    return max(spans) if spans else None


def forward_readings(recordings: Sequence[Recording]) -> list[int]:
    """For each demonstration: the largest raw reading of the two front
    sensors at a stage driving forward (both wheels ahead): how close the
    person ever drove up to something ahead ([] for none that drove forward)."""
    closest = (_closest_forward(run.stages) for run in recordings)
    return [c for c in closest if c is not None]


def forward_limits(
    demonstrations: Mapping, skills: Sequence[str], plans: Mapping, calibration: Calibration
) -> dict[str, int]:
    """Per skill that never waits for the hands (no plan in ``plans``): the
    largest raw front reading (counts) at which any of its demonstrations
    drove forward, plus the noise's margin (rule ``turn-away``). A skill
    with hands approaches what it stops at (rule ``no-closer``), and one
    without demonstrations driving forward gets none."""
    limits = {}
    for skill in skills:
        if plans.get(skill) is not None:
            continue
        found = forward_readings(demonstrations.get(skill) or [])
        if found:
            closest = max(found)
            limits[skill] = calibration.beyond(closest)
    return limits


def side_limits(
    demonstrations: Mapping,
    skills: Sequence[str],
    discretizer: Discretizer,
    calibration: Calibration,
) -> dict[str, int]:
    """Per skill: the largest raw side reading (counts; sensors 0, 1 left and
    4, 5 right, :data:`~khepera.app.control._events.LEFT_SIDE` and
    ``RIGHT_SIDE``) at which any of its demonstrations drove the forward key
    (both wheels ahead at one speed) with nothing close ahead, plus the
    noise's margin: how close to a wall beside it the person still drove
    straight on (rule ``keep-clear`` acts only beyond it). A push is left
    out: the side sensors see the pushed object there, no wall (the
    casual teacher's set 96: one skill's demonstrations drove the forward
    key at side readings up to 741 counts, 200 with nothing close ahead).
    A skill whose demonstrations never drive the forward key so gets none."""
    limits = {}
    for skill in skills:
        closest = max(
            (
                max(stage.proximity[i] for i in LEFT_SIDE + RIGHT_SIDE)
                for run in demonstrations.get(skill) or []
                for stage in run.stages
                if tuple(stage.action) == FORWARD_KEY
                and max(discretizer.level(stage.proximity[i]) for i in FRONT_SENSORS) < CLOSE_LEVEL
            ),
            default=None,
        )
        if closest is not None:
            limits[skill] = calibration.beyond(closest)
    return limits


def _majority(counts: dict, total: int):
    """The most frequent key if it holds more than half of ``total``, else None."""
    if not counts:
        return None
    best = max(counts, key=lambda a: (counts[a], a))
    return best if counts[best] * 2 > total else None


def skill_plan(
    sequences: Sequence[Sequence[str]], stop_stages: int = HAND_STOP_STAGES
) -> SkillPlan | None:
    """What a skill's demonstrations do after the person's hands have come
    and gone (the last hand episode of each demonstration, trimmed and
    collapsed as the libraries see them), as medians over the
    demonstrations that have one (:class:`SkillPlan`). None for a skill
    without hands."""
    moving: list[int] = []
    forward: list[int] = []
    turn: list[int] = []
    after: dict[tuple[int, int], int] = {}
    way: dict[tuple[int, int], int] = {}
    for events in sequences:
        pairs = pairs_of(events)
        episodes = _hand_episodes(pairs, stop_stages)
        if not episodes:
            continue
        after_hand = [(pair_of(u), y) for u, y in pairs[episodes[-1] :]]
        acts = [a for a, _ in after_hand if a != STOP]
        moving.append(len(acts))
        forward.append(sum(pushing(a, y) for a, y in after_hand))
        spins = next((i for i, a in enumerate(acts) if not is_spin(a)), len(acts))
        turn.append(spins)
        if spins:
            way[acts[0]] = way.get(acts[0], 0) + 1
        last_forward = max((i for i, a in enumerate(acts) if is_forward(a)), default=None)
        if last_forward is not None and last_forward + 1 < len(acts):
            nxt = acts[last_forward + 1]
            after[nxt] = after.get(nxt, 0) + 1
    if not moving:
        return None
    # The turn's way round only if the demonstrations agree on it (more
    # than half one way); else the library's first spin chooses.
    after_forward = (
        max(after, key=lambda a: (after[a], a))
        if after and sum(after.values()) * 2 > len(moving)
        else None
    )
    return SkillPlan(
        moving=int(statistics.median(moving)),
        forward=int(statistics.median(forward)),
        turn=int(statistics.median(turn)),
        turn_way=_majority(way, len(turn)),
        after_forward=after_forward,
        demonstrations=len(moving),
    )


def handovers(
    task_runs: Sequence[Recording],
    skills: Sequence[str],
    discretizer: Discretizer,
    stop_stages: int = HAND_STOP_STAGES,
) -> dict:
    """Where, in the whole-task demonstrations, the next skill begins after
    a skill's hand episode: ``{skill: moving stages}`` after the hands until
    a mark of another skill appears (the median over the hand episodes of
    every run). A skill's turn-around after its hands is often marked as its own, what
    follows as the next skill's, whose library learned far more of that
    driving."""
    found: dict = {}
    for run in task_runs:
        pairs = pairs_of(discretizer.events(run.stages))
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
            if (
                mark in skills
                and mark not in (order[-1:] or [])
                and not (len(stage.marks) > 1 and order and order[-1] in stage.marks)
            ):
                order.append(mark)
    return order


def successors(task_runs: Sequence[Recording], skills: Sequence[str]) -> dict:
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


def task_order(task_runs: Sequence[Recording], skills: Sequence[str]) -> list:
    """The order in which the whole-task demonstrations show the skills
    (their stages' marks, as :func:`successors` reads them): e.g.
    ``["a", "b", "a", "c"]``, the longest run's
    order where runs disagree (ties: the first). [] without task runs."""
    best: list = []
    for run in task_runs:
        order = _skill_order(run, skills)
        if len(order) > len(best):
            best = order
    return best


def _phase_starts(run, order) -> list[int]:
    """The stage at which each phase of ``order`` begins in one run: where
    its skill's mark appears (marked, and not at the stage before), after
    the previous phase's."""
    starts: list[int] = []
    before: frozenset = frozenset()
    for k, stage in enumerate(run.stages):
        i = len(starts)
        if i < len(order) and order[i] in stage.marks and (i == 0 or order[i] not in before):
            starts.append(k)
        before = stage.marks
    return starts


def phase_durations(
    task_runs: Sequence[Recording], skills: Sequence[str], discretizer: Discretizer
) -> list:
    """How long each phase of :func:`task_order` lasted in the whole-task
    demonstrations: moving stages from the first stage marked with the
    phase's skill (the first after the previous phase's) to the first
    marked with the next phase's skill (the last phase: to the run's end);
    medians over the runs in which every phase was found (None for a phase
    never found). [] without runs."""
    order = task_order(task_runs, skills)
    found: list[list[int]] = [[] for _ in order]
    for run in task_runs:
        starts = _phase_starts(run, order)
        if len(starts) != len(order):
            continue
        events = discretizer.events(run.stages)
        moving = [events[2 * k] != STOP_SYMBOL for k in range(len(run.stages))]
        ends = starts[1:] + [len(run.stages)]
        for i, (a, b) in enumerate(zip(starts, ends)):
            found[i].append(sum(moving[a:b]))
    return [int(statistics.median(v)) if v else None for v in found]


def _approach_moving(pairs, stop_stages: int) -> int | None:
    """Moving stages of (u, y) pairs before their first hand episode (None
    without one)."""
    episodes = _hand_episodes(pairs, stop_stages)
    if not episodes:
        return None
    return sum(u != STOP_SYMBOL for u, _ in pairs[: episodes[0]])


def phase_leads(
    task_runs: Sequence[Recording],
    demonstrations: Mapping,
    skills: Sequence[str],
    discretizer: Discretizer,
    stop_stages: int = HAND_STOP_STAGES,
) -> list:
    """How far before its mark in the whole-task runs each phase's skill was
    already driving in its own demonstrations (moving stages, one per
    phase of :func:`task_order`): the shortest approach to the hands among
    the skill's demonstrations (idle-trimmed) less the phase's own approach
    in the whole-task runs (its mark to its hands; the median over the
    runs), at least 0; 0 for a skill without hands (nothing anchors its
    demonstrations to the task's) and where a run shows no such phase.
    Over that stretch both the phase before and this one know the way
    (rule ``overlap``)."""
    order = task_order(task_runs, skills)
    own: list[list[int]] = [[] for _ in order]
    for run in task_runs:
        starts = _phase_starts(run, order)
        if len(starts) != len(order):
            continue
        pairs = pairs_of(discretizer.events(run.stages))
        for i, (a, b) in enumerate(zip(starts, starts[1:] + [len(pairs)])):
            found = _approach_moving(pairs[a:b], stop_stages)
            if found is not None:
                own[i].append(found)
    leads = []
    for skill, counts in zip(order, own):
        approaches = [
            found
            for run in demonstrations.get(skill) or []
            if (
                found := _approach_moving(
                    pairs_of(trim_idle(discretizer.events(run.stages))), stop_stages
                )
            )
            is not None
        ]
        if not counts or not approaches:
            leads.append(0)
            continue
        leads.append(max(0, min(approaches) - int(statistics.median(counts))))
    return leads


def _skill_sequences(model, demonstrations, calibration: Calibration):
    """Per skill: its plan (with ``stop_reading``), its demonstrations
    idle-trimmed, and those with their waits collapsed (what its library
    learns), hand episodes as long as ``calibration`` says. ModelError for a
    skill none of whose demonstrations moves."""
    hand_stop = calibration.hand_stop_stages
    plans, trimmed_of, demos = {}, {}, {}
    for skill in model.skills:
        runs = demonstrations.get(skill) or []
        trimmed = trimmed_of[skill] = [
            drop_undone(trim_idle(model.discretizer.events(r.stages))) for r in runs
        ]
        # The plan counts real stages (a hand episode's length), as the
        # driver does at run time: before the waits are collapsed.
        plans[skill] = skill_plan([seq for seq in trimmed if seq], hand_stop)
        stops = approach_stop_readings(runs, model.discretizer, hand_stop)
        plan = plans[skill]
        if plan is not None and stops:
            # How close the demonstrations came before they stopped for the
            # hands: the farthest of them, less the readings' noise.
            farthest = min(stops)
            plans[skill] = dataclasses.replace(
                plan, stop_reading=int(farthest - calibration.margin(farthest))
            )
        ahead = approach_forward_readings(runs, model.discretizer, hand_stop)
        planned = plans[skill]
        if planned is not None and ahead:
            # The closest any demonstration drove up before the hands, plus
            # the readings' noise (rule no-closer).
            closest = max(ahead)
            plans[skill] = dataclasses.replace(planned, approach_limit=calibration.beyond(closest))
        sequences = [seq for seq in (collapse_waits(seq) for seq in trimmed) if seq]
        if not sequences:
            raise ModelError(
                f"no demonstration of {skill!r} moves the robot; nothing to "
                f"learn a controller from."
            )
        demos[skill] = sequences
    return plans, trimmed_of, demos


def _spans_and_slips(model, demonstrations, trimmed_of, calibration: Calibration) -> dict:
    """The task plan's ``spans`` (:func:`longest_span`) and ``slip_limits``
    (:func:`slip_limit`), for the skills that have them."""
    spans, slips = {}, {}
    for skill in model.skills:
        span = longest_span([seq for seq in trimmed_of[skill] if seq])
        if span is not None:
            spans[skill] = span
        limit = slip_limit(demonstrations.get(skill) or [], model.discretizer, calibration)
        if limit is not None:
            slips[skill] = limit
    return {"spans": spans, "slip_limits": slips}


def add_control_libraries(
    model: RecognitionModel, demonstrations: Mapping, passes: int | None = None
) -> None:
    """Train the control libraries and put them in ``model`` (in place) as
    the recognizer :data:`CONTROL_METHOD`: one PSL library per skill on that
    skill's idle-trimmed demonstrations, inside a Bayes filter with the
    model's chosen parameters (its gate), and the plans and the calibration
    (the readings' noise and the stop rules' stage counts,
    :func:`khepera.app.calibration.calibrate`, from every recording's raw
    readings) in ``model.training["control"]``. ``demonstrations``:
    ``{skill: [Recording]}`` as for training; recordings of no skill are
    ignored."""
    from psl.recognizers import BayesFilterComparison

    calibration = calibrate(
        runs_of([r for runs in demonstrations.values() for r in runs or []]),
        (HAND_STOP_STAGES, SETTLE_STAGES, DEADLOCK_STAGES),
    )
    hand_stop = calibration.hand_stop_stages
    plans, trimmed_of, demos = _skill_sequences(model, demonstrations, calibration)
    # The "bayes" method's recognizer is the Bayes filter.
    bayes = cast("BayesFilterComparison | None", model.recognizers.get("bayes"))
    parameters = (
        {"switch_probability": bayes.switch_probability, "tempering": bayes.tempering}
        if bayes is not None
        else {}
    )
    libraries = {
        skill: train_until_settled(sequences, passes) for skill, sequences in demos.items()
    }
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
        parts = [
            seq
            for seq in (collapse_waits(before_hands(s, hand_stop)) for s in trimmed_of[skill])
            if seq
        ]
        if parts:
            approach[skill] = train_until_settled(parts, passes).to_dict()
    model.__dict__.pop("_approach_cache", None)  # rebuilt from these by controller_for
    task_runs = demonstrations.get(None) or []
    forward = forward_limits(demonstrations, model.skills, plans, calibration)
    task = TaskPlan(
        plans={skill: plan for skill, plan in plans.items() if plan is not None},
        **_spans_and_slips(model, demonstrations, trimmed_of, calibration),
        successors=successors(task_runs, model.skills),
        order=tuple(task_order(task_runs, model.skills)),
        durations=tuple(phase_durations(task_runs, model.skills, model.discretizer)),
        handovers=handovers(task_runs, model.skills, model.discretizer, hand_stop),
        leads=tuple(
            phase_leads(task_runs, demonstrations, model.skills, model.discretizer, hand_stop)
        ),
        forward_limits=forward,
        side_limits=side_limits(demonstrations, model.skills, model.discretizer, calibration),
        spin_limits=spin_limits(demonstrations, model.skills, plans, forward),
        spin_holds=spin_holds(demonstrations, model.skills, plans, forward),
        rest_spins=rest_spins(demonstrations, model.skills, plans, forward, model.discretizer),
        goal_sides=goal_sides_of(demonstrations, model.skills, model.discretizer),
        end_cues=end_cues(demonstrations, model.skills, model.discretizer),
    )
    model.training["control"] = {
        "approach": approach,
        **task.to_dict(),
        "calibration": calibration.to_dict(),
    }
