"""The live learner: its settings, the libraries it grows and the
recognizers that follow them (docs/live.md)."""

from __future__ import annotations

import os
from array import array
from dataclasses import dataclass
from collections.abc import Mapping, Sequence
from typing import cast

from khepera.errors import ModelError
from khepera.events import Discretizer
from khepera.stage import Stage
from psl import recognizers as rec
from psl.learner import PSL
from psl.recognizers import Ring, normalized

from khepera.app.recognition import DEFAULT_NU_STAGES, EVENTS_PER_STAGE, RecognitionModel


#: The methods a live model holds (AANN is batch only: it is not learned live).
LIVE_METHODS = ("psle", "pslh", "bayes")
#: The Bayes filter's defaults (what ``khepera train`` uses without validation runs).
DEFAULT_SWITCH = 0.01
DEFAULT_TEMPERING = 1.0
DEFAULT_EPSILON = 1e-3
#: Skills a reference packs beside a position number (a position is p << 8 | skill).
_SKILL_BITS = 8
_SKILL_MASK = (1 << _SKILL_BITS) - 1


@dataclass(frozen=True)
class LiveSettings:
    """The fixed settings of live learning (``khepera train`` chooses the
    first three on validation runs when it has some; live there are none).

    ``nu_stages``: PSLE's and PSLH's window, stages; ``switch_probability``,
    ``tempering``, ``epsilon``: the Bayes filter's (see
    :class:`psl.recognizers.BayesFilterComparison`).
    """

    nu_stages: int = DEFAULT_NU_STAGES
    switch_probability: float = DEFAULT_SWITCH
    tempering: float = DEFAULT_TEMPERING
    epsilon: float = DEFAULT_EPSILON

    def __post_init__(self) -> None:
        if (
            isinstance(self.nu_stages, bool)
            or not isinstance(self.nu_stages, int)
            or self.nu_stages < 1
        ):
            raise ModelError(
                f"the window nu must be a whole number of stages >= 1, not {self.nu_stages!r}."
            )

    @property
    def nu_events(self) -> int:
        return self.nu_stages * EVENTS_PER_STAGE


def _training(
    skills,
    counts: dict,
    taught: int,
    autonomous: int,
    runs: int,
    discretizer: Discretizer,
    settings: LiveSettings,
) -> dict:
    """The model's ``training`` record, built alike live and from recordings."""
    return {
        "mode": "marks",
        "skills": {s: {"demonstrations": counts[s][0], "stages": counts[s][1]} for s in skills},
        "taught_stages": taught,
        "autonomous_stages": autonomous,
        "runs": runs,
        "thresholds": list(discretizer.thresholds),
        "settings": {
            "nu_stages": settings.nu_stages,
            "switch_probability": settings.switch_probability,
            "tempering": settings.tempering,
            "epsilon": settings.epsilon,
        },
    }


def _model(
    skills,
    discretizer,
    libraries: Mapping,
    library: PSL,
    activations,
    positions,
    settings: LiveSettings,
    training: dict,
) -> RecognitionModel:
    """A recognition model in the format ``khepera train`` writes."""
    if not skills:
        raise ModelError(
            "nothing was taught yet: no stage was marked with a skill, so there "
            "is no model to write."
        )
    nu = settings.nu_events
    chosen = {s: libraries[s] for s in skills}
    recognizers = {
        "psle": rec.PSLEComparison(chosen, nu=nu),
        "pslh": rec.PSLHComparison(
            library, {s: activations[s] for s in skills}, {s: positions[s] for s in skills}, nu=nu
        ),
        "bayes": rec.BayesFilterComparison(
            chosen,
            switch_probability=settings.switch_probability,
            epsilon=settings.epsilon,
            tempering=settings.tempering,
        ),
    }
    note = {
        "nu_stages": settings.nu_stages,
        "validation_error": None,
        "note": "learned live: a fixed window (no validation runs)",
    }
    return RecognitionModel(
        tuple(skills),
        discretizer,
        recognizers,
        {"psle": settings.nu_stages, "pslh": settings.nu_stages},
        {"psle": dict(note), "pslh": dict(note)},
        training,
    )


