"""Behaviour recognizers: the responsibility signal lambda of every skill, online.

Section IV of Billing, Hellstrom and Janlert, "Behavior Recognition for
Learning from Demonstration", plus the paper's AANN baseline and two
recognizers of this project's own that do not lag a window behind: a Bayes
filter on each skill's PSL predictions (kept, not robust) and the PSLH
filter (:class:`PSLHFilter`: PSLH's hypothesis activations as the emissions
of a switching filter; robust, see docs/recognition.md). All share one
online interface, in the style of river:

- construct from trained state, or ``Recognizer.train(demos, **params)`` with
  ``demos = {skill: [sequence, ...]}`` (each demonstration its own sequence);
- ``update_one(event)`` for each event of the observed sequence;
- ``lambdas() -> {skill: float}`` at any time: normalized over the skills
  (lambda / sum of lambda; uniform when every lambda is 0), so every value lies
  in [0, 1] and they sum to 1;
- ``reset()`` before a new sequence; ``skills``; ``to_dict()`` /
  ``from_dict()`` as versioned JSON-able dicts (never pickle).

Events are hashable symbols; nothing here knows what they mean. The paper
computes lambda at every stage, i.e. reads it after each observation event;
``trace(sequence, read_after=...)`` does that. The window ``nu`` counts
events, not stages (a stage is one action and one observation: nu events are
nu / 2 stages); a caller that thinks in stages converts.

Skills must be strings or integers so that the state is JSON.

Bad parameters and bad saved state raise :class:`RecognizerError` (a
ValueError) with one sentence saying what is wrong; ``psl`` is pure and does
not know the driver's error types, so the command line wraps it.

Examples
--------
>>> demos = {"ab": ["ABABABAB"], "cd": ["CDCDCDCD"]}
>>> recognizer = PSLEComparison.train(demos, nu=4)
>>> for event in "ABAB":
...     recognizer.update_one(event)
>>> recognizer.lambdas()
{'ab': 1.0, 'cd': 0.0}

One module per recognizer: :mod:`~psl.recognizers.base` (the interface and
the shared helpers), :mod:`~psl.recognizers.psle`,
:mod:`~psl.recognizers.pslh`, :mod:`~psl.recognizers.aann`,
:mod:`~psl.recognizers.bayes`, :mod:`~psl.recognizers.pslh_filter`,
:mod:`~psl.recognizers.switching` (the filters' prediction step) and
:mod:`~psl.recognizers.checks` (the conformance check every recognizer
passes, :func:`check_recognizer`). Everything is importable from
``psl.recognizers`` itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from psl.recognizers.aann import AANNComparison, stage_vectors
from psl.recognizers.base import (
    FORMAT,
    FORMAT_VERSION,
    Event,
    Recognizer,
    RecognizerError,
    Ring,
    Skill,
    normalized,
)
from psl.recognizers.bayes import BayesFilterComparison
from psl.recognizers.checks import check_recognizer
from psl.recognizers.psle import PSLEComparison
from psl.recognizers.pslh import PSLHComparison, activation_counts
from psl.recognizers.pslh_filter import PSLHFilter
from psl.recognizers.switching import switching_prior

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "RECOGNIZERS",
    "AANNComparison",
    "BayesFilterComparison",
    "Event",
    "PSLEComparison",
    "PSLHComparison",
    "PSLHFilter",
    "Recognizer",
    "RecognizerError",
    "Ring",
    "Skill",
    "activation_counts",
    "check_recognizer",
    "from_dict",
    "normalized",
    "stage_vectors",
    "switching_prior",
]

RECOGNIZERS: dict[str, type[Recognizer]] = {
    cls.kind: cls
    for cls in (PSLEComparison, PSLHComparison, AANNComparison, BayesFilterComparison, PSLHFilter)
}


def from_dict(state: Mapping[str, Any], **kwargs: Any) -> Recognizer:
    """Load any recognizer saved by ``to_dict`` by its ``kind``; ``kwargs``
    go to that kind's from_dict (AANN needs ``featurize``)."""
    if not isinstance(state, Mapping):
        raise RecognizerError(f"recognizer state must be a JSON object, got {type(state).__name__}")
    kind = state.get("kind")
    if kind not in RECOGNIZERS:
        raise RecognizerError(f"unknown recognizer kind {kind!r}; known: {sorted(RECOGNIZERS)}")
    return RECOGNIZERS[kind].from_dict(state, **kwargs)
