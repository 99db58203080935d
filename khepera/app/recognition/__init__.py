"""Behaviour recognition on the robot: train, save, load and run the
recognizers of :mod:`psl.recognizers` on recordings and live stages.

A *recognition model* is one versioned JSON file (gzip when its name ends in
``.gz``) holding the skill names, the discretizer the demonstrations were
recorded with, every recognizer's trained state and the window nu chosen for
each on validation runs (never on test runs). The same file serves
``recognize`` (live lambda), ``evaluate`` (Table I) and ``drive`` (PSL as the
controller: PSLH's library H, trained on every demonstration, is both the
forward and the inverse model, as the paper stresses).

Windows: the recognizers count nu in events; a stage is two events (u_k,
y_k), and lambda is read once per stage, after its observation. This package
speaks stages to people (``nu_stages``) and events to :mod:`psl`.

Two modules: :mod:`~khepera.app.recognition.model` (the model file, its
recognizers on recordings and live stages, the recordings a command names)
and :mod:`~khepera.app.recognition.training` (:func:`train_model` and its
steps). Everything is importable from ``khepera.app.recognition`` itself.
"""

from __future__ import annotations

from khepera.app.recognition.model import (
    DEFAULT_NU_STAGES,
    EVENTS_PER_STAGE,
    FORMAT,
    METHODS,
    PRIMARY_METHOD,
    VERSION,
    LiveRecognition,
    RecognitionModel,
    featurize,
    find_test_recordings,
    load_model,
    recording_files,
    rediscretized,
    split_for_training,
)
from khepera.app.recognition.training import (
    BAYES_SWITCH_CANDIDATES,
    BAYES_TEMPERING_CANDIDATES,
    FILTER_TEMPERING_START,
    FILTER_TEMPERING_STEP,
    NU_CANDIDATES_STAGES,
    PSLE_MAX_LENGTH_CANDIDATES,
    THRESHOLD_CANDIDATES,
    THRESHOLD_DISTANCES_MM,
    THRESHOLD_METHODS,
    psle_max_length,
    switch_rate,
    train_model,
)

# Re-exported: callers catch the model's errors from here.
from khepera.errors import ModelError

__all__ = [
    "BAYES_SWITCH_CANDIDATES",
    "BAYES_TEMPERING_CANDIDATES",
    "DEFAULT_NU_STAGES",
    "EVENTS_PER_STAGE",
    "FILTER_TEMPERING_START",
    "FILTER_TEMPERING_STEP",
    "FORMAT",
    "METHODS",
    "NU_CANDIDATES_STAGES",
    "PRIMARY_METHOD",
    "PSLE_MAX_LENGTH_CANDIDATES",
    "THRESHOLD_CANDIDATES",
    "THRESHOLD_DISTANCES_MM",
    "THRESHOLD_METHODS",
    "VERSION",
    "LiveRecognition",
    "ModelError",
    "RecognitionModel",
    "featurize",
    "find_test_recordings",
    "load_model",
    "psle_max_length",
    "recording_files",
    "rediscretized",
    "split_for_training",
    "switch_rate",
    "train_model",
]