class _PSLHWindow:
    """PSLH's lambda over the live stream while H and the profile grow:
    the window of b(i) ids (nu events) and their counts; lambda is computed
    when read, from the current profile (eq. 4, as PSLHComparison does, but
    N_s changes every taught event, so no per-term sums are kept)."""

    def __init__(self, library: PSL, nu: int):
        self.nu = nu
        self.tracker = library.tracker()
        self.ring = Ring(nu)  # b(i) ids; None: an empty slot, or no b at that event
        self.counts: dict[int, int] = {}
        self.explained = 0

    def update_one(self, event) -> None:
        best = self.tracker.best_correct_id(event)
        self.tracker.push(event)
        leaving = self.ring.push(best)
        counts = self.counts
        if leaving is not None:
            left = counts[leaving] - 1
            if left:
                counts[leaving] = left
            else:
                del counts[leaving]
            self.explained -= 1
        if best is not None:
            counts[best] = counts.get(best, 0) + 1
            self.explained += 1

    def raw_lambdas(self, skills, activations, positions) -> dict:
        nu, explained = self.nu, self.explained
        raw = {}
        for skill in skills:
            n = positions.get(skill, 0)
            if not n or not explained:
                raw[skill] = 0.0
                continue
            profile = activations[skill]
            total = 0
            for h, c in self.counts.items():
                a = profile.get(h)
                if a:
                    total += min(nu * a, n * c)
            raw[skill] = total / (n * explained)
        return raw


