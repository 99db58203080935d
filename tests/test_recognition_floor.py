"""Recognition carries information: on a small seeded teacher dataset every
PSL recognizer beats the trivial answers by a wide margin.

A recognizer that falls to the majority baseline (always the most trained
skill) or to the uniform answer fails here. The floors are margins of 0.1
and 0.2 in mean error below the better baseline; the recognizers clear
them by 0.04 to 0.2 more on this seed and on seeds 8-11 (measured when the
test was written), so a fail means a broken recognizer, not an unlucky
seed. With PSLE's cap on its hypotheses chosen on the validation run
(re-measured: seeds 7, 8, 9 give PSLE 0.281, 0.280, 0.262 against a floor
of 0.332-0.334, PSLH 0.242, 0.194, 0.231, the PSLH filter 0.068, 0.085,
0.104 against 0.232-0.234), the margins still hold. Deterministic: a fixed
seed, virtual time, no timing.
"""

from __future__ import annotations

import pytest

from fakes.teacher import SKILLS
from khepera.app.dataset import Recipe, record_dataset
from khepera.app.recognition import find_test_recordings, split_for_training, train_model
from khepera.recording import load_demonstrations, open_recording

#: Small: about 2 minutes of demonstration, recorded in a few seconds.
SMALL = Recipe(
    load_runs=2,
    corridor_minutes=0.6,
    unload_runs=2,
    task_runs=1,
    validation_runs=1,
    test_runs=3,
    short=True,
)
#: Thresholds at about 80 and 40 mm, where the observations carry information
#: (the default 39 / 20 mm read far almost everywhere in the corridor).
INFORMATIVE = (100, 190)


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    root = tmp_path_factory.mktemp("small-teacher-set")
    record_dataset(root, seed=7, recipe=SMALL)
    train_files, validation_files = split_for_training([root])
    model = train_model(
        load_demonstrations(train_files),
        [open_recording(p) for p in validation_files],
        methods=["psle", "pslh", "pslh-filter"],
        skills=SKILLS,
        thresholds=INFORMATIVE,
    )
    tests = [open_recording(p) for p in find_test_recordings([root])]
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
