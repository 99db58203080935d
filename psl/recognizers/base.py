"""The interface every recognizer implements, and what they share.

:class:`Recognizer` is the online interface (``update_one``, ``lambdas``,
``reset``, ``trace``, ``to_dict``); :class:`Ring` the ring buffer of the
windowed ones, :class:`_Windowed` their ``with_nu``; :func:`normalized`
turns raw lambdas into a distribution over the skills. The ``_check_*``,
``_field`` and ``_librar*`` helpers validate parameters, demonstrations and
saved state for every kind, raising :class:`RecognizerError`.
"""

from __future__ import annotations

import abc
import itertools
import math
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

# From the module, not the package: works even where ``psl`` was installed
# (editable) as a namespace package before its __init__ existed.
from psl.learner import PSL, Tracker

FORMAT = "khepera-psl.recognizer"
FORMAT_VERSION = 1

Skill = Hashable
Event = Hashable


class RecognizerError(ValueError):
    """A recognizer parameter, training set or saved state is invalid."""


# --------------------------------------------------------------------------
# helpers shared by every recognizer


def normalized(raw: Mapping[Skill, float]) -> dict[Skill, float]:
    """lambda / sum of lambda over the skills; uniform when all are 0.

    Raises RecognizerError on a negative or non-finite value: a wrong number
    must not pass silently into a responsibility signal.
    """
    values = list(raw.values())
    for skill, value in raw.items():
        if not (math.isfinite(value) and value >= 0):
            raise RecognizerError(
                f"raw lambda of skill {skill!r} is {value!r}; it must be a finite number >= 0"
            )
    total = math.fsum(values)
    if total <= 0:
        return {skill: 1.0 / len(values) for skill in raw}
    return {skill: value / total for skill, value in raw.items()}


def _normalized_rows(raw: np.ndarray) -> np.ndarray:
    """:func:`normalized` of every row of ``raw`` (readings, skills), the
    same floats: each row's math.fsum, then one division per value; a row
    that sums to 0 becomes uniform. For rows known finite and >= 0."""
    totals = np.array([math.fsum(row) for row in raw.tolist()]).reshape(-1, 1)
    uniform = np.full_like(raw, 1.0 / raw.shape[1])
    positive = totals[:, 0] > 0
    uniform[positive] = raw[positive] / totals[positive]
    return uniform


def _checked_reads(reads: Iterable[bool], events: int) -> list[bool]:
    """``reads`` as a list, refused unless it has one entry per event."""
    checked = list(reads)
    if len(checked) != events:
        raise RecognizerError(
            f"read must say for each of the {events} events whether to read "
            f"lambda, got {len(checked)} entries"
        )
    return checked


def _best_correct_ids(tracker: Tracker, sequence: Iterable[Event]) -> np.ndarray:
    """b(i) of PSLH at every event of ``sequence`` from a reset ``tracker``
    (pushing each event), -1 where no hypothesis is correct."""
    return np.array(
        [-1 if found is None else found for found in tracker.best_correct_ids(sequence)],
        dtype=np.int64,
    )


def _check_nu(nu: Any) -> int:
    if isinstance(nu, bool) or not isinstance(nu, int) or nu < 1:
        raise RecognizerError(
            f"the window nu must be a positive whole number of events, got {nu!r}"
        )
    return nu


def _check_demos(demos: Any) -> dict[Skill, list[list[Event]]]:
    """Validate {skill: [sequence, ...]}; return it with sequences as lists."""
    if not isinstance(demos, Mapping) or not demos:
        raise RecognizerError("demonstrations must be a non-empty mapping {skill: [sequence, ...]}")
    checked: dict[Skill, list[list[Event]]] = {}
    for skill, sequences in demos.items():
        _check_skill_name(skill)
        if isinstance(sequences, (str, bytes)) or not isinstance(sequences, Iterable):
            raise RecognizerError(
                f"the demonstrations of skill {skill!r} must be a list of "
                "sequences, got a single " + type(sequences).__name__
            )
        as_lists = [list(sequence) for sequence in sequences]
        if not as_lists or not any(as_lists):
            raise RecognizerError(f"skill {skill!r} has no demonstration events to learn from")
        checked[skill] = as_lists
    return checked


