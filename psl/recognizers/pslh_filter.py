"""The PSLH filter (beyond the paper): PSLH's hypothesis activations as the
emissions of a switching filter; lambda without a window, robust to noise."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from psl.learner import PSL
from psl.recognizers.base import (
    Event,
    Recognizer,
    RecognizerError,
    Skill,
    _best_correct_ids,
    _field,
)
from psl.recognizers.pslh import PSLHComparison
from psl.recognizers.switching import switching_prior


def _check_filter_parameters(switch_probability: Any, tempering: Any, pseudo_count: Any) -> None:
    if (
        isinstance(switch_probability, bool)
        or not isinstance(switch_probability, (int, float))
        or not 0 < switch_probability < 1
    ):
        raise RecognizerError(
            f"switch_probability must be a probability in (0, 1), got {switch_probability!r}"
        )
    if (
        isinstance(tempering, bool)
        or not isinstance(tempering, (int, float))
        or not (math.isfinite(tempering) and tempering > 0)
    ):
        raise RecognizerError(f"tempering must be a finite number > 0, got {tempering!r}")
    if (
        isinstance(pseudo_count, bool)
        or not isinstance(pseudo_count, (int, float))
        or not (math.isfinite(pseudo_count) and pseudo_count > 0)
    ):
        raise RecognizerError(f"pseudo_count must be a finite number > 0, got {pseudo_count!r}")


class PSLHFilter(Recognizer):
    """PSLH's evidence in a switching filter: lambda without a window.

    The skill being performed is the hidden state of a hidden Markov model
    and lambda is its filtered posterior P(skill at t | e_1..e_t), as in
    :class:`BayesFilterComparison`; what differs is the emission. At every
    position the observed symbol is b(i), PSLH's best correct hypothesis of
    the one library H trained on every skill (or "none" when no hypothesis
    of H explains e_i), and the emission of skill beta is how often beta's
    demonstrations produced that symbol, with ``pseudo_count`` alpha added
    to every count (Laplace's rule for alpha = 1):

        P(b | beta) = (n_beta(b) + alpha) / (N_beta + alpha * (|H| + 1))

    with n_beta and N_beta exactly PSLH's activation counts and positions
    (n_beta(none) = N_beta - sum_h n_beta(h)). The evidence per position is
    raised to ``tempering`` tau (consecutive positions are far from
    independent, so an untempered product would be overconfident), and the
    skill switches with probability s (``switch_probability``), to each
    other skill alike.

    Why it is robust where a filter on each skill's own predictive
    probabilities is not: every skill is judged by the same hypotheses, by
    frequencies counted on its demonstrations, never by one library's
    confidence that an event cannot happen. So the evidence of one position
    for beta against gamma is bounded, |tau * log(P(b | beta) / P(b |
    gamma))| <= tau * log((N_max + alpha (|H| + 1)) / alpha) (the counts
    are smoothed), and with s > 0 the prior of every skill after the
    transition is at least s / (K - 1): no skill's posterior can be driven
    to a value it cannot come back from in a bounded number of positions.
    Sensor noise changes which hypotheses are active, not how confident any
    one is, so it moves the evidence in proportion (docs/recognition.md).

    O(skills) per event: one ``best_correct`` of H's tracker and one
    lookup per skill. A :class:`PSLHComparison`'s trained state is shared
    as is (``from_pslh``).

    Parameters
    ----------
    library, activations, positions :
        As :class:`PSLHComparison` (H, n_beta(h), N_beta); only read.
    switch_probability : float in (0, 1)
    tempering : float > 0
    pseudo_count : float > 0
    """

    kind = "pslh-filter"

    def __init__(
        self,
        library: PSL,
        activations: Mapping[Skill, Mapping[int, int]],
        positions: Mapping[Skill, int],
        *,
        switch_probability: float = 0.001,
        tempering: float = 0.5,
        pseudo_count: float = 1.0,
    ):
        super().__init__(activations)
        _check_filter_parameters(switch_probability, tempering, pseudo_count)
        # PSLH validates the counts against the library (and costs nothing more).
        PSLHComparison(library, activations, positions, nu=1)
        self.switch_probability = float(switch_probability)
        self.tempering = float(tempering)
        self.pseudo_count = float(pseudo_count)
        self._library = library
        self._activations = {skill: dict(activations[skill]) for skill in self._skills}
        self._positions = {skill: positions[skill] for skill in self._skills}
        # The emission weights of "none", of every hypothesis id some skill
        # activated, and of the ids no skill activated (the smoothed floor).
        none = [self._positions[s] - sum(self._activations[s].values()) for s in self._skills]
        self._none = self._log_emission(none)
        ids = {h for counts in self._activations.values() for h in counts}
        self._by_id = {
            h: self._log_emission([self._activations[s].get(h, 0) for s in self._skills])
            for h in ids
        }
        self._unseen = self._log_emission([0] * len(self._skills))
        self._tracker = library.tracker()
        self.reset()

    def _log_emission(self, counts: Sequence[int]) -> np.ndarray:
        """tau * log P(symbol | beta) per skill, shifted so the largest is 0
        (the posterior is normalized, so a common factor changes nothing)."""
        symbols = len(self._library) + 1
        values = np.array(
            [
                math.log(
                    (count + self.pseudo_count) / (self._positions[s] + self.pseudo_count * symbols)
                )
                for count, s in zip(counts, self._skills)
            ]
        )
        values *= self.tempering
        weights: np.ndarray = np.exp(values - values.max())
        return weights

    @classmethod
    def train(
        cls,
        demos: Mapping[Skill, Iterable[Sequence[Event]]],
        *,
        switch_probability: float = 0.001,
        tempering: float = 0.5,
        pseudo_count: float = 1.0,
        counting: str = "paper",
        max_length: int | None = None,
        unlabeled: Iterable[Sequence[Event]] = (),
    ) -> PSLHFilter:
        """Train H and count activations exactly as :meth:`PSLHComparison.train`."""
        pslh = PSLHComparison.train(
            demos, nu=1, counting=counting, max_length=max_length, unlabeled=unlabeled
        )
        return cls.from_pslh(
            pslh,
            switch_probability=switch_probability,
            tempering=tempering,
            pseudo_count=pseudo_count,
        )

    @classmethod
    def from_pslh(cls, pslh: PSLHComparison, **parameters: float) -> PSLHFilter:
        """A filter on a trained PSLH's H and activation counts (shared)."""
        return cls(pslh.library, pslh.activations, pslh.positions, **parameters)

    @property
    def library(self) -> PSL:
        """The shared library H."""
        return self._library

    def with_parameters(self, **parameters: float) -> PSLHFilter:
        """The same H and counts with some of ``switch_probability``,
        ``tempering``, ``pseudo_count`` changed (no retraining)."""
        current = {
            "switch_probability": self.switch_probability,
            "tempering": self.tempering,
            "pseudo_count": self.pseudo_count,
        }
        unknown = set(parameters) - set(current)
        if unknown:
            raise RecognizerError(
                f"the PSLH filter has no parameter {min(unknown)!r}; it has {sorted(current)}"
            )
        return PSLHFilter(
            self._library, self._activations, self._positions, **(current | parameters)
        )

    def reset(self) -> None:
        self._tracker.reset()
        self._posterior = np.full(len(self._skills), 1.0 / len(self._skills))

    def emission(self, event: Event) -> np.ndarray:
        """P(b(i) | beta) ** tau per skill for the next event, up to a common
        factor (the largest is 1); reads the history, does not push."""
        return self._emission_of(self._tracker.best_correct_id(event))

    def _emission_of(self, best: int | None) -> np.ndarray:
        """The emission of the symbol b(i) = ``best`` (None: no hypothesis)."""
        if best is None or best < 0:
            return self._none
        found = self._by_id.get(best)
        return self._unseen if found is None else found

    def update_one(self, event: Event) -> None:
        best = self._tracker.best_correct_id(event)
        self._tracker.push(event)
        self._filter(best)

    def _filter(self, best: int | None) -> None:
        """One step of the filter on the symbol b(i) = ``best``."""
        weights = self._emission_of(best)
        joint = np.asarray(switching_prior(self._posterior, self.switch_probability)) * weights
        # joint > 0: every prior term is >= s / (K - 1) > 0 and every weight > 0.
        self._posterior = joint / joint.sum()

    def evidence(self, sequence: Iterable[Event]) -> np.ndarray:
        """b(i) at every event of ``sequence`` (-1 where none), as
        :meth:`PSLHComparison.evidence`: it does not depend on the filter's
        parameters. Resets the recognizer."""
        self.reset()
        ids = _best_correct_ids(self._tracker, sequence)
        self.reset()
        return ids

    def trace_evidence(
        self, evidence: Sequence[int], read: Sequence[bool] | None = None
    ) -> np.ndarray:
        """:meth:`trace` from :meth:`evidence`, bit for bit: the same filter
        steps, without walking the library again."""
        return self._replay(np.asarray(evidence, dtype=np.int64).tolist(), read, self._filter)

    def raw_lambdas(self) -> dict[Skill, float]:
        return {skill: float(p) for skill, p in zip(self._skills, self._posterior)}

    def _state(self) -> dict[str, Any]:
        return {
            "switch_probability": self.switch_probability,
            "tempering": self.tempering,
            "pseudo_count": self.pseudo_count,
            "library": self._library.to_dict(),
            "positions": [self._positions[skill] for skill in self._skills],
            "activations": [
                sorted([hid, count] for hid, count in self._activations[skill].items())
                for skill in self._skills
            ],
        }

    @classmethod
    def from_dict(cls, state: Mapping[str, Any]) -> PSLHFilter:
        skills = cls._check_header(state)
        params = {
            key: _field(state, key, (int, float), "pslh-filter state")
            for key in ("switch_probability", "tempering", "pseudo_count")
        }
        pslh = PSLHComparison.from_dict(
            dict(state, kind=PSLHComparison.kind, nu=1, skills=list(skills))
        )
        return cls.from_pslh(pslh, **params)
