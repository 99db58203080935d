"""The driver: Algorithm 2 over one or more frozen libraries, with the rules.

After each stage :meth:`LibraryDriver.push` feeds every library's tracker
(so a library that starts driving already knows the recent history) and
follows what the rules need to know (how long the robot has stood still,
whether its view changed, the hand episodes and what came after them);
:meth:`LibraryDriver.predict` asks the driving skill's library for the next
action and walks the action rules (:data:`~khepera.app.control.rules.ACTION_RULES`)
in their listed order. All mutable state is one
:class:`~khepera.app.control.state.DriverState`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

from khepera.errors import ModelError
from khepera.events import Discretizer, is_action
from khepera.stage import Stage

from ._events import (
    FLICKER_STEPS,
    STOP,
    STOP_SYMBOL,
    is_spin,
    level_steps,
    nearest,
    pushing,
)
from .library import ControlLibrary
from .noise import UNCALIBRATED, ReadingNoise
from .plans import NO_LIMITS, SkillLimits, plans_of
from .rejudge import NAME as REJUDGE_STOP
from .decision import Decision
from .rules import ACTION_RULES, RULE_NAMES
from .state import DriverState
from .endcue import follow as follow_cue
from .training import DEADLOCK_STAGES, HAND_STOP_STAGES, SETTLE_STAGES, known_observations

if TYPE_CHECKING:
    from khepera.app.calibration import Calibration

#: The name prefix of a skill's approach library inside the driver.
_APPROACH = "approach:"
#: Events of history kept per library for the deadlock's look back.
_KEPT_EVENTS = 400


class LibraryDriver:
    """Algorithm 2 over ``libraries`` (name -> frozen PSL library) with the
    rules of ``rules`` (names, default all; see
    :mod:`khepera.app.control.rules`). ``collapse_waits``: the libraries
    were trained with their waits collapsed (the control libraries), so a
    wait is one stage here too. ``plans``: skill -> plan after the hands.
    ``keep_clear``: the wall rule may act (the control libraries only).
    ``approach``: skill -> its approach library. ``noise``: the raw
    readings' noise (what counts as "moved"; the model's calibration, with
    the rule ``robot-noise``); its calibration's stage counts are the hand
    stop's and the settle wait's (without one, :data:`HAND_STOP_STAGES` and
    :data:`SETTLE_STAGES`). ``limits``: per skill, how far its
    demonstrations went (:class:`~khepera.app.control.plans.SkillLimits`:
    rules ``keep-ahead``, ``turn-away``, ``keep-clear``)."""

    def __init__(
        self,
        libraries: Mapping[str, ControlLibrary],
        discretizer: Discretizer,
        deadlock_stages: int = DEADLOCK_STAGES,
        collapse_waits: bool = False,
        plans: Mapping | None = None,
        keep_clear: bool = False,
        approach: Mapping[str, ControlLibrary] | None = None,
        *,
        rules: Iterable[str] = RULE_NAMES,
        noise: ReadingNoise = UNCALIBRATED,
        limits: SkillLimits = NO_LIMITS,
    ):
        if not libraries:
            raise ModelError("a controller needs at least one library.")
        self.rules = frozenset(rules)
        self.names = tuple(libraries)
        if "approach" not in self.rules:
            approach = {}
        #: skill -> its approach library's name: drives the skill until the
        #: hands it waits for have acted. Its tracker takes every event too,
        #: but it is no evidence for the gate.
        self.approach = {
            skill: _APPROACH + skill for skill in (approach or {}) if skill in libraries
        }
        libraries = dict(libraries)
        libraries.update(
            {
                _APPROACH + skill: lib
                for skill, lib in (approach or {}).items()
                if skill in self.approach
            }
        )
        self.libraries = dict(libraries)
        self.trackers = {name: lib.tracker() for name, lib in libraries.items()}
        self._frequent: dict = {}
        self.known = {name: known_observations(lib) for name, lib in libraries.items()}
        self._nearest_cache: dict = {name: {} for name in libraries}
        self.discretizer = discretizer
        self.deadlock_stages = int(deadlock_stages)
        self.collapse_waits = bool(collapse_waits)
        self.plans = plans_of(plans)
        self.keep_clear = bool(keep_clear)
        #: Per skill, how far its demonstrations went (the limit rules').
        self.limits = limits
        calibration = noise.calibration
        self.hand_stop_stages = (
            calibration.hand_stop_stages if calibration is not None else HAND_STOP_STAGES
        )
        self.settle_stages = calibration.settle_stages if calibration is not None else SETTLE_STAGES
        if "robot-noise" not in self.rules and noise.robot_noise:
            noise = ReadingNoise(calibration, robot_noise=False)
        self.noise = noise
        #: A stop's changes before the robot's own noise is measured are
        #: judged again with it (rule ``rejudge-stop``, :mod:`.rejudge`).
        self.rejudge_stop = (
            REJUDGE_STOP in self.rules and calibration is not None and noise.robot_noise
        )
        #: Settle and deadlock see a change by the raw readings (rule
        #: ``raw-changes``), with the control libraries.
        self.raw_changes = "raw-changes" in self.rules and self.collapse_waits
        #: ``keep-ahead``'s moves are kept from the libraries (rule ``slip-unseen``).
        self.slip_unseen = "slip-unseen" in self.rules
        #: ``keep-clear``'s moves too (rule ``clear-unseen``).
        self.clear_unseen = "clear-unseen" in self.rules
        self.walk = tuple(
            r.apply
            for r in ACTION_RULES
            # (every action rule has its function)
            if r.apply is not None
            and r.name in self.rules
            and (r.name != "keep-clear" or self.keep_clear)
        )
        self.state = DriverState()
        self.reset()

    def reset(self) -> None:
        for tracker in self.trackers.values():
            tracker.reset()
        self.state = DriverState(
            events={name: [] for name in self.libraries},
            wait_began={name: 0 for name in self.libraries},
            still_noise=self.noise.still(),
        )

    def moved(self, a: tuple, b: tuple) -> bool:
        """Some raw reading of ``a`` differs from ``b``'s by more than the
        noise (:meth:`ReadingNoise.moved`, with the robot's own estimate so
        far); without any estimate yet, more than a flicker of the levels (a
        single reading: any level step)."""
        found = self.noise.moved(a, b, self.state.still_noise.noise)
        if found is not None:
            return found
        steps = sum(
            abs(self.discretizer.level(p) - self.discretizer.level(q)) for p, q in zip(a, b)
        )
        return steps > (FLICKER_STEPS if len(a) > 1 else 0)

    # -- what controllers and displays read
    @property
    def calibration(self) -> Calibration | None:
        """The model's estimates (:class:`khepera.app.calibration.Calibration`),
        or None for a model without them."""
        return self.noise.calibration

    @property
    def fallbacks(self) -> int:
        return self.state.fallbacks

    @property
    def deadlocks(self) -> int:
        return self.state.deadlocks

    @property
    def stages(self) -> int:
        return self.state.stages

    @property
    def hand_episodes(self) -> int:
        return self.state.hand_episodes

    @property
    def hand_owner(self) -> str | None:
        return self.state.hand_owner

    @property
    def in_deadlock(self) -> bool:
        return self.state.in_deadlock

    @property
    def nothing_to_predict(self) -> bool:
        return self.state.nothing_to_predict

    # -- one stage in
    def _seen_by(self, name: str, y: str) -> str:
        """What library ``name`` is told the robot sees: ``y``, or (rule
        ``nearest-observation``) the nearest observation it knows."""
        known = self.known[name]
        if "nearest-observation" in self.rules and known and y not in known:
            self.state.substitutions += 1
            return nearest(y, known, self._nearest_cache[name])
        return y

    def _feed_trackers(self, u: str, y: str) -> None:
        """Every library's tracker takes the stage (the idle start and a wait
        that goes on excepted)."""
        s = self.state
        idle = not s.moved and "idle-start" in self.rules
        for name, tracker in self.trackers.items():
            seen = self._seen_by(name, y)
            events = s.events[name]
            if (
                self.collapse_waits
                and u == STOP_SYMBOL
                and len(events) >= 2
                and events[-2] == STOP_SYMBOL
                and events[-1] == seen
            ):
                continue  # the same wait goes on: nothing new for this library
            if idle:
                # The idle start is no part of any skill: the history is its
                # last stage only (stopped, what the robot sees now), as the
                # libraries' demonstrations begin (:func:`trim_idle`).
                tracker.reset()
                events.clear()
            tracker.push(u)
            events.append(u)
            tracker.push(seen)
            events.append(seen)
            if len(events) > 2 * _KEPT_EVENTS:
                del events[:-_KEPT_EVENTS]

    def _follow_hands(self, action: tuple, y: str, readings: tuple) -> None:
        """Hand episodes: the robot stopped the hand stop's stages or more
        while a raw reading moved by more than the noise, then driving on;
        and how far it has moved, pushed and turned since."""
        s = self.state
        if action == STOP:
            if (
                self.rejudge_stop
                and s.stop_run
                and (s.still_noise.noise is None or s.pending_stop.readings)
            ):
                s.pending_stop.keep(readings)  # until the robot's noise is measured
            if s.stop_run == 1:
                # The stop's first reading was taken while the wheels came
                # to rest (noise-free, it differs from the next by up to 23
                # counts): the second is the still robot's view.
                s.stop_readings = readings
            elif s.pending_stop.readings and s.still_noise.noise is not None:
                s.stop_changed, s.stop_readings = s.pending_stop.settle(
                    (s.stop_changed, s.stop_readings), self.moved
                )
            elif s.stop_run and self.moved(readings, s.stop_readings):
                s.stop_changed, s.stop_readings = True, readings
            if not s.stop_run:
                s.stop_readings = readings
                s.pending_way = None
            s.stop_run += 1
            return
        if s.stop_run >= self.hand_stop_stages and s.stop_changed:
            # The person's hands came and went while the robot waited: what
            # follows is the plan of the skill that waited.
            s.hand_episodes += 1
            s.hand_owner = s.driving_now
            s.turn_way = s.pending_way
            s.after_hand_moving = s.after_hand_forward = s.after_hand_turn = 0
            s.turning_after_hand = True
        s.stop_run, s.stop_changed = 0, False
        s.pending_stop.clear()
        s.after_hand_moving += 1
        s.after_hand_forward += pushing(action, y)
        if s.turning_after_hand:
            if is_spin(action):
                s.after_hand_turn += 1
            else:
                s.turning_after_hand = False

    def _follow_stillness(self, stopped: bool, y: str, readings: tuple) -> None:
        """When the still robot's view last changed (rule ``settle``) and how
        long it has stood with one view (rule ``deadlock``)."""
        s = self.state
        at_rest = stopped and s.stop_run == 2  # the stop's first reading at rest
        if at_rest and self.noise.calibration is not None:
            s.scene_from = s.still_readings = readings
        elif (
            stopped
            and s.was_stopped
            and s.observation is not None
            and self._changed(y, s.observation, readings, s.scene_from)
        ):
            s.changed_at = s.stages  # the scene changed around the still robot
            s.scene_from = readings
        if stopped and not s.was_stopped:
            s.scene_from = readings
        s.was_stopped = stopped
        if stopped and s.still and not self._changed(y, s.still_from, readings, s.still_readings):
            s.still += 1
        elif stopped:
            # A stop begins, or something really changed (a hand came, a
            # object was set down): the wait starts over.
            s.still, s.still_from, s.still_readings = 1, y, readings
            s.wait_began = {name: len(events) for name, events in s.events.items()}
        else:
            s.still = 0

    def push(self, last: Stage) -> tuple[str, str]:
        """Feed one stage to every tracker and to what the rules follow;
        returns the stage's (u, y) symbols."""
        s = self.state
        u, y = self.discretizer.stage_events(last)
        s.repeated_wait = u == STOP_SYMBOL and s.last_stage == (u, y)
        s.last_stage = (u, y)
        if s.unseen_next:
            # A correction of keep-ahead's is no part of the skill (rule
            # ``slip-unseen``): as training drops a slip and its correction
            # (:func:`~khepera.app.control.training.drop_undone`), the
            # libraries go on from the history before it.
            s.unseen_next = False
            s.unseen += 1
        else:
            self._feed_trackers(u, y)
        action, readings = tuple(last.action), tuple(last.proximity)
        self._follow_spins(action)
        s.still_noise.push(action, readings)
        self._follow_hands(action, y, readings)
        s.pushed_last = pushing(action, y)
        s.readings = readings
        self._follow_stillness(action == STOP, y, readings)
        follow_cue(self, action, y)
        if s.in_deadlock and level_steps(y, s.deadlock_from) > FLICKER_STEPS:
            s.in_deadlock = False  # the way out changed what the robot sees
        s.observation = y
        return u, y

    def _follow_spins(self, action: tuple) -> None:
        """The run of one spin the robot is turning (rules ``spin-cap``, ``spin-hold``)."""
        s = self.state
        if not is_spin(action):
            s.spin_pair, s.spin_run = None, 0
        elif action == s.spin_pair:
            s.spin_run += 1
        else:
            s.spin_pair, s.spin_run = (int(action[0]), int(action[1])), 1
            s.spins_begun += 1

    def _changed(self, y: str, y_before: str, readings: tuple, before: tuple) -> bool:
        """What the still robot sees changed since (``y_before``, ``before``):
        with rule ``raw-changes``, a raw reading moved by more than the noise
        can (two readings at a threshold flicker their levels with nothing
        moving); else more than a flicker of the levels."""
        if self.raw_changes and before:
            return self.moved(readings, before)
        return level_steps(y, y_before) > FLICKER_STEPS

    # -- one action out
    def library_for(self, name: str) -> str:
        """The library that drives skill ``name`` now: its approach library
        until the hands it waits for have acted (rule ``approach``), then its own."""
        approach = self.approach.get(name)
        if approach is not None and self.state.hand_owner != name:
            return approach
        return name

    def _algorithm_2(self, name: str, u: str) -> tuple[str, bool]:
        """Library ``name``'s prediction (the head of the longest match), or,
        if it has none, its most probable action, else ``u``; and whether
        it was a fallback."""
        tracker = self.trackers[self.library_for(name)]
        predicted = tracker.predict()
        self.state.nothing_to_predict = False
        if predicted is not None and is_action(predicted):
            return predicted, False
        actions = {e: p for e, p in tracker.predict_proba().items() if is_action(e)}
        self.state.nothing_to_predict = not actions
        return (max(actions, key=lambda e: (actions[e], e)) if actions else u), True

    def predict(self, name: str, u: str) -> tuple[int, int]:
        """The next action for skill ``name`` (after :meth:`push`; ``u`` is
        the last stage's action symbol): Algorithm 2, then the action rules."""
        s = self.state
        s.driving_now = name
        if name != s.spin_skill:
            s.spin_skill, s.spins_begun = name, 0  # spins count from the take-over
        predicted, fallback = self._algorithm_2(name, u)
        d = Decision(
            name,
            predicted,
            self.discretizer.actions.pair(predicted),
            self.discretizer.actions,
            fallback=fallback,
        )
        for apply in self.walk:
            apply(self, d)
        if d.fallback:
            s.fallbacks += 1
        s.unseen_next = (d.kept_ahead and self.slip_unseen) or (d.kept_clear and self.clear_unseen)
        if d.pair != STOP:
            s.moved = True
        s.stages += 1
        s.last_symbol, s.last_pair = d.predicted, d.pair
        return d.pair

    # -- the moving action for a deadlock or an idle start
    def _longest_supported(self, name: str) -> str | None:
        """How the demonstrations ended a wait like this one: the history as
        if the wait had just begun (a run of stops holds no information, and
        PSL's hypotheses do not span one), then the moving action with the
        longest matching hypothesis (Algorithm 3's b(i) for each candidate
        head), most confident on ties."""
        tracker = self.libraries[name].tracker()
        events = self.state.events[name]
        began = min(self.state.wait_began.get(name, len(events)), len(events))
        for event in events[max(0, began - _KEPT_EVENTS) : began]:
            tracker.push(event)
        supported = []
        for symbol in self.discretizer.actions.symbols:
            if self.discretizer.actions.pair(symbol) == STOP:
                continue
            hypothesis = tracker.best_correct(symbol)
            if hypothesis is not None:
                supported.append(
                    ((hypothesis.length, hypothesis.confidence, hypothesis.hits), symbol)
                )
        return max(supported)[1] if supported else None

    def _best_moving(self, proba: dict) -> str | None:
        moving = {
            e: p
            for e, p in proba.items()
            if is_action(e) and self.discretizer.actions.pair(e) != STOP
        }
        return max(moving, key=lambda e: (moving[e], e)) if moving else None

    def moving_choice(self, name: str) -> str | None:
        """A moving action for a deadlock: :meth:`_longest_supported`; else the
        most probable moving action of library ``name``'s predictive
        distribution given the history; else given the last observation
        alone; else the same from the other libraries; else the library's
        most frequent moving action."""
        found = self._longest_supported(name)
        if found is not None:
            return found
        order = (name,) + tuple(n for n in self.names if n != name)
        for ask in (
            lambda n: self._best_moving(self.trackers[n].predict_proba()),
            lambda n: self._best_moving(self._short_proba(n)),
            self._frequent_moving,
        ):
            for candidate in order:
                found = ask(candidate)
                if found is not None:
                    return found
        return None

    def _short_proba(self, name: str) -> dict:
        """Library ``name``'s prediction from the last observation alone."""
        if self.state.observation is None:
            return {}
        tracker = self.libraries[name].tracker()
        known = self.known[name]
        y = self.state.observation
        if "nearest-observation" in self.rules and known and y not in known:
            y = nearest(y, known, self._nearest_cache[name])
        tracker.push(y)
        return tracker.predict_proba()

    def frequent_spin(self, name: str) -> tuple[int, int]:
        """The spin library ``name`` predicts most often (its hypotheses'
        hits), for a turn whose way round nothing else chooses."""
        counts: dict = {}
        for hypothesis in self.libraries[name]:
            head = hypothesis.head
            if is_action(head) and is_spin(self.discretizer.actions.pair(head)):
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
