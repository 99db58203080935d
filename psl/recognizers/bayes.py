"""A recursive Bayesian filter over skills on each skill's PSL predictions
(beyond the paper): lambda without a window."""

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
    _check_demos,
    _field,
    _libraries_from_dict,
    _libraries_to_dict,
    _skill_libraries,
)
from psl.recognizers.switching import switching_prior


class BayesFilterComparison(Recognizer):
    """A recursive Bayesian filter over skills: lambda without a window.

    The paper's discussion notes that a windowed lambda lags nu events behind
    the behaviour. Here the skill being performed is the hidden state of a
    hidden Markov model, and lambda is its filtered posterior
    P(skill at t | e_1..e_t), updated in O(skills) per event:

    - transition (sticky): the skill stays with probability 1 - s and
      switches to each other skill with probability s / (K - 1), s =
      ``switch_probability``, K the number of skills (no switching when K = 1);
    - emission: P(e_t | beta) = max(p_beta(e_t), epsilon) ** tempering, with
      p_beta = skill beta's PSL library's predictive distribution of the next
      event from the observed history (``tracker.predict_proba``). The floor
      ``epsilon`` keeps an event that beta's library does not predict from
      ruling beta out for good; ``tempering`` in (0, 1] flattens PSL's often
      overconfident probabilities (1 = plain Bayes);
    - the posterior is normalized at each step, starting from the uniform
      prior at each reset.

    Each library is trained like PSLE's: one per skill, on that skill's
    demonstrations. lambdas() is the posterior itself.
    """

    kind = "bayes"

    def __init__(
        self,
        libraries: Mapping[Skill, PSL],
        *,
        switch_probability: float = 0.01,
        epsilon: float = 1e-3,
        tempering: float = 1.0,
    ):
        super().__init__(libraries)
        if not (isinstance(switch_probability, (int, float)) and 0 <= switch_probability <= 1):
            raise RecognizerError(
                f"switch_probability must be a probability in [0, 1], got {switch_probability!r}"
            )
        if not (isinstance(epsilon, (int, float)) and 0 < epsilon <= 1):
            raise RecognizerError(f"epsilon must be in (0, 1], got {epsilon!r}")
        if not (isinstance(tempering, (int, float)) and 0 < tempering <= 1):
            raise RecognizerError(f"tempering must be in (0, 1], got {tempering!r}")
        self.switch_probability = float(switch_probability)
        self.epsilon = float(epsilon)
        self.tempering = float(tempering)
        self._libraries = dict(libraries)
        self._trackers = [self._libraries[skill].tracker() for skill in self._skills]
        self.reset()

    @classmethod
    def train(
        cls,
        demos: Mapping[Skill, Iterable[Sequence[Event]]],
        *,
        switch_probability: float = 0.01,
        epsilon: float = 1e-3,
        tempering: float = 1.0,
        counting: str = "paper",
        max_length: int | None = None,
    ) -> BayesFilterComparison:
        """Train one library per skill; filter parameters as in the class."""
        return cls(
            _skill_libraries(_check_demos(demos), counting, max_length),
            switch_probability=switch_probability,
            epsilon=epsilon,
            tempering=tempering,
        )

    @property
    def libraries(self) -> dict[Skill, PSL]:
        """The frozen library of every skill."""
        return dict(self._libraries)

    def with_parameters(self, **parameters: float) -> BayesFilterComparison:
        """The same libraries with some of ``switch_probability``, ``epsilon``,
        ``tempering`` changed (no retraining)."""
        current = {
            "switch_probability": self.switch_probability,
            "epsilon": self.epsilon,
            "tempering": self.tempering,
        }
        unknown = set(parameters) - set(current)
        if unknown:
            raise RecognizerError(
                f"the Bayes filter has no parameter {min(unknown)!r}; it has {sorted(current)}"
            )
        return BayesFilterComparison(self._libraries, **(current | parameters))

    def reset(self) -> None:
        for tracker in self._trackers:
            tracker.reset()
        count = len(self._skills)
        self._posterior = [1.0 / count] * count

    def update_one(self, event: Event) -> None:
        self._filter(self._predicted(event))

    def _predicted(self, event: Event) -> list[float]:
        """p_beta(event) of every skill's library, then the event is pushed."""
        probabilities = []
        for tracker in self._trackers:
            probabilities.append(tracker.predict_proba().get(event, 0.0))
            tracker.push(event)
        return probabilities

    def _filter(self, probabilities: Sequence[float]) -> None:
        """One step of the filter on the libraries' p_beta of the event."""
        prior = switching_prior(self._posterior, self.switch_probability)
        epsilon, tempering = self.epsilon, self.tempering
        weighted = [p * max(q, epsilon) ** tempering for p, q in zip(prior, probabilities)]
        total = math.fsum(weighted)
        # total > 0: every prior term is > 0 unless s = 0 froze a skill at 0,
        # and at least one skill keeps mass because the posterior sums to 1.
        self._posterior = [w / total for w in weighted]

    def evidence(self, sequence: Iterable[Event]) -> list[list[float]]:
        """p_beta(e_i) of every skill's library at every event of
        ``sequence`` (the probability it gave the event that came): it does
        not depend on the filter's parameters. Resets the recognizer."""
        self.reset()
        events = list(sequence)
        # Each library's column in one pass (the trackers are independent).
        columns = [tracker.probabilities(events) for tracker in self._trackers]
        self.reset()
        return [list(row) for row in zip(*columns)]

    def trace_evidence(
        self, evidence: Sequence[Sequence[float]], read: Sequence[bool] | None = None
    ) -> np.ndarray:
        """:meth:`trace` from :meth:`evidence`, bit for bit: the same filter
        steps, without asking the libraries again."""
        return self._replay(evidence, read, self._filter)

    def raw_lambdas(self) -> dict[Skill, float]:
        return dict(zip(self._skills, self._posterior))

    def _state(self) -> dict[str, Any]:
        return {
            "switch_probability": self.switch_probability,
            "epsilon": self.epsilon,
            "tempering": self.tempering,
            "libraries": _libraries_to_dict(self._libraries),
        }

    @classmethod
    def from_dict(cls, state: Mapping[str, Any]) -> BayesFilterComparison:
        skills = cls._check_header(state)
        params = {
            key: _field(state, key, (int, float), "bayes state")
            for key in ("switch_probability", "epsilon", "tempering")
        }
        libraries = _libraries_from_dict(skills, state.get("libraries"), "bayes state")
        return cls(libraries, **params)
