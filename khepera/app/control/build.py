"""Building a controller from a trained model (:func:`controller_for`)."""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, cast

from khepera.app.calibration import Calibration
from khepera.errors import ModelError

from .driver import DEADLOCK_STAGES, ControlLibrary
from .gated import GatedController, PSLController
from .noise import ReadingNoise
from .plans import TaskPlan
from .rules import enabled
from .training import CONTROL_METHOD

if TYPE_CHECKING:
    from khepera.app.recognition import RecognitionModel
    from khepera.events import Discretizer


class FlatSource(Protocol):
    """What flat PSL needs of a model: one library and the discretizer (a
    trained :class:`~khepera.app.recognition.RecognitionModel`, or the live
    learner's model while it learns)."""

    discretizer: Discretizer

    def controller_library(self) -> ControlLibrary: ...


#: Controller kinds of :func:`controller_for`.
KINDS = ("flat", "skill", "gated", "gated_oracle")


def _skill_libraries(model) -> dict[str, ControlLibrary]:
    """Each skill's own library: the control libraries if the model has them
    (idle-trimmed), else the Bayes filter's (or PSLE's, the same training)."""
    for method in (CONTROL_METHOD, "bayes", "psle"):
        recognizer = model.recognizers.get(method)
        if recognizer is not None:
            libraries = recognizer.libraries
            return {skill: libraries[skill] for skill in model.skills}
    raise ModelError(
        "this model has no per-skill libraries (train it with the psle or bayes "
        "method) to drive skill by skill."
    )


def _approach_libraries(model, control) -> dict:
    """The approach libraries stored with the plans (``training["control"]
    ["approach"]``), rebuilt once per model."""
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

        print(
            "warning: this model has no calibration (trained before it existed): the IR "
            "noise is estimated from the robot's first still stages, the stop rules keep "
            "their defaults; retrain it for estimates from the demonstrations.",
            file=sys.stderr,
        )
        return None
    try:
        return Calibration.from_dict(stored)
    except (KeyError, TypeError, ValueError) as error:
        raise ModelError(f"the model's control calibration is damaged ({error}).") from None


def _gate(model, libraries):
    """A fresh gate over the skill libraries: the model's Bayes filter over
    actions and observations with its chosen parameters (its own copy: the
    live recognizers keep theirs)."""
    from psl.recognizers import BayesFilterComparison

    bayes = model.recognizers.get(CONTROL_METHOD) or model.recognizers.get("bayes")
    if bayes is None:
        bayes = BayesFilterComparison(libraries)
    return bayes.with_parameters()


@dataclass(frozen=True)
class _Parts:
    """What the control libraries' controllers are built from, read once
    from a trained model: its task plan, its approach libraries and the
    keyword arguments every such controller takes (``common``)."""

    task: TaskPlan
    approach: dict
    common: dict[str, Any]

    @classmethod
    def of(
        cls, model: RecognitionModel, rules: frozenset[str], deadlock_stages: int | None
    ) -> _Parts:
        """The parts of ``model`` with ``rules`` in force; ``deadlock_stages``
        None for the model's estimate (without one :data:`DEADLOCK_STAGES`)."""
        collapse = CONTROL_METHOD in model.recognizers  # trained by add_control_libraries
        control = (model.training.get("control") or {}) if collapse else {}
        approach = _approach_libraries(model, control) if "approach" in rules else {}
        calibration = _calibration(model, control) if collapse else None
        if deadlock_stages is None:
            deadlock_stages = (
                calibration.deadlock_stages if calibration is not None else DEADLOCK_STAGES
            )
        task = TaskPlan.from_dict(control)
        common: dict[str, Any] = dict(
            deadlock_stages=deadlock_stages,
            collapse_waits=collapse,
            keep_clear=collapse,
            rules=rules,
            noise=ReadingNoise(calibration, robot_noise="robot-noise" in rules),
            limits=task.limits,
        )
        return cls(task, approach, common)


def controller_for(
    model: RecognitionModel | FlatSource,
    kind: str = "gated",
    *,
    skill: str | None = None,
    oracle: Callable[[], str] | None = None,
    deadlock_stages: int | None = None,
    start: int | None = None,
    without: Collection[str] = frozenset(),
) -> PSLController | GatedController:
    """A controller for a :class:`khepera.app.recognition.RecognitionModel`.

    ``kind``: ``"flat"`` (PSLH's H drives), ``"skill"`` (``skill``'s own
    library drives), ``"gated"`` (the gate's lambdas choose the skill
    library), ``"gated_oracle"`` (``oracle()`` names the skill).
    ``without``: names of rules switched off (:data:`~khepera.app.control.rules.RULE_NAMES`).
    The object has ``next_action(last_stage)``, ``status()`` (a dict:
    kind, driving, lambdas, fallbacks, deadlocks, stages, switches) and the
    counters as attributes. ModelError for a model that lacks what ``kind``
    needs; ConfigError for a rule name no rule has. ``deadlock_stages``:
    None for the model's estimate (:mod:`khepera.app.calibration`; without
    one :data:`DEADLOCK_STAGES`). The readings' noise is the model's
    calibration (flat PSL, older models: the robot's own, from its first still stages).
    """
    if kind not in KINDS:
        raise ModelError(f"unknown controller kind {kind!r}; choose from {', '.join(KINDS)}.")
    rules = enabled(without)
    if kind == "flat":
        return PSLController(
            model.controller_library(),
            model.discretizer,
            name="flat",
            deadlock_stages=deadlock_stages or DEADLOCK_STAGES,
            rules=rules,
        )
    # Every kind but flat reads a trained model's recognizers and training.
    model = cast("RecognitionModel", model)
    libraries = _skill_libraries(model)
    parts = _Parts.of(model, rules, deadlock_stages)
    if kind == "skill":
        if skill not in libraries:
            raise ModelError(
                f"the model has no skill {skill!r} (it has {', '.join(model.skills)})."
            )
        plans, approach = parts.task.plans, parts.approach
        return PSLController(
            libraries[skill],
            model.discretizer,
            name=skill,
            plans={skill: plans[skill]} if skill in plans else None,
            approach={skill: approach[skill]} if skill in approach else None,
            **parts.common,
        )
    if kind == "gated_oracle":
        if oracle is None:
            raise ModelError("a gated_oracle controller needs the oracle (the true skill).")
        return GatedController(
            libraries,
            model.discretizer,
            oracle=oracle,
            plans=parts.task.plans,
            approach=parts.approach,
            **parts.common,
        )
    task = parts.task
    return GatedController(
        libraries,
        model.discretizer,
        gate=_gate(model, libraries),
        plans=task.plans,
        successors=task.successors,
        handovers=task.handovers,
        order=list(task.order),
        durations=list(task.durations),
        leads=list(task.leads),
        spans=task.spans,
        start=start,
        approach=parts.approach,
        **parts.common,
    )
