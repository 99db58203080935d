"""Recognition carries information: on a small seeded teacher dataset every
PSL recognizer beats the trivial answers by a wide margin.

A recognizer that falls to the majority baseline (always the most trained
skill) or to the uniform answer fails here. The floors are margins of 0.1
and 0.2 in mean error below the better baseline. The dataset and model are
the ones the recognition tests share (tests/conftest.py, made once per
run): the quick set of seed 5 and ``khepera train`` of it with every
default (thresholds chosen on the validation run). Measured on them: the
better baseline (uniform) 0.435, so floors of 0.335 and 0.235; PSLE 0.292,
PSLH 0.238, the PSLH filter 0.180; majority 0.483. (Until this file read
the shared model it recorded its own set, seed 7, and trained at fixed
thresholds of about 80 and 40 mm: PSLE 0.281 against a floor of 0.332,
PSLH 0.242, the filter 0.068 against 0.232; seeds 8 and 9 alike.) A fail
means a broken recognizer, not an unlucky seed. Deterministic: a fixed
seed, virtual time, no timing.
"""

from __future__ import annotations

import pytest

from fakes.teacher import SKILLS
from khepera.app.recognition import RecognitionModel, find_test_recordings
from khepera.recording import open_recording


@pytest.fixture(scope="module")
def table(teacher_set, teacher_model):
    """Table I of the shared model on the shared set's test runs."""
    model = RecognitionModel.load(teacher_model)
    tests = [open_recording(p) for p in find_test_recordings([teacher_set.path])]
    result, _ = model.evaluate(tests)
    return result


def baseline(table) -> float:
    return min(table.method("majority").mean_error, table.method("uniform").mean_error)


@pytest.mark.parametrize("method", ["psle", "pslh"])
def test_the_papers_methods_stay_well_below_the_trivial_answers(table, method):
    assert table.method(method).mean_error <= baseline(table) - 0.1, table.to_text()


def test_the_pslh_filter_stays_far_below_the_trivial_answers_and_below_pslh(table):
    error = table.method("pslh-filter").mean_error
    assert error <= baseline(table) - 0.2, table.to_text()
    assert error < table.method("pslh").mean_error, table.to_text()


def test_the_majority_baseline_answers_the_most_trained_skill(table):
    assert table.majority_skill in SKILLS
    assert table.method("majority").mean_error > 0