class LiveLearner:
    """The live model: learners, PSLH's profile and the live recognizers.

    Args:
        discretizer: the events' discretizer (the key map's actions, the
            thresholds).
        skills: skills known from the start (the HUD's lambda bars, in this
            order); a mark of another skill adds it when it first appears.
        settings: :class:`LiveSettings`.
        base: a model to extend (its skills, libraries, profile, settings
            and discretizer). Its earlier demonstrations are not in the file,
            so their profile is kept as loaded (docs/live.md says what that
            means); everything learned from here on is exact.

    Feed it with :meth:`on_stage` (a stage subscriber: every stage is
    taught) or :meth:`stage` (``autonomous=True`` for a stage the robot drove
    itself); :meth:`new_demonstration` starts a new run (a new recording).
    """

    def __init__(
        self,
        discretizer: Discretizer,
        skills: Sequence[str] = (),
        *,
        settings: LiveSettings | None = None,
        base: RecognitionModel | None = None,
    ):
        self.base = base
        if base is not None:
            for method in ("psle", "pslh"):
                if method not in base.recognizers:
                    raise ModelError(
                        f"the model to extend has no {method} recognizer "
                        f"(it has {', '.join(base.methods)}); a live model "
                        f"needs psle and pslh."
                    )
            discretizer = base.discretizer
            # (a model's recognizers are typed by their method's name)
            pslh = cast(rec.PSLHComparison, base.recognizers["pslh"])
            bayes = cast("rec.BayesFilterComparison | None", base.recognizers.get("bayes"))
            settings = LiveSettings(
                nu_stages=max(1, pslh.nu // EVENTS_PER_STAGE),
                switch_probability=bayes.switch_probability if bayes else DEFAULT_SWITCH,
                tempering=bayes.tempering if bayes else DEFAULT_TEMPERING,
                epsilon=bayes.epsilon if bayes else DEFAULT_EPSILON,
            )
        self.settings = settings or LiveSettings()
        self.discretizer = discretizer
        self.library = PSL()
        self.skills: list[str] = []  # known skills, HUD order
        self.taught_skills: list[str] = []  # skills with a demonstration, model order
        self.libraries: dict[str, PSL] = {}
        self._activations: dict[str, dict[int, int]] = {}
        self._positions: dict[str, int] = {}
        self._counts: dict[str, list[int]] = {}  # skill -> [demonstrations, stages]
        # Per skill: the events of its demonstrations (positions) and where
        # each position's demonstration starts; an open demonstration's tracker.
        self._events: dict[str, list] = {}
        self._starts: dict[str, array] = {}
        self._open: dict[str, tuple] = {}  # skill -> (tracker over H, start position)
        self._index: dict[str, int] = {}
        if base is not None:
            pslh = cast(rec.PSLHComparison, base.recognizers["pslh"])
            self.library = pslh.library
            psle_libraries = cast(rec.PSLEComparison, base.recognizers["psle"]).libraries
            for skill in base.skills:
                self._add_skill(skill, psle_libraries[skill])
                self.taught_skills.append(skill)
                self._activations[skill] = pslh.activations[skill]
                self._positions[skill] = pslh.positions[skill]
        # H's run: its history mirrored by a tracker (for h_c) and a list (for keys).
        self._mirror = self.library.tracker()
        self._history: list = []
        self._run_open = False
        # The longest body of H, events: keys are read at most this far back.
        lengths = self.library.counts_by_length()
        self._depth = max(lengths) if lengths else 0
        # Positions grouped by (b(i), the event one place older than b's body).
        self._groups: dict[int, dict] = {}
        self._root: dict[tuple, list[int]] = {}
        self.taught_stages = 0
        self.autonomous_stages = 0
        self.runs = 0
        for skill in skills:
            self._add_skill(skill)
        self._build_recognizers()

    # -- skills -------------------------------------------------------------------

    def _add_skill(self, skill: str, library: PSL | None = None) -> None:
        if skill in self.libraries:
            return
        if not isinstance(skill, str) or not skill:
            raise ModelError(f"a skill name must be a non-empty string, not {skill!r}.")
        if len(self.skills) > _SKILL_MASK:
            raise ModelError(f"a live model holds at most {_SKILL_MASK + 1} skills.")
        self._index[skill] = len(self.skills)
        self.skills.append(skill)
        self.libraries[skill] = library if library is not None else PSL()
        self._activations.setdefault(skill, {})
        self._positions.setdefault(skill, 0)
        self._counts.setdefault(skill, [0, 0])
        self._events[skill] = []
        self._starts[skill] = array("q")

    def _build_recognizers(self) -> None:
        """The live recognizers over the growing libraries (windows reset)."""
        settings = self.settings
        libraries = {s: self.libraries[s] for s in self.skills}
        # (psl.recognizers types a skill as any Hashable; here they are str)
        self._psle = (
            rec.PSLEComparison(libraries, nu=settings.nu_events)  # type: ignore[arg-type]
            if libraries
            else None
        )
        self._bayes = (
            rec.BayesFilterComparison(
                libraries,  # type: ignore[arg-type]
                switch_probability=settings.switch_probability,
                epsilon=settings.epsilon,
                tempering=settings.tempering,
            )
            if libraries
            else None
        )
        self._pslh = _PSLHWindow(self.library, settings.nu_events)
        self._skill_set = frozenset(self.skills)

    # -- feeding ------------------------------------------------------------------

    def new_demonstration(self) -> None:
        """End the current run and every open demonstration (a new recording
        file starts): the next taught stage starts afresh."""
        self._run_open = False
        self._open.clear()

    def on_stage(self, stage: Stage) -> None:
        """A stage subscriber's entry: a taught stage."""
        self.stage(stage)

    def close(self) -> None:
        pass

    def stage(self, stage: Stage, autonomous: bool = False) -> None:
        """Recognize the stage (the HUD's lambdas), then learn it unless the
        robot drove it itself."""
        u, y = self.discretizer.stage_events(stage)
        self.events(u, y, stage.marks, autonomous)

    def events(self, u: str, y: str, marks: frozenset[str], autonomous: bool = False) -> None:
        """:meth:`stage` for a stage already discretized: action event ``u``,
        observation event ``y``, the stage's ``marks``."""
        new = [m for m in sorted(marks) if m not in self._skill_set]
        if new and not autonomous:
            for skill in new:
                self._add_skill(skill)
            self._build_recognizers()
        for event in (u, y):
            if self._psle is not None:
                self._psle.update_one(event)
                self._bayes.update_one(event)  # type: ignore[union-attr]  # made with _psle
            self._pslh.update_one(event)
        if autonomous:
            self.autonomous_stages += 1
            self._run_open = False
            self._open.clear()
            return
        self._learn(u, y, marks)

    def _learn(self, u, y, marks: frozenset) -> None:
        self.taught_stages += 1
        if not self._run_open:
            self._run_open = True
            self.runs += 1
            self.library.reset()
            self._mirror.reset()
            self._history = []
        opened = self._open
        for skill in [s for s in opened if s not in marks]:
            del opened[skill]
        marked = sorted(marks)
        for skill in marked:
            if skill not in opened:
                self.libraries[skill].reset()
                opened[skill] = (self.library.tracker(), len(self._events[skill]))
                self._counts[skill][0] += 1
                if skill not in self.taught_skills:
                    self.taught_skills.append(skill)
            self._counts[skill][1] += 1
        library = self.library
        mirror = self._mirror
        history = self._history
        for event in (u, y):
            # h_c before learning: the longest matching hypothesis with this head.
            correct = mirror.best_correct_id(event) if history else None
            size = len(library)
            library.learn_one(event)
            if len(library) != size:
                length = 1 if correct is None else library.hypothesis(correct).length + 1
                if length > self._depth:
                    self._depth = length
                self._created(correct, event, history[-length], size, length)
            mirror.push(event)
            history.append(event)
            for skill in marked:
                self.libraries[skill].learn_one(event)
                self._position(skill, event)
        if len(history) > 1 << 16:
            # Keys are read at most H's depth + 1 back.
            del history[: -(2 * self._depth + 64)]

    def _position(self, skill: str, event) -> None:
        """One more position of ``skill``'s open demonstration: its b(i) now."""
        events = self._events[skill]
        starts = self._starts[skill]
        p = len(events)
        tracker, start = self._open[skill]
        events.append(event)
        starts.append(start)
        self._positions[skill] += 1
        best = tracker.best_correct_id(event)
        tracker.push(event)
        ref = (p << _SKILL_BITS) | self._index[skill]
        if best is None:
            if p - 1 >= start:
                self._root.setdefault((event, events[p - 1]), []).append(ref)
            return
        counts = self._activations[skill]
        counts[best] = counts.get(best, 0) + 1
        older = p - self.library.hypothesis(best).length - 1
        if older >= start:
            self._groups.setdefault(best, {}).setdefault(events[older], []).append(ref)

    def _created(self, correct: int | None, head, key, new: int, length: int) -> None:
        """H made hypothesis ``new`` (``length`` events, head ``head``, oldest
        body event ``key``) one longer than ``correct`` (None: from nothing):
        the positions whose b(i) it now is move to it."""
        if correct is None:
            refs = self._root.pop((head, key), None)
        else:
            group = self._groups.get(correct)
            refs = group.pop(key, None) if group else None
            if group is not None and not group:
                del self._groups[correct]
        if not refs:
            return
        skills = self.skills
        target: dict = {}
        for ref in refs:
            skill = skills[ref & _SKILL_MASK]
            p = ref >> _SKILL_BITS
            counts = self._activations[skill]
            if correct is not None:
                left = counts[correct] - 1
                if left:
                    counts[correct] = left
                else:
                    del counts[correct]
            counts[new] = counts.get(new, 0) + 1
            older = p - length - 1
            if older >= self._starts[skill][p]:
                target.setdefault(self._events[skill][older], []).append(ref)
        if target:
            self._groups[new] = target

    # -- reading ------------------------------------------------------------------

    def lambdas(self, method: str = "pslh") -> dict[str, float]:
        """lambda of every known skill by ``method`` (normalized; uniform
        before anything is known)."""
        if not self.skills:
            return {}
        if method == "pslh":
            return normalized(
                self._pslh.raw_lambdas(  # type: ignore[return-value]  # str skills
                    self.skills, self._activations, self._positions
                )
            )
        recognizer = {"psle": self._psle, "bayes": self._bayes}.get(method)
        if recognizer is None:
            raise ModelError(
                f"a live model has no {method!r} recognizer (it has {', '.join(LIVE_METHODS)})."
            )
        return recognizer.lambdas()  # type: ignore[return-value]  # skills are str

    def all_lambdas(self) -> dict[str, dict[str, float]]:
        return {m: self.lambdas(m) for m in LIVE_METHODS}

    def describe(self) -> str:
        """One line on what has been learned (the HUD's)."""
        taught = ", ".join(f"{s} {self._counts[s][1]}" for s in self.taught_skills)
        return (
            f"H {len(self.library)} hyps; taught {self.taught_stages}, by PSL "
            f"{self.autonomous_stages}; {taught or 'no skill marked yet (1-9)'}"
        )

    @property
    def activations(self) -> dict[str, dict[int, int]]:
        return {s: dict(self._activations[s]) for s in self.taught_skills}

    @property
    def positions(self) -> dict[str, int]:
        return {s: self._positions[s] for s in self.taught_skills}

    def model(self) -> RecognitionModel:
        """The model as it stands, in ``khepera train``'s format (its
        libraries are the live ones: save or copy it before learning more)."""
        training = _training(
            self.taught_skills,
            self._counts,
            self.taught_stages,
            self.autonomous_stages,
            self.runs,
            self.discretizer,
            self.settings,
        )
        if self.base is not None:
            training["extends"] = self.base.training
        return _model(
            self.taught_skills,
            self.discretizer,
            self.libraries,
            self.library,
            self._activations,
            self._positions,
            self.settings,
            training,
        )

    def to_dict(self) -> dict:
        return self.model().to_dict()

    def save(self, path: str | os.PathLike) -> RecognitionModel:
        """Write the model (atomically, as ``khepera train`` writes it)."""
        model = self.model()
        model.save(path)
        return model

    def controller_library(self) -> PSL:
        """The library PSL drives with: H, the whole session's."""
        return self.library


# -- the same model from recordings, in one batch ----------------------------------
