"""Predictive Sequence Learning (PSL) and hypothesis activation.

Pure sequence learning over hashable events; nothing here knows of robots.

- :class:`PSL`: the learner of the paper's Algorithm 1, online
  (``learn_one``, ``predict_one``, ``predict_proba_one``, ``reset``, ``fit``),
  with the counting policies ``"paper"``, ``"reference"`` and ``"support"``.
- :class:`Tracker` (``model.tracker()``): read-only predictions and best
  correct hypotheses over a frozen library.
- :func:`activation`, :func:`activation_histogram`: Algorithm 3.
- :mod:`psl.oracle`: a literal scan-everything Algorithm 1, the test oracle.
- Save/load as versioned JSON (:meth:`PSL.save`, :meth:`PSL.load`);
  :class:`ModelFormatError` when a file is not a valid library.
"""

from psl.activation import activation, activation_histogram
from psl.errors import ModelFormatError
from psl.learner import COUNTING_POLICIES, PSL, Hypothesis, Tracker, backoff_proba
from psl import modelfile, oracle  # noqa: E402  (after the learner they build on)

__all__ = [
    "COUNTING_POLICIES",
    "PSL",
    "Hypothesis",
    "Tracker",
    "ModelFormatError",
    "activation",
    "activation_histogram",
    "backoff_proba",
    "modelfile",
    "oracle",
]
