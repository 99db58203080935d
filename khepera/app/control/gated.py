"""The controllers over the driver: one library (flat PSL, or one skill's),
and the gated controller, in which the gate's lambdas (or an oracle) choose
which skill's library drives, through the task's phases
(:mod:`khepera.app.control.phases`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, cast

from khepera.errors import ModelError
from khepera.events import Discretizer
from khepera.stage import Stage

from ._events import STOP
from .driver import DEADLOCK_STAGES, ControlLibrary, LibraryDriver
from .noise import UNCALIBRATED, ReadingNoise
from .phases import NEXT, WINDOW, phase_state, step, window
from .plans import NO_LIMITS, SkillLimits
from .rules import RULE_NAMES

if TYPE_CHECKING:
    from psl.recognizers import BayesFilterComparison

#: A gated switch needs the new skill's lambda ahead of the driving one's by
#: this much (lambdas sum to 1).
SWITCH_MARGIN = 0.2
#: ... for this many stages in a row (a minimum dwell of the lead).
SWITCH_DWELL = 1


class _DrivenByLibraries:
    """What a controller over a :class:`LibraryDriver` (``self.driver``)
    reports: its counters, and whether the last prediction found nothing."""

    driver: LibraryDriver

    @property
    def nothing_to_predict(self) -> bool:
        """True when the last prediction found no action in the library."""
        return self.driver.state.nothing_to_predict

    @property
    def fallbacks(self) -> int:
        return self.driver.state.fallbacks

    @property
    def deadlocks(self) -> int:
        return self.driver.state.deadlocks

    @property
    def stages(self) -> int:
        return self.driver.state.stages

    @property
    def last_symbol(self) -> str | None:
        return self.driver.state.last_symbol

    def marks(self) -> frozenset[str]:
        return frozenset()


class PSLController(_DrivenByLibraries):
    """Drive with one PSL library (``psl.PSL``) and the discretizer it was
    trained with: ``kind`` "flat" (the library of everything) or "skill"."""

    def __init__(
        self,
        library: ControlLibrary,
        discretizer: Discretizer,
        *,
        name: str = "flat",
        deadlock_stages: int = DEADLOCK_STAGES,
        collapse_waits: bool = False,
        plans: Mapping | None = None,
        keep_clear: bool = False,
        approach: Mapping[str, ControlLibrary] | None = None,
        rules: Iterable[str] = RULE_NAMES,
        noise: ReadingNoise = UNCALIBRATED,
        limits: SkillLimits = NO_LIMITS,
    ):
        self.driver = LibraryDriver(
            {name: library},
            discretizer,
            deadlock_stages,
            collapse_waits,
            plans,
            keep_clear,
            approach,
            rules=rules,
            noise=noise,
            limits=limits,
        )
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
        return {
            "kind": self.kind,
            "driving": self.driving,
            "lambdas": {},
            "fallbacks": self.fallbacks,
            "deadlocks": self.deadlocks,
            "in_deadlock": self.driver.state.in_deadlock,
            "stages": self.stages,
            "switches": 0,
        }


class GatedController(_DrivenByLibraries):
    """One library per skill; the gate's lambdas (or an oracle) choose which
    drives.

    Args:
        libraries: skill -> frozen PSL library (the skill's demonstrations).
        discretizer: the model's.
        gate: a recognizer with ``update_one(event)``, ``lambdas()`` and
            ``reset()`` over the same skills (the Bayes filter); used when
            ``oracle`` is None.
        oracle: zero-argument callable returning the skill that should drive
            now (ground truth); replaces the gate.
        order, durations: the task's phases and their demonstrated moving
            stages (rule ``phases``); ``leads``: per phase, how far before
            its mark its skill's own demonstrations drove (rule
            ``overlap``); ``spans``: per skill, the most moving stages its
            own demonstrations drove (rule ``own-span``); ``start``: the
            phase to start in.
        rules: the rules in force (names).
        limits: per skill, how far its demonstrations went
            (:class:`~khepera.app.control.plans.SkillLimits`).
    """

    def __init__(
        self,
        libraries: Mapping[str, ControlLibrary],
        discretizer: Discretizer,
        *,
        gate: BayesFilterComparison | None = None,
        oracle: Callable[[], str] | None = None,
        switch_margin: float = SWITCH_MARGIN,
        deadlock_stages: int = DEADLOCK_STAGES,
        collapse_waits: bool = False,
        plans: Mapping | None = None,
        successors: Mapping[str, str] | None = None,
        handovers: Mapping[str, int] | None = None,
        order: list | None = None,
        durations: list | None = None,
        leads: list | None = None,
        spans: Mapping[str, int] | None = None,
        start: int | None = None,
        dwell: int | None = None,
        keep_clear: bool = False,
        approach: Mapping[str, ControlLibrary] | None = None,
        rules: Iterable[str] = RULE_NAMES,
        noise: ReadingNoise = UNCALIBRATED,
        limits: SkillLimits = NO_LIMITS,
    ):
        if gate is None and oracle is None:
            raise ModelError("a gated controller needs a recognizer or an oracle.")
        self.rules = frozenset(rules)
        self.driver = LibraryDriver(
            libraries,
            discretizer,
            deadlock_stages,
            collapse_waits,
            plans,
            keep_clear,
            approach,
            rules=self.rules,
            noise=noise,
            limits=limits,
        )
        #: skill -> the skill that follows it in the whole-task demonstrations.
        self.successors = dict(successors or {})
        #: skill -> moving stages after its hands at which the next begins.
        self.handovers = dict(handovers or {})
        #: Skills that are over and may not drive until the next hand episode.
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
        self._set_phases(order, start, durations, leads, spans, dwell)

    def _set_phases(self, order, start, durations, leads, spans, dwell) -> None:
        """The task's phases (rule ``phases``) and what the demonstrations
        show of each (see the class's arguments)."""
        #: The whole-task demonstrations' order of skills, one phase each, or
        #: [] (then the gate chooses among all).
        self.order = (
            [s for s in (order or []) if s in self.skills] if "phases" in self.rules else []
        )
        if self.order and start is not None and not 0 <= int(start) < len(self.order):
            raise ModelError(
                f"the task has phases 0-{len(self.order) - 1} "
                f"({', '.join(self.order)}), not {start!r}."
            )
        #: Moving stages each phase lasted in the whole-task demonstrations.
        self.durations = list(durations or [])
        #: Per phase, moving stages its skill drove before its mark (rule ``overlap``).
        self.leads = list(leads or []) if "overlap" in self.rules else []
        #: skill -> its own demonstrations' longest drive (rule ``own-span``).
        self.spans = dict(spans or {}) if "own-span" in self.rules else {}
        #: Rule ``spot-turn`` (see :meth:`_window_end`).
        self.spot_turn = "spot-turn" in self.rules
        self._start_phase = int(start or 0) if self.order else None
        #: The phase under way (an index into :attr:`order`), or None.
        self.phase: int | None = self._start_phase
        #: Moving stages since the phase began.
        self.phase_moving = 0
        self.dwell = max(1, int(SWITCH_DWELL if dwell is None else dwell))
        self._lead: tuple[str | None, int] = (None, 0)

    # -- the phases
    def _duration(self, phase: int) -> int | None:
        if phase < len(self.durations) and self.durations[phase]:
            return int(self.durations[phase])
        return None

    def _lead_of(self, phase: int) -> int:
        """How far before its mark phase ``phase``'s skill drove in its own
        demonstrations (0: unknown, or rule ``overlap`` off)."""
        return int(self.leads[phase]) if 0 <= phase < len(self.leads) else 0

    def _following(self) -> str | None:
        """The skill of the phase after the one under way, or None (no
        task order, or the last phase)."""
        if self.phase is None or self.phase + 1 >= len(self.order):
            return None
        return self.order[self.phase + 1]

    def phase_state(self) -> str | None:
        """The state of the phase under way (:mod:`~khepera.app.control.phases`),
        None without a task order."""
        if self.phase is None:
            return None
        return phase_state(
            self.driver.plans.get(self.order[self.phase]) is not None,
            self._following() is None,
            self.phase_moving,
            self._duration(self.phase),
            self._lead_of(self.phase + 1),
        )

    def _next_skill(self) -> str | None:
        """The skill of the next phase, if it may take over now (the window)."""
        return self._following() if self.phase_state() == WINDOW else None

    def _allowed(self) -> list[str]:
        """The skills that may drive now: with a task order the phase's
        skill and, once it may take over, the next phase's; else all."""
        if self.phase is None or self.phase >= len(self.order):
            return list(self.skills)
        nxt = self._next_skill()
        return [self.order[self.phase]] + (
            [nxt] if nxt not in (None, self.order[self.phase]) else []
        )

    def _enter(self, skill: str, event: str) -> None:
        """``skill`` drives from now on, because of ``event``; the next phase
        begins when it is the next phase's skill (a transition of the table)."""
        if skill == self._following() and self.phase is not None:
            if step(self.phase_state() or "", event) == NEXT:
                self.phase += 1
                self.phase_moving = 0
        if skill != self.driving:
            self.switches += 1
            self.driving = skill
        self._lead = (None, 0)

    def _window_end(self, phase: int, demonstrated: int) -> float:
        """When phase ``phase`` (``demonstrated`` moving stages in the
        whole-task runs) ends by the clock: the window's end (:func:`window`),
        and (rule ``own-span``), when the next phase's skill waits for no
        hands, not before its skill has driven as long as its longest own
        demonstration: a skill put down farther from its goal than the
        whole-task runs were takes longer, and a next skill without hands
        has no approach library to drive the rest of the way (one with
        hands has, trained from where its own demonstrations began). Rule
        ``spot-turn``: before a next skill that never drove forward in its
        own demonstrations (no forward limit, it turns on the spot) the
        phase ends where the window opens, its demonstrated duration: the
        window and the hold let the gate choose the moment where it sees
        the next skill's ground, and such a skill has none on the way (the
        driving library never does what it does), so waiting only drives
        the robot past the place the whole-task runs left it at."""
        opens, end = window(demonstrated, self._lead_of(phase + 1))
        following = self.order[phase + 1] if phase + 1 < len(self.order) else None
        if following is None or self.driver.plans.get(following) is not None:
            return end
        forward = self.driver.limits.forward
        if self.spot_turn and forward and following not in forward:
            return opens
        return max(end, self.spans.get(self.order[phase], 0))

    # -- the hand-over
    def _over(self, skill: str) -> bool:
        """The driving skill is over (rule ``hand-over``): a skill without a
        push after its hands, with a phase after its own, once its turn
        after them is done (rule ``hand-over-at-turn``); else as far after
        the hands as the whole-task demonstrations hand over to the next
        skill (:func:`handovers`), else when its plan is done."""
        if "hand-over" not in self.rules:
            return False
        d = self.driver
        plan, s = d.plans.get(skill), d.state
        if (
            "hand-over-at-turn" in self.rules
            and self._following() is not None
            and s.hand_owner == skill
            and plan is not None
            and not plan.forward
            and plan.turn
            and s.after_hand_turn >= plan.turn
        ):
            # What such a skill's demonstrations do after the turn is drive
            # off as the next phase's skill does.
            return True
        if skill in self.handovers and s.hand_owner == skill:
            return s.after_hand_moving >= self.handovers[skill]
        return False

    def _hand_over(self) -> None:
        """The driving skill is over: the skill that follows it (the next
        phase's, else its successor in the whole-task runs, else the allowed
        one with the largest lambda) drives."""
        self.done.add(self.driving)
        nxt = self._following() if self.phase is not None else self.successors.get(self.driving)
        if nxt is None or nxt in self.done:
            free = [s for s in self._allowed() if s not in self.done]
            nxt = max(free, key=lambda s: self._lambdas.get(s, 0.0)) if free else None
        if nxt is None:
            return
        ended, owner, phase = self.driving, self.driver.state.hand_owner, self.phase
        self._enter(nxt, "over")
        mark = self.handovers.get(ended)
        after = self.driver.state.after_hand_moving
        if (
            phase is not None
            and self.phase == phase + 1
            and owner == ended
            and mark is not None
            and after < mark
        ):
            # Handed over before the point where the whole-task runs mark the
            # next phase: its demonstrated duration counts from their mark, so
            # its clock starts as far before zero.
            self.phase_moving = after - mark

    def _after_hands(self) -> None:
        """The hands acted: every skill may drive again; hands that came
        while a skill without hands drove were the next phase's."""
        self._episodes_seen = self.driver.state.hand_episodes
        self.done = set()
        following = self._following()
        if (
            self.oracle is None
            and following is not None
            and self.driver.plans.get(self.driving) is None
            and self.driver.plans.get(following) is not None
        ):
            self._enter(following, "hands")
            self.driver.state.hand_owner = self.driving

    # -- one stage
    def _reset(self) -> None:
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
            assert self.phase is not None  # a task order starts in one of its phases
            self.driving = self.order[self.phase]
        self._lead = (None, 0)

    def _update_gate(self, u: str, y: str) -> None:
        if self.gate is None or (self.driver.collapse_waits and self.driver.state.repeated_wait):
            return
        self.gate.update_one(u)
        self.gate.update_one(y)
        self._lambdas = dict(cast("dict[str, float]", self.gate.lambdas()))  # skill -> lambda

    def _choose(self) -> None:
        """The gate's choice among the skills that may drive: the largest
        share of the lambdas, ahead of the driving one's by the margin for
        the dwell; a phase past its window's end (:func:`window`) ends anyway."""
        nxt = self._next_skill()
        demonstrated = self._duration(self.phase) if self.phase is not None else None
        if (
            nxt is not None
            and self.phase is not None
            and demonstrated is not None
            and self.phase_moving >= self._window_end(self.phase, demonstrated)
        ):
            self._enter(nxt, "max-dwell")
            return
        free = [s for s in self._allowed() if s not in self.done] or self._allowed()
        # A skill that is over keeps its lambda in the filter, but no share of
        # the decision (else nothing could get ahead by the margin).
        total = sum(self._lambdas.get(s, 0.0) for s in free) or 1.0
        share = {s: self._lambdas.get(s, 0.0) / total for s in free}
        best = max(free, key=lambda s: share[s])
        if best != self.driving and share[best] - share.get(self.driving, 0.0) > self.switch_margin:
            leader, count = self._lead
            self._lead = (best, count + 1 if leader == best else 1)
            if self._lead[1] >= self.dwell:
                self._enter(best, "gate")
        else:
            self._lead = (None, 0)

    def next_action(self, last: Stage | None) -> tuple[int, int]:
        if last is None:
            self._reset()
            return STOP
        u, y = self.driver.push(last)
        if self.phase is not None and tuple(last.action) != STOP:
            self.phase_moving += 1
        if self.driver.state.hand_episodes != self._episodes_seen:
            self._after_hands()
        if self.oracle is None and self._over(self.driving):
            self._hand_over()
        self._update_gate(u, y)
        if self.oracle is not None:
            wanted = self.oracle()
            if wanted != self.driving:
                self.switches += 1
                self.driving = wanted
        else:
            self._choose()
        return self.driver.predict(self.driving, u)

    def lambdas(self) -> dict[str, float]:
        return dict(self._lambdas)

    def status(self) -> dict:
        return {
            "kind": self.kind,
            "driving": self.driving,
            "lambdas": self.lambdas(),
            "over": sorted(self.done),
            "hand_episodes": self.driver.state.hand_episodes,
            "phase": self.phase,
            "phase_moving": self.phase_moving,
            "order": list(self.order),
            "phase_state": self.phase_state(),
            "fallbacks": self.fallbacks,
            "deadlocks": self.deadlocks,
            "in_deadlock": self.driver.state.in_deadlock,
            "stages": self.stages,
            "switches": self.switches,
        }
