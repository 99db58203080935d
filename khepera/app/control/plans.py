"""What the demonstrations show, as frozen data: each skill's plan after the
person's hands (:class:`SkillPlan`) and the whole task's structure
(:class:`TaskPlan`). Stored in the model as plain JSON
(``training["control"]``); :meth:`TaskPlan.from_dict` reads that stored form,
as every model file written so far has it, and :meth:`TaskPlan.to_dict`
writes it back unchanged."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from khepera.errors import ModelError


def _pair(value) -> tuple[int, int] | None:
    return None if value is None else (int(value[0]), int(value[1]))


def _stored_pair(value) -> list[int] | None:
    pair = _pair(value)
    return None if pair is None else list(pair)


@dataclass(frozen=True)
class SkillPlan:
    """What a skill's demonstrations do after the person's hands (medians
    over the demonstrations with a hand episode, :func:`skill_plan`).

    moving: moving stages after the hands until the demonstration ends (the
        skill is then over).
    forward: stages driving forward with something close ahead (the push).
    turn: spin stages the first move after the hands lasts (0: no turn).
    turn_way: the wheel pair of that turn, if more than half agree; else None.
    after_forward: the action the demonstrations took when the push ended
        (back), or None.
    demonstrations: how many demonstrations the medians are over.
    stop_reading: the larger raw front reading (counts) at which the
        farthest demonstration stopped for the hands, less the noise's
        margin; None if unknown.
    approach_limit: the largest raw front reading (counts) at which any
        demonstration still drove forward before its hands, plus the
        noise's margin (rule ``no-closer``); None if unknown.
    """

    moving: int
    forward: int = 0
    turn: int = 0
    turn_way: tuple[int, int] | None = None
    after_forward: tuple[int, int] | None = None
    demonstrations: int = 0
    stop_reading: int | None = None
    approach_limit: int | None = None

    @classmethod
    def from_dict(cls, data: Mapping) -> SkillPlan:
        """The plan from its stored form (a model file's dict; keys absent in
        older files take their defaults)."""
        if isinstance(data, SkillPlan):
            return data
        try:
            return cls(
                moving=int(data["moving"]),
                forward=int(data.get("forward") or 0),
                turn=int(data.get("turn") or 0),
                turn_way=_pair(data.get("turn_way")),
                after_forward=_pair(data.get("after_forward")),
                demonstrations=int(data.get("demonstrations") or 0),
                stop_reading=(
                    None if data.get("stop_reading") is None else int(data["stop_reading"])
                ),
                approach_limit=(
                    None if data.get("approach_limit") is None else int(data["approach_limit"])
                ),
            )
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ModelError(f"the model's plan after the hands is damaged ({error}).") from None

    def to_dict(self) -> dict:
        """The stored form (JSON: lists for pairs; ``stop_reading`` only if known)."""
        out = {
            "moving": self.moving,
            "forward": self.forward,
            "turn": self.turn,
            "turn_way": list(self.turn_way) if self.turn_way is not None else None,
            "after_forward": (list(self.after_forward) if self.after_forward is not None else None),
            "demonstrations": self.demonstrations,
        }
        if self.stop_reading is not None:
            out["stop_reading"] = self.stop_reading
        if self.approach_limit is not None:
            out["approach_limit"] = self.approach_limit
        return out


def plans_of(plans: Mapping | None) -> dict[str, SkillPlan]:
    """``{skill: SkillPlan}`` from stored plans or plans already built."""
    return {
        skill: SkillPlan.from_dict(plan)
        for skill, plan in (plans or {}).items()
        if plan is not None
    }


@dataclass(frozen=True)
class SkillLimits:
    """Per skill, how far its own demonstrations went, as the rules that keep
    the robot within them read it (raw sensor counts; a skill without an
    entry has no limit, and the rule leaves it alone).

    slip: how far an object it pushed slipped off to one side (45 deg
        sensors; rule ``keep-ahead``).
    forward: the largest front reading at which it drove forward, plus the
        noise's margin (rule ``turn-away``).
    side: the largest side reading at which it drove the forward key, plus
        the noise's margin (rule ``keep-clear``).
    spin: the longest run of one spin (stages) its demonstrations made
        (rule ``spin-cap``).
    hold: the shortest first spin (stages) of a skill that is a turn on the
        spot (rule ``spin-hold``).
    rest: ``{view: spin}``, the still views from which its demonstrations
        mostly turned on the spot when they moved from rest (rule ``rest-turn``).
    goal: per value of the view's other part, the side its pushes steered
        to (rule ``aim-past``).
    end: (the view's other part's values every demonstration ended its
        drive at, the most stages in a row one drove forward reading them,
        their first move after it or None) (rule ``end-cue``).
    """

    slip: Mapping[str, int] = field(default_factory=dict)
    forward: Mapping[str, int] = field(default_factory=dict)
    side: Mapping[str, int] = field(default_factory=dict)
    spin: Mapping[str, int] = field(default_factory=dict)
    hold: Mapping[str, int] = field(default_factory=dict)
    rest: Mapping[str, Mapping[str, tuple[int, int]]] = field(default_factory=dict)
    goal: Mapping[str, Mapping[str, int]] = field(default_factory=dict)
    end: Mapping[str, tuple[frozenset[str], int, tuple[int, int] | None]] = field(
        default_factory=dict
    )


#: No limits: every limit rule leaves every skill alone.
NO_LIMITS = SkillLimits()


@dataclass(frozen=True)
class TaskPlan:
    """What the whole-task demonstrations and the skills' plans say, as the
    controllers use it.

    plans: skill -> :class:`SkillPlan` (skills that wait for the hands).
    successors: skill -> the skill that follows it in the whole-task runs.
    order: the skills in the whole-task runs' order, one phase each.
    durations: moving stages each phase lasted (None where unknown).
    handovers: skill -> moving stages after its hands at which the
        whole-task runs mark the next skill.
    leads: per phase, how many moving stages before its mark in the
        whole-task runs its skill's own demonstrations were already
        driving (:func:`~khepera.app.control.training.phase_leads`; 0:
        unknown, and for models stored before it).
    spans: skill -> the most moving stages any of its own demonstrations
        drove (:func:`~khepera.app.control.training.longest_span`; rule
        ``own-span``; none for models stored before it).
    slip_limits: skill -> how far its demonstrations let an object they
        pushed slip off to one side (raw counts of the 45 deg sensors,
        :func:`~khepera.app.control.training.slip_limit`; rule
        ``keep-ahead``); skills that never push, and models stored before
        it, have none.
    forward_limits: skill -> the largest raw front reading (counts) at
        which any of its demonstrations drove forward, plus the noise's
        margin, for the skills that never wait for the hands
        (:func:`~khepera.app.control.training.forward_limits`, rule
        ``turn-away``; empty for models stored before it).
    side_limits: skill -> the largest raw side reading (counts) at which any
        of its demonstrations drove the forward key, plus the noise's
        margin (:func:`~khepera.app.control.training.side_limits`, rule
        ``keep-clear``; empty for models stored before it).
    spin_limits: skill -> the longest run of one spin (stages) in its
        demonstrations, for the skills without hands that drive forward
        (:func:`~khepera.app.control.spins.spin_limits`, rule ``spin-cap``);
        spin_holds: skill -> the shortest first spin of the skills without
        hands that only turn on the spot
        (:func:`~khepera.app.control.spins.spin_holds`, rule ``spin-hold``);
        both empty for models stored before them.
    rest_spins: skill -> ``{view: spin}``, the turns on the spot its
        demonstrations mostly began from rest at each still view, for the
        skills without hands that drive forward
        (:func:`~khepera.app.control.restturn.rest_spins`,
        rule ``rest-turn``; empty for models stored before it).
    goal_sides: skill -> {the view's other part: 1 left, -1 right}, where
        its pushes steered (:func:`~khepera.app.control.aim.goal_sides`,
        rule ``aim-past``; empty for models stored before it).
    end_cues: skill -> {"views": the other part's values its
        demonstrations all ended their drive at, "stretch": the most stages
        in a row one drove forward reading them, "after": their first move
        after their last forward move, or None}
        (:func:`~khepera.app.control.endcue.end_cues`, rule ``end-cue``;
        empty for models stored before it).
    """

    plans: Mapping[str, SkillPlan] = field(default_factory=dict)
    successors: Mapping[str, str] = field(default_factory=dict)
    order: tuple[str, ...] = ()
    durations: tuple[int | None, ...] = ()
    handovers: Mapping[str, int] = field(default_factory=dict)
    leads: tuple[int, ...] = ()
    spans: Mapping[str, int] = field(default_factory=dict)
    slip_limits: Mapping[str, int] = field(default_factory=dict)
    forward_limits: Mapping[str, int] = field(default_factory=dict)
    side_limits: Mapping[str, int] = field(default_factory=dict)
    spin_limits: Mapping[str, int] = field(default_factory=dict)
    spin_holds: Mapping[str, int] = field(default_factory=dict)
    rest_spins: Mapping[str, Mapping[str, tuple[int, int]]] = field(default_factory=dict)
    goal_sides: Mapping[str, Mapping[str, int]] = field(default_factory=dict)
    end_cues: Mapping[str, Mapping] = field(default_factory=dict)

    @property
    def limits(self) -> SkillLimits:
        """The per-skill limits, as the driver takes them."""
        return SkillLimits(
            slip=dict(self.slip_limits),
            forward=dict(self.forward_limits),
            side=dict(self.side_limits),
            spin=dict(self.spin_limits),
            hold=dict(self.spin_holds),
            rest=dict(self.rest_spins),
            goal={s: dict(v) for s, v in self.goal_sides.items()},
            end={
                s: (frozenset(str(v) for v in c["views"]), int(c["stretch"]), _pair(c.get("after")))
                for s, c in self.end_cues.items()
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping | None) -> TaskPlan:
        """From ``training["control"]`` as stored (the approach libraries in
        it are read by the controller's builder, not here)."""
        data = data or {}
        try:
            return cls(
                plans=plans_of(data.get("plans")),
                successors=dict(data.get("successors") or {}),
                order=tuple(data.get("order") or ()),
                durations=tuple(None if d is None else int(d) for d in data.get("durations") or ()),
                handovers={s: int(n) for s, n in (data.get("handovers") or {}).items()},
                leads=tuple(max(0, int(n)) for n in data.get("leads") or ()),
                spans={s: int(n) for s, n in (data.get("spans") or {}).items()},
                slip_limits={s: int(n) for s, n in (data.get("slip_limits") or {}).items()},
                forward_limits={s: int(n) for s, n in (data.get("forward_limits") or {}).items()},
                side_limits={s: int(n) for s, n in (data.get("side_limits") or {}).items()},
                spin_limits={s: int(n) for s, n in (data.get("spin_limits") or {}).items()},
                spin_holds={s: int(n) for s, n in (data.get("spin_holds") or {}).items()},
                rest_spins={
                    s: {y: (int(p[0]), int(p[1])) for y, p in views.items()}
                    for s, views in (data.get("rest_spins") or {}).items()
                },
                goal_sides={
                    s: {str(k): int(v) for k, v in sides.items()}
                    for s, sides in (data.get("goal_sides") or {}).items()
                },
                end_cues={
                    s: {
                        "views": [str(v) for v in c["views"]],
                        "stretch": int(c["stretch"]),
                        "after": _stored_pair(c.get("after")),
                    }
                    for s, c in (data.get("end_cues") or {}).items()
                },
            )
        except (TypeError, ValueError, AttributeError, IndexError) as error:
            raise ModelError(f"the model's task plan is damaged ({error}).") from None

    def to_dict(self) -> dict:
        """The stored form (plain JSON)."""
        return {
            "plans": {skill: plan.to_dict() for skill, plan in self.plans.items()},
            "successors": dict(self.successors),
            "order": list(self.order),
            "durations": list(self.durations),
            "handovers": dict(self.handovers),
            "leads": list(self.leads),
            "spans": dict(self.spans),
            "slip_limits": dict(self.slip_limits),
            "forward_limits": dict(self.forward_limits),
            "side_limits": dict(self.side_limits),
            "spin_limits": dict(self.spin_limits),
            "spin_holds": dict(self.spin_holds),
            "rest_spins": {
                s: {y: list(p) for y, p in views.items()} for s, views in self.rest_spins.items()
            },
            "goal_sides": {s: dict(v) for s, v in self.goal_sides.items()},
            "end_cues": {s: dict(c) for s, c in self.end_cues.items()},
        }
