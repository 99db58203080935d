"""PSLE-Comparison (eq. 2-3 of the paper): prediction performance of one
PSL library per skill over a window of nu events."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from psl.learner import PSL
from psl.recognizers.base import (
    Event,
    Ring,
    Skill,
    _check_demos,
    _check_nu,
    _field,
    _libraries_from_dict,
    _libraries_to_dict,
    _skill_libraries,
    _Windowed,
)


class PSLEComparison(_Windowed):
    """PSLE-Comparison, eq. 2-3: prediction performance of one library per skill.

    Each skill beta has its own PSL library H_beta, trained on beta's
    demonstrations and frozen. At position i, Delta_i = 0 when H_beta's
    prediction of e_i (Algorithm 2, from the history of the observed sequence
    before e_i) equals e_i, else 1. A position where H_beta makes no
    prediction at all (no hypothesis matches) counts as wrong: the skill has
    nothing to say there, which is evidence against it. The first event of a
    sequence has no history, hence no prediction, hence counts as wrong for
    every skill alike.

    raw lambda_beta = (number of right predictions among the last nu events)
    / nu, as eq. 2 (divided by nu also while fewer than nu events have been
    seen; normalization over the skills makes that scale irrelevant).
    O(1) per event and skill beyond the library's own prediction: a ring
    buffer of Delta and a running sum.

    Parameters
    ----------
    libraries : {skill: psl.PSL}
        Trained libraries; each is only read (through ``tracker()``).
    nu : int
        Window length in events.
    """

    kind = "psle"

    def __init__(self, libraries: Mapping[Skill, PSL], *, nu: int):
        super().__init__(libraries)
        self.nu = _check_nu(nu)
        self._libraries = dict(libraries)
        self._trackers = [self._libraries[skill].tracker() for skill in self._skills]
        self.reset()

    @classmethod
    def train(
        cls,
        demos: Mapping[Skill, Iterable[Sequence[Event]]],
        *,
        nu: int,
        counting: str = "paper",
        max_length: int | None = None,
    ) -> PSLEComparison:
        """Train one library per skill (PSL parameters ``counting``, ``max_length``)."""
        _check_nu(nu)
        return cls(_skill_libraries(_check_demos(demos), counting, max_length), nu=nu)

    @property
    def libraries(self) -> dict[Skill, PSL]:
        """The frozen library of every skill."""
        return dict(self._libraries)

    def _arguments(self) -> tuple[tuple[Any, ...], dict[str, Any]]:
        return (self._libraries,), {}

    def reset(self) -> None:
        for tracker in self._trackers:
            tracker.reset()
        self._ring = Ring(self.nu)
        self._right = [0] * len(self._skills)  # right predictions in the window, exact

    def update_one(self, event: Event) -> None:
        right = []
        for tracker in self._trackers:
            prediction = tracker.predict()
            right.append(1 if prediction is not None and prediction == event else 0)
            tracker.push(event)
        leaving = self._ring.push(right)
        for i, value in enumerate(right):
            self._right[i] += value - (leaving[i] if leaving is not None else 0)

    def raw_lambdas(self) -> dict[Skill, float]:
        return {skill: count / self.nu for skill, count in zip(self._skills, self._right)}

    def right_predictions(self, sequence: Iterable[Event]) -> np.ndarray:
        """1 - Delta at every event of ``sequence`` for every skill: an int
        array (events, skills). It does not depend on nu, so one pass serves
        every window (:meth:`windowed_trace`). Resets the recognizer."""
        self.reset()
        events = list(sequence)
        # Each library's column in one pass (the trackers are independent).
        columns = [
            [
                1 if prediction is not None and prediction == event else 0
                for prediction, event in zip(tracker.predictions(events), events)
            ]
            for tracker in self._trackers
        ]
        self.reset()
        right: np.ndarray = (
            np.array(columns, dtype=np.int64).reshape(len(self._skills), len(events)).T
        )
        return right

    @staticmethod
    def windowed_trace(right: np.ndarray, nu: int, read: np.ndarray | None = None) -> np.ndarray:
        """What :meth:`trace` gives with window ``nu`` (events), from
        :meth:`right_predictions`, read at the events where the boolean
        array ``read`` is true (every event when None); equal to it up to
        float rounding."""
        nu = _check_nu(nu)
        right = np.asarray(right, dtype=np.int64)
        cumulative = np.vstack(
            [np.zeros((1, right.shape[1]), dtype=np.int64), np.cumsum(right, axis=0)]
        )
        ends = np.arange(1, len(right) + 1)
        counts = cumulative[ends] - cumulative[np.maximum(ends - nu, 0)]
        if read is not None:
            counts = counts[np.asarray(read, dtype=bool)]
        raw = counts / nu
        total = raw.sum(axis=1, keepdims=True)
        uniform = np.full_like(raw, 1.0 / right.shape[1])
        with np.errstate(invalid="ignore", divide="ignore"):
            trace: np.ndarray = np.where(total > 0, raw / np.where(total > 0, total, 1.0), uniform)
        return trace

    def _state(self) -> dict[str, Any]:
        return {"nu": self.nu, "libraries": _libraries_to_dict(self._libraries)}

    @classmethod
    def from_dict(cls, state: Mapping[str, Any]) -> PSLEComparison:
        skills = cls._check_header(state)
        nu = _field(state, "nu", int, "psle state")
        libraries = _libraries_from_dict(skills, state.get("libraries"), "psle state")
        return cls(libraries, nu=nu)