def _check_skill_name(skill: Any) -> None:
    if isinstance(skill, bool) or not isinstance(skill, (str, int)):
        raise RecognizerError(
            f"skill names must be strings or integers (to be saved as JSON), got {skill!r}"
        )


def _field(state: Mapping[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in state:
        raise RecognizerError(f"{where} lacks the field {key!r}")
    value = state[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        kinds = kind if isinstance(kind, tuple) else (kind,)
        expected = " or ".join(_JSON_NAMES.get(k, k.__name__) for k in kinds)
        raise RecognizerError(
            f"{where} field {key!r} is {_JSON_NAMES.get(type(value), type(value).__name__)}, "
            f"expected {expected}"
        )
    return value


_JSON_NAMES = {
    list: "a list",
    dict: "an object",
    int: "an integer",
    float: "a number",
    str: "a string",
    bool: "a boolean",
    type(None): "null",
}


def _new_library(counting: str, max_length: int | None) -> PSL:
    try:
        return PSL(counting=counting, max_length=max_length)
    except ValueError as error:
        raise RecognizerError(f"bad PSL parameter: {error}") from error


def _skill_libraries(
    demos: dict[Skill, list[list[Event]]], counting: str, max_length: int | None
) -> dict[Skill, PSL]:
    """One PSL library per skill, trained on that skill's demonstrations only
    (the history is reset between demonstrations by ``fit``)."""
    return {
        skill: _new_library(counting, max_length).fit(sequences)
        for skill, sequences in demos.items()
    }


def _libraries_to_dict(libraries: Mapping[Skill, PSL]) -> list[dict[str, Any]]:
    return [libraries[skill].to_dict() for skill in libraries]


def _libraries_from_dict(skills: Sequence[Skill], states: Any, where: str) -> dict[Skill, PSL]:
    if not isinstance(states, list) or len(states) != len(skills):
        raise RecognizerError(f"{where} must hold one PSL library per skill ({len(skills)})")
    return {
        skill: _library_from_dict(state, f"{where} library of skill {skill!r}")
        for skill, state in zip(skills, states)
    }


def _library_from_dict(state: Any, where: str) -> PSL:
    try:
        return PSL.from_dict(state)
    except (KeyError, TypeError, ValueError) as error:
        raise RecognizerError(f"{where} is not a valid PSL library ({error})") from error


class Recognizer(abc.ABC):
    """The online interface every recognizer implements."""

    kind: ClassVar[str]

    if TYPE_CHECKING:
        # Every kind loads its own saved state; AANN's needs keyword
        # arguments (its featurize) the others do not take, so the common
        # signature is only "a state in, a recognizer out".
        from_dict: ClassVar[Callable[..., Recognizer]]

    def __init__(self, skills: Iterable[Skill]):
        skills = tuple(skills)
        if not skills:
            raise RecognizerError("a recognizer needs at least one skill")
        if len(set(skills)) != len(skills):
            raise RecognizerError(f"skill names must be distinct, got {list(skills)!r}")
        for skill in skills:
            _check_skill_name(skill)
        self._skills = skills

    @property
    def skills(self) -> tuple[Skill, ...]:
        """The skills, in the order lambdas() and trace() list them."""
        return self._skills

    @abc.abstractmethod
    def update_one(self, event: Event) -> None:
        """Observe the next event of the current sequence."""

    def update_stage(self, action: Event, observation: Event) -> None:
        """Observe one stage (u_k, y_k): the action event, then the observation."""
        self.update_one(action)
        self.update_one(observation)

    @abc.abstractmethod
    def raw_lambdas(self) -> dict[Skill, float]:
        """lambda of every skill before normalization over the skills (>= 0)."""

    def lambdas(self) -> dict[Skill, float]:
        """lambda of every skill, normalized: in [0, 1], summing to 1."""
        return normalized(self.raw_lambdas())

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget the observed sequence (the trained state is kept)."""

    @abc.abstractmethod
    def _state(self) -> dict[str, Any]:
        """The kind-specific part of to_dict()."""

    def to_dict(self) -> dict[str, Any]:
        """Versioned JSON-able state: lists, dicts, strings and numbers only."""
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "kind": self.kind,
            "skills": list(self._skills),
            **self._state(),
        }

    @classmethod
    def _check_header(cls, state: Any) -> list[Skill]:
        if not isinstance(state, Mapping):
            raise RecognizerError(
                f"recognizer state must be a JSON object, got {type(state).__name__}"
            )
        if state.get("format") != FORMAT:
            raise RecognizerError(
                f"recognizer state has format {state.get('format')!r}, expected {FORMAT!r}"
            )
        if state.get("version") != FORMAT_VERSION:
            raise RecognizerError(
                f"recognizer state has version {state.get('version')!r}, "
                f"this program reads version {FORMAT_VERSION}"
            )
        if state.get("kind") != cls.kind:
            raise RecognizerError(
                f"recognizer state is of kind {state.get('kind')!r}, expected {cls.kind!r}"
            )
        skills: list[Skill] = _field(state, "skills", list, f"{cls.kind} state")
        for skill in skills:
            _check_skill_name(skill)
        return skills

    def trace(
        self, sequence: Iterable[Event], read_after: Callable[[Event], bool] | None = None
    ) -> np.ndarray:
        """Reset, feed ``sequence`` and read lambdas() after every event for
        which ``read_after(event)`` is true (every event when None).

        Returns an array (readings, skills) in the order of ``skills``; the
        paper reads after each observation, i.e. once per stage.
        """
        events = list(sequence)
        reads = None if read_after is None else [read_after(event) for event in events]
        return self._replay(events, reads, self.update_one)

    def evidence(self, sequence: Iterable[Event]) -> Any:
        """What the trained state alone draws from each event of ``sequence``
        (a library's prediction, a network's similarity), before any window
        or filter parameter enters: the same for every :meth:`with_nu` or
        ``with_parameters`` copy, so choosing those on validation runs
        computes it once per run (:meth:`trace_evidence`). Resets the
        recognizer. Here: the events themselves."""
        self.reset()
        return list(sequence)

    def trace_evidence(self, evidence: Any, read: Sequence[bool] | None = None) -> np.ndarray:
        """What :meth:`trace` gives for the sequence ``evidence`` was drawn
        from, bit for bit, read after the events where ``read`` is true
        (every event when None). Here: the trace of the events."""
        return self._replay(evidence, read, self.update_one)

    def _replay(
        self, steps: Iterable[Any], reads: Iterable[bool] | None, step: Callable[[Any], None]
    ) -> np.ndarray:
        """Reset, ``step`` each item of ``steps`` and read lambdas() after
        those whose ``reads`` entry is true (every one when None): the one
        loop behind :meth:`trace` and :meth:`trace_evidence`."""
        self.reset()
        skills = self._skills
        rows = []
        if reads is None:
            reads = itertools.repeat(True)
        else:
            steps = list(steps)
            reads = _checked_reads(reads, len(steps))
        for item, read in zip(steps, reads):
            step(item)
            if read:
                current = self.lambdas()
                rows.append([current[skill] for skill in skills])
        return np.asarray(rows, dtype=float).reshape(len(rows), len(skills))


class Ring:
    """The last ``nu`` per-event values: ``push`` stores one and returns the
    one that left the window (None while the window fills). Every windowed
    recognizer keeps its own running sums over what enters and leaves, so
    this is the one ring buffer they share."""

    def __init__(self, nu: int):
        self._slots: list[Any] = [None] * nu
        self._next = 0

    def push(self, value: Any) -> Any:
        leaving = self._slots[self._next]
        self._slots[self._next] = value
        self._next = (self._next + 1) % len(self._slots)
        return leaving

    def values(self) -> list[Any]:
        """What the window holds, in slot order (None for empty slots)."""
        return list(self._slots)


class _Windowed(Recognizer):
    """A recognizer with a window of ``nu`` events. Its trained state does
    not depend on nu, so :meth:`with_nu` rebuilds it with another window
    from the constructor arguments (``_arguments``), sharing the trained
    state (read only): choosing nu on validation runs costs no retraining."""

    nu: int

    @abc.abstractmethod
    def _arguments(self) -> tuple[tuple[Any, ...], dict[str, Any]]:
        """The constructor's positional and keyword arguments, but nu."""

    def with_nu(self: _WindowedT, nu: int) -> _WindowedT:
        """The same trained state with window ``nu`` (events)."""
        args, kwargs = self._arguments()
        # Each kind's constructor takes its _arguments() and nu.
        make: Callable[..., _WindowedT] = type(self)
        return make(*args, nu=nu, **kwargs)


_WindowedT = TypeVar("_WindowedT", bound=_Windowed)
