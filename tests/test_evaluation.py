"""Section V-A statistics against literal loops, Table I rendering, choose_nu."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from psl.evaluation import (
    BASELINE_DEFINITION,
    baseline_signals,
    majority_skill,
    minimize_compass,
    VARIANCE_DEFINITION,
    EvaluationError,
    choose,
    choose_nu,
    evaluate,
    mean_error,
    method_result,
    paired_t_test,
    recognition_error,
)

SKILLS = ["load", "corridor", "unload"]


def random_rows(rng, stages, skills=3):
    """Rows summing to 1, as normalized lambdas and templates do."""
    rows = rng.random((stages, skills))
    return rows / rows.sum(axis=1, keepdims=True)


def literal_statistics(signals, templates):
    """Mean error, per-skill errors and variance by plain loops."""
    per_demo, per_skill, variances = [], [[] for _ in SKILLS], []
    for signal, template in zip(signals, templates):
        errors = [
            abs(signal[k][b] - template[k][b])
            for k in range(len(template))
            for b in range(len(SKILLS))
        ]
        m = sum(errors) / len(errors)
        per_demo.append(m)
        variances.append(sum((e - m) ** 2 for e in errors) / len(errors))
        for b in range(len(SKILLS)):
            column = [abs(signal[k][b] - template[k][b]) for k in range(len(template))]
            per_skill[b].append(sum(column) / len(column))
    return (
        sum(per_demo) / len(per_demo),
        [sum(c) / len(c) for c in per_skill],
        sum(variances) / len(variances),
        per_demo,
    )


@settings(max_examples=40)
@given(seed=st.integers(0, 2**32 - 1), demos=st.integers(1, 5))
def test_statistics_equal_literal_loops(seed, demos):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(1, 30, size=demos)
    templates = [random_rows(rng, n) for n in lengths]
    signals = [random_rows(rng, n) for n in lengths]
    result = method_result("m", signals, templates, SKILLS)
    mean, per_skill, variance, per_demo = literal_statistics(signals, templates)
    assert result.mean_error == pytest.approx(mean, abs=1e-12)
    assert [result.per_skill[s] for s in SKILLS] == pytest.approx(per_skill, abs=1e-12)
    assert result.variance == pytest.approx(variance, abs=1e-12)
    assert list(result.per_demonstration) == pytest.approx(per_demo, abs=1e-12)
    assert mean_error(signals, templates) == pytest.approx(mean, abs=1e-12)


def test_each_demonstration_weighs_the_same_whatever_its_length():
    short_template, long_template = np.array([[1.0, 0.0, 0.0]]), np.tile([0.0, 1.0, 0.0], (99, 1))
    # Wrong on the one-stage run (error 2/3 per stage), right on the long one.
    signals = [np.array([[0.0, 1.0, 0.0]]), long_template.copy()]
    result = method_result("m", signals, [short_template, long_template], SKILLS)
    assert result.mean_error == pytest.approx((2 / 3 + 0) / 2)
    assert result.per_skill == pytest.approx({"load": 0.5, "corridor": 0.5, "unload": 0.0})


@given(
    hnp.arrays(float, (4, 3), elements=st.floats(0, 1)),
    hnp.arrays(float, (4, 3), elements=st.floats(0, 1)),
)
def test_recognition_error_is_the_absolute_difference(a, b):
    np.testing.assert_array_equal(recognition_error(a, b), np.abs(a - b))


@pytest.mark.parametrize(
    "signal, template, message",
    [
        (np.zeros((3, 3)), np.zeros((4, 3)), "3 stages, the template 4"),
        (np.zeros((3, 2)), np.zeros((3, 3)), "2 skill columns, expected 3"),
        (np.full((3, 3), np.nan), np.zeros((3, 3)), "non-finite"),
        (np.full((3, 3), 1.5), np.zeros((3, 3)), "outside \\[0, 1\\]"),
        (np.zeros(3), np.zeros((3, 3)), "shape \\(3,\\)"),
    ],
)
def test_signals_that_do_not_fit_their_template_are_refused(signal, template, message):
    with pytest.raises(EvaluationError, match=message):
        recognition_error(signal, template)


def test_a_bad_run_is_named_by_method_and_demonstration():
    templates = [np.eye(3), np.eye(3)]
    with pytest.raises(EvaluationError, match="method 'pslh', test demonstration 1: .*2 stages"):
        method_result("pslh", [np.eye(3), np.eye(3)[:2]], templates, SKILLS)


def test_excluded_stages_are_left_out_of_every_statistic():
    template = np.array([[1.0, 0.0, 0.0], [np.nan] * 3, [0.0, 0.0, 1.0]])
    signal = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    result = method_result("m", [signal], [template], SKILLS)
    assert result.mean_error == pytest.approx(2 / 6)
    assert result.per_skill == pytest.approx({"load": 0.0, "corridor": 0.5, "unload": 0.5})
    assert mean_error([signal], [template]) == pytest.approx(2 / 6)
    with pytest.raises(EvaluationError, match="every stage of the template is excluded"):
        method_result("m", [signal], [np.full((3, 3), np.nan)], SKILLS)
    half = template.copy()
    half[1, 0] = 0.5
    with pytest.raises(EvaluationError, match="outside a row of NaN \\(stage 1\\)"):
        method_result("m", [signal], [half], SKILLS)


def two_methods(demos=6, seed=0):
    rng = np.random.default_rng(seed)
    templates = [np.eye(3)[[(k // 5) % 3 for k in range(20)]] for _ in range(demos)]
    good = [np.clip(t * 0.8 + 0.2 / 3 + rng.normal(0, 0.01, t.shape), 0, 1) for t in templates]
    bad = [random_rows(rng, len(t)) for t in templates]
    return templates, {"pslh": good, "aann": bad}


def test_paired_t_test_is_scipys_ttest_rel_on_per_demonstration_errors():
    from scipy import stats

    templates, signals = two_methods()
    table = evaluate(signals, templates, SKILLS)
    (test,) = table.tests
    a = np.array(table.method("pslh").per_demonstration)
    b = np.array(table.method("aann").per_demonstration)
    d = a - b
    t = d.mean() / (d.std(ddof=1) / math.sqrt(len(d)))
    assert test.statistic == pytest.approx(t)
    assert test.p_value == pytest.approx(2 * stats.t.sf(abs(t), len(d) - 1))
    assert test.mean_difference < 0 and test.p_value < 0.01  # the good method is better


def test_paired_t_test_needs_two_demonstrations_and_equal_counts():
    templates, signals = two_methods(demos=1)
    table = evaluate(signals, templates, SKILLS)
    assert table.tests == ()  # not asked for: only one demonstration
    with pytest.raises(EvaluationError, match="at least 2 test demonstrations"):
        evaluate(signals, templates, SKILLS, tests=True)
    longer_templates, longer = two_methods(demos=3)
    one = method_result("a", signals["pslh"], templates, SKILLS)
    three = method_result("b", longer["pslh"], longer_templates, SKILLS)
    with pytest.raises(EvaluationError, match="same"):
        paired_t_test(one, three)


def test_identical_methods_have_no_t_statistic_rather_than_nan():
    templates, signals = two_methods()
    table = evaluate({"psle": signals["pslh"], "pslh": signals["pslh"]}, templates, SKILLS)
    (test,) = table.tests
    assert test.statistic is None and test.p_value is None and test.mean_difference == 0
    assert "t undefined" in table.to_text()
    json.dumps(table.to_dict(), allow_nan=False)


def test_table_renders_like_table_i_and_as_json():
    templates, signals = two_methods()
    table = evaluate(signals, templates, SKILLS, nu={"pslh": 40, "aann": 10})
    text = str(table)
    assert "PSLH-Comparison" in text and "AANN-Comparison" in text
    assert f"{table.method('pslh').mean_error:.3f}" in text
    assert f"{table.method('aann').per_skill['unload']:.3f}" in text
    assert VARIANCE_DEFINITION in text
    data = json.loads(json.dumps(table.to_dict(), allow_nan=False))
    assert data["methods"]["pslh"]["mean_error"] == table.method("pslh").mean_error
    assert data["methods"]["aann"]["per_skill"].keys() == set(SKILLS)
    assert data["methods"]["pslh"]["nu"] == 40
    assert data["variance_definition"] == VARIANCE_DEFINITION
    assert data["tests"][0]["p_value"] == table.tests[0].p_value
    with pytest.raises(KeyError, match="no method 'psle'"):
        table.method("psle")


def test_choose_nu_sees_only_validation_runs_and_picks_the_lowest_error():
    seen = []

    def score(nu, runs):
        seen.append(runs)
        return abs(nu - 30) / 100

    choice = choose_nu([10, 20, 30, 40], "validation", score)
    assert choice.nu == 30
    assert choice.scores == {10: 0.2, 20: 0.1, 30: 0.0, 40: 0.1}
    assert seen == ["validation"] * 4


def test_choose_nu_breaks_ties_towards_the_shorter_window():
    assert choose_nu([40, 20, 60], None, lambda nu, runs: 0.1).nu == 20


@pytest.mark.parametrize(
    "candidates, score, message",
    [
        ([], lambda nu, runs: 0.0, "at least one candidate"),
        ([0, 10], lambda nu, runs: 0.0, "candidate window 0"),
        ([10], lambda nu, runs: float("nan"), "candidate 10 is nan"),
        ([10], lambda nu, runs: None, "candidate 10 is None"),
    ],
)
def test_choose_nu_refuses_bad_candidates_and_scores(candidates, score, message):
    with pytest.raises(EvaluationError, match=message):
        choose_nu(candidates, None, score)


def test_choose_takes_any_sortable_candidates_such_as_probabilities():
    choice = choose([0.1, 0.01, 0.001], "validation", lambda s, runs: abs(math.log10(s) + 2))
    assert choice.value == 0.01
    assert set(choice.scores) == {0.1, 0.01, 0.001}


# ------------------------------------------------------------- baselines


def test_baselines_score_the_trivial_answers_beside_the_methods():
    templates, signals = two_methods()
    table = evaluate(signals, templates, SKILLS, majority="corridor")
    majority, uniform = table.method("majority"), table.method("uniform")
    # By hand: always "corridor" is wrong by 1 in two columns where the
    # template is one-hot on another skill, right where it is on corridor.
    by_hand = np.mean([np.abs(np.eye(3)[[1] * len(t)] - t).mean() for t in templates])
    assert majority.mean_error == pytest.approx(by_hand)
    assert uniform.mean_error == pytest.approx(
        np.mean([np.abs(np.full(t.shape, 1 / 3) - t).mean() for t in templates])
    )
    # Every method is tested against the majority baseline, with scipy's numbers.
    from scipy import stats

    test = table.against_majority("pslh")
    expected = stats.ttest_rel(table.method("pslh").per_demonstration, majority.per_demonstration)
    assert test.p_value == pytest.approx(float(expected.pvalue))
    assert test.mean_difference < 0
    data = json.loads(json.dumps(table.to_dict(), allow_nan=False))
    assert data["methods"]["majority"]["mean_error"] == majority.mean_error
    assert data["methods"]["majority"]["skill"] == "corridor"
    assert data["methods"]["uniform"]["baseline"] is True
    assert data["methods"]["pslh"]["vs_majority"]["p_value"] == test.p_value
    text = table.to_text()
    assert "majority (corridor)" in text and "uniform" in text and "vs majority" in text
    assert BASELINE_DEFINITION in text


def test_majority_skill_is_the_one_with_most_training_stages_first_on_ties():
    assert majority_skill({"load": 10, "corridor": 50, "unload": 20}) == "corridor"
    assert majority_skill({"load": 30, "corridor": 30}) == "load"
    with pytest.raises(EvaluationError, match="stage count"):
        majority_skill({})


def test_a_method_cannot_take_a_baselines_name():
    templates, signals = two_methods()
    with pytest.raises(EvaluationError, match="names a baseline"):
        evaluate({"uniform": signals["pslh"]}, templates, SKILLS, majority="load")


def test_baseline_signals_are_one_hot_and_uniform_rows():
    template = np.full((4, 3), 1 / 3)
    signals = baseline_signals([template], SKILLS, "unload")
    np.testing.assert_array_equal(signals["majority"][0], np.tile([0, 0, 1.0], (4, 1)))
    np.testing.assert_allclose(signals["uniform"][0].sum(axis=1), 1.0)
    with pytest.raises(EvaluationError, match="not one of"):
        baseline_signals([template], SKILLS, "fly")


# ------------------------------------------------------------- compass search


@settings(max_examples=30)
@given(a=st.floats(-6, 6), b=st.floats(-6, 6))
def test_compass_search_finds_the_minimum_of_a_bowl_wherever_it_lies(a, b):
    # Unbounded coordinates: the minimum is found even far from the start,
    # where a fixed grid around the start would end at its edge.
    search = minimize_compass(
        lambda x: (x[0] - a) ** 2 + 3 * (x[1] - b) ** 2, (0.0, 0.0), (1.0, 1.0)
    )
    assert search.point == pytest.approx((a, b), abs=0.07)
    assert search.local_minimum
    assert search.score == min(search.evaluations.values())


def test_compass_search_is_deterministic_and_refuses_bad_scores():
    first = minimize_compass(lambda x: abs(x[0] - 0.3), (0.0,), (1.0,))
    second = minimize_compass(lambda x: abs(x[0] - 0.3), (0.0,), (1.0,))
    assert first == second
    with pytest.raises(EvaluationError, match="not a finite number"):
        minimize_compass(lambda x: float("nan"), (0.0,), (1.0,))
    with pytest.raises(EvaluationError, match="positive step"):
        minimize_compass(lambda x: 0.0, (0.0,), (0.0,))
