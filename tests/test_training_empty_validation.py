"""Choosing the PSLH filter's parameters on validation runs that hold no
stages: one sentence (ModelError), not the recognizer's error about a
switch probability of None."""

from __future__ import annotations

import numpy as np
import pytest

from khepera.app.recognition import training
from khepera.errors import ModelError
from psl import recognizers as rec


def test_validation_runs_without_stages_are_refused_in_one_sentence():
    pslh_filter = rec.PSLHFilter.train({"a": [["u", "y1", "u", "y2"]], "b": [["u", "y3"]]})
    empty_run = ([], np.empty((0, 2)))
    with pytest.raises(ModelError, match="validation runs hold no stages"):
        training._choose_pslh_filter(pslh_filter, [empty_run], say=lambda message: None)
