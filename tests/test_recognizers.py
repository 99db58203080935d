"""Recognizers against slow, literal implementations of the paper's formulas.

Each literal reference recomputes lambda from scratch at every position by
scanning the whole library (Algorithms 2 and 3 as printed) and the whole
window (eq. 2 and eq. 4), so it shares nothing with the incremental code but
the trained library.
"""

from __future__ import annotations

import itertools
import json
import math
import random
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psl.aann import AutoEncoder
from psl.recognizers import (
    AANNComparison,
    BayesFilterComparison,
    PSLHFilter,
    PSLEComparison,
    PSLHComparison,
    RecognizerError,
    from_dict,
    normalized,
    stage_vectors,
)

# ---------------------------------------------------------------- toy world
# Events alternate action, observation as on the robot, but are plain toy
# symbols: actions "a0".."a2", observations "o0".."o3".

ACTIONS = [f"a{i}" for i in range(3)]
OBSERVATIONS = [f"o{i}" for i in range(4)]


def is_action(event):
    return event.startswith("a")


def featurize(action, observation):
    """One-hot action and one-hot observation: a 7-vector."""
    vector = np.zeros(len(ACTIONS) + len(OBSERVATIONS))
    vector[ACTIONS.index(action)] = 1.0
    vector[len(ACTIONS) + OBSERVATIONS.index(observation)] = 1.0
    return vector


def markov_source(seed):
    """A random skill: a next-action table per observation, a next-observation
    table per action, each concentrated on one or two symbols."""
    rng = random.Random(seed)
    action_after = {o: rng.sample(ACTIONS, 2) for o in OBSERVATIONS + [None]}
    observation_after = {a: rng.sample(OBSERVATIONS, 2) for a in ACTIONS}
    return action_after, observation_after


def sample(source, stages, rng, purity=0.9):
    """``stages`` (action, observation) pairs from ``source``; with
    probability 1 - purity a uniformly random symbol instead."""
    action_after, observation_after = source
    events, observation = [], None
    for _ in range(stages):
        choices = action_after[observation]
        action = choices[0] if rng.random() < purity else rng.choice(ACTIONS)
        observation = (
            observation_after[action][0] if rng.random() < purity else rng.choice(OBSERVATIONS)
        )
        events += [action, observation]
    return events


def random_demos(seed, skills=3, demos_per_skill=2, stages=30):
    rng = random.Random(seed)
    sources = {f"s{k}": markov_source(seed * 10 + k) for k in range(skills)}
    demos = {
        skill: [sample(source, stages, rng, purity=0.8) for _ in range(demos_per_skill)]
        for skill, source in sources.items()
    }
    return sources, demos


# ------------------------------------------------------ literal references


def literal_matches(library, history):
    return [
        h
        for h in library
        if len(h.body) <= len(history)
        and tuple(history[len(history) - len(h.body) :]) == tuple(h.body)
    ]


def selection_key(h):
    return (len(h.body), h.confidence, h.updated)


def literal_predict(library, history):
    """Algorithm 2: the head of the longest, most confident, most recently
    updated hypothesis matching the history; None when none matches."""
    matches = literal_matches(library, history)
    return max(matches, key=selection_key).head if matches else None


def literal_best_correct(library, history, event):
    """b(i) of Algorithm 3, by scanning H."""
    correct = [h for h in literal_matches(library, history) if h.head == event]
    return max(correct, key=selection_key).id if correct else None


def literal_psle(libraries, sequence, nu):
    """Eq. 2-3 recomputed over the window at each position: raw lambda rows."""
    hypotheses = {skill: list(library) for skill, library in libraries.items()}
    right = {
        skill: [literal_predict(hyps, sequence[:i]) == sequence[i] for i in range(len(sequence))]
        for skill, hyps in hypotheses.items()
    }
    rows = []
    for t in range(len(sequence)):
        window = range(max(0, t - nu + 1), t + 1)
        rows.append(
            {
                skill: sum(1 - (0 if right[skill][i] else 1) for i in window) / nu
                for skill in libraries
            }
        )
    return rows


def literal_activation(hypotheses, sequence):
    return [
        literal_best_correct(hypotheses, sequence[:i], sequence[i]) for i in range(len(sequence))
    ]


def literal_pslh(library, demos, sequence, nu):
    """Eq. 4 with hAct (Algorithm 3) recomputed from scratch at each position,
    in exact fractions. Positions without b count in the denominators."""
    hypotheses = list(library)
    a_skill = {}
    for skill, sequences in demos.items():
        b = [x for s in sequences for x in literal_activation(hypotheses, s)]
        a_skill[skill] = {h.id: Fraction(b.count(h.id), len(b)) for h in hypotheses}
    b_test = literal_activation(hypotheses, sequence)
    rows = []
    for t in range(len(sequence)):
        window = b_test[max(0, t - nu + 1) : t + 1]
        a_t = {h.id: Fraction(window.count(h.id), nu) for h in hypotheses}
        total = sum(a_t.values())
        rows.append(
            {
                skill: (
                    sum(min(a_skill[skill][h], a_t[h]) for h in a_t) / total
                    if total
                    else Fraction(0)
                )
                for skill in demos
            }
        )
    return rows


def literal_normalize(row):
    total = sum(row.values())
    if total == 0:
        return {k: 1 / len(row) for k in row}
    return {k: v / total for k, v in row.items()}


def assert_rows_close(recognizer, sequence, rows, read=lambda r: r.raw_lambdas()):
    recognizer.reset()
    for t, event in enumerate(sequence):
        recognizer.update_one(event)
        got = read(recognizer)
        for skill, value in rows[t].items():
            assert got[skill] == pytest.approx(float(value), abs=1e-12), (t, skill)


# ------------------------------------------------------------------ PSLE


@settings(max_examples=15)
@given(seed=st.integers(0, 10_000), nu=st.integers(1, 12))
def test_psle_equals_equation_2_recomputed_over_the_window(seed, nu):
    sources, demos = random_demos(seed)
    recognizer = PSLEComparison.train(demos, nu=nu)
    test = sample(sources["s1"], 25, random.Random(seed + 1), purity=0.6)
    rows = literal_psle(recognizer.libraries, test, nu)
    assert_rows_close(recognizer, test, rows)
    assert_rows_close(
        recognizer, test, [literal_normalize(r) for r in rows], read=lambda r: r.lambdas()
    )


@settings(max_examples=15)
@given(
    seed=st.integers(0, 10_000),
    nus=st.lists(st.integers(1, 40), min_size=1, max_size=4),
    max_length=st.sampled_from([None, 1, 2]),
)
def test_psle_one_pass_of_predictions_gives_the_trace_of_every_window(seed, nus, max_length):
    # Choosing nu (and the libraries' cap) on validation runs scores every
    # window from one pass of Delta; it must be the trace the recognizer gives.
    sources, demos = random_demos(seed)
    recognizer = PSLEComparison.train(demos, nu=1, max_length=max_length)
    test = sample(sources["s1"], 30, random.Random(seed + 1), purity=0.6)
    right = recognizer.right_predictions(test)
    read = np.array([i % 2 == 1 for i in range(len(test))])
    for nu in nus:
        expected = recognizer.with_nu(nu).trace(test)
        assert np.allclose(PSLEComparison.windowed_trace(right, nu), expected, atol=1e-12)
        assert np.allclose(
            PSLEComparison.windowed_trace(right, nu, read), expected[read], atol=1e-12
        )


def test_psle_counts_no_prediction_as_wrong():
    # Library of "ab" knows nothing about "x": no hypothesis matches after x.
    recognizer = PSLEComparison.train({"ab": ["abab"], "xy": ["xyxy"]}, nu=3)
    for event in "xx":
        recognizer.update_one(event)
    # After "x", ab's library has no prediction; xy's predicts y (wrong): both 0.
    assert recognizer.raw_lambdas() == {"ab": 0.0, "xy": 0.0}
    assert recognizer.lambdas() == {"ab": 0.5, "xy": 0.5}


def test_psle_window_forgets_what_left_it():
    recognizer = PSLEComparison.train({"ab": ["ababab"], "cd": ["cdcdcd"]}, nu=4)
    for event in "ababab":
        recognizer.update_one(event)
    assert recognizer.lambdas()["ab"] == 1.0
    for event in "cdcdcd":
        recognizer.update_one(event)
    # The window now holds only c/d events, all but the first c predicted by cd.
    assert recognizer.lambdas() == {"ab": 0.0, "cd": 1.0}
    recognizer.reset()
    assert recognizer.lambdas() == {"ab": 0.5, "cd": 0.5}


# ------------------------------------------------------------------ PSLH


@settings(max_examples=15)
@given(seed=st.integers(0, 10_000), nu=st.integers(1, 12))
def test_pslh_equals_equation_4_recomputed_over_the_window(seed, nu):
    sources, demos = random_demos(seed, stages=20)
    recognizer = PSLHComparison.train(demos, nu=nu)
    test = sample(sources["s0"], 20, random.Random(seed + 2), purity=0.6)
    rows = literal_pslh(recognizer.library, demos, test, nu)
    assert_rows_close(recognizer, test, rows)


def test_pslh_activations_are_algorithm_3_over_each_skills_demonstrations():
    _, demos = random_demos(7, stages=20)
    recognizer = PSLHComparison.train(demos, nu=5)
    hypotheses = list(recognizer.library)
    for skill, sequences in demos.items():
        b = [x for s in sequences for x in literal_activation(hypotheses, s)]
        expected = {h: b.count(h) for h in set(b) if h is not None}
        assert recognizer.activations[skill] == expected
        assert recognizer.positions[skill] == len(b)


def test_pslh_paper_example_library_recognizes_its_own_sequence():
    # H from ABCCABCC is the paper's five hypotheses; ABCC... activates only
    # hypotheses the training sequence activated, so lambda is high for it
    # and zero for a skill whose demonstrations never activate them.
    recognizer = PSLHComparison.train({"abcc": ["ABCCABCC"], "de": ["DEDEDE"]}, nu=6)
    for event in "ABCCABCC":
        recognizer.update_one(event)
    assert recognizer.lambdas() == {"abcc": 1.0, "de": 0.0}


def test_pslh_window_without_any_best_correct_hypothesis_is_uniform():
    recognizer = PSLHComparison.train({"ab": ["abab"], "cd": ["cdcd"]}, nu=2)
    for event in "zzz":
        recognizer.update_one(event)
    assert recognizer.raw_lambdas() == {"ab": 0.0, "cd": 0.0}
    assert recognizer.lambdas() == {"ab": 0.5, "cd": 0.5}


# ------------------------------------------------------------------ AANN


def literal_aann(recognizer, sequence):
    """Raw AANN lambda recomputed over the window at each position: the mean
    similarity of the stages whose observation is among the last nu events."""
    sims = []
    last_action = None
    for event in sequence:
        if is_action(event):
            last_action = event
            sims.append(None)
        elif last_action is None:
            sims.append(None)
        else:
            z = (featurize(last_action, event) - recognizer._mean) / recognizer._std
            sims.append(
                {
                    skill: math.exp(
                        -float(recognizer._networks[skill].reconstruction_error(z))
                        / recognizer._scales[skill]
                    )
                    for skill in recognizer.skills
                }
            )
    rows = []
    for t in range(len(sequence)):
        window = [s for s in sims[max(0, t - recognizer.nu + 1) : t + 1] if s is not None]
        rows.append(
            {
                skill: (sum(s[skill] for s in window) / len(window) if window else 0.0)
                for skill in recognizer.skills
            }
        )
    return rows


@settings(max_examples=8)
@given(seed=st.integers(0, 10_000), nu=st.integers(1, 9))
def test_aann_equals_mean_similarity_over_the_window(seed, nu):
    sources, demos = random_demos(seed, stages=15)
    recognizer = AANNComparison.train(
        demos, nu=nu, featurize=featurize, is_action=is_action, hidden=3, epochs=40
    )
    test = sample(sources["s2"], 40, random.Random(seed + 3), purity=0.5)
    assert_rows_close(recognizer, test, literal_aann(recognizer, test))


def test_aann_alternation_pairs_like_an_explicit_action_test():
    sources, demos = random_demos(3, stages=15)
    explicit = AANNComparison.train(
        demos, nu=6, featurize=featurize, is_action=is_action, hidden=3, epochs=30
    )
    by_parity = AANNComparison.train(demos, nu=6, featurize=featurize, hidden=3, epochs=30)
    test = sample(sources["s0"], 20, random.Random(5))
    np.testing.assert_allclose(explicit.trace(test), by_parity.trace(test))


def test_stage_vectors_pair_each_observation_with_the_action_before_it():
    x = stage_vectors([["a1", "o2", "o3", "a0", "o0"], ["o1", "a2"]], featurize, is_action)
    # o2 and o3 both follow a1; o1 opens a sequence with no action: no stage.
    expected = [featurize("a1", "o2"), featurize("a1", "o3"), featurize("a0", "o0")]
    np.testing.assert_array_equal(x, np.stack(expected))


# ------------------------------------------------------------- Bayes filter


def literal_bayes(recognizer, sequence):
    """The filter by brute force: P(z_t | e_1..t) summed over every path of
    skills z_1..z_t, with the transition matrix written out."""
    skills = recognizer.skills
    k = len(skills)
    s = recognizer.switch_probability
    transition = np.full((k, k), s / (k - 1) if k > 1 else 0.0)
    np.fill_diagonal(transition, 1 - s if k > 1 else 1.0)

    def emission(skill, i):
        proba = literal_proba(recognizer.libraries[skill], sequence[:i])
        return max(proba.get(sequence[i], 0.0), recognizer.epsilon) ** recognizer.tempering

    e = np.array([[emission(skill, i) for skill in skills] for i in range(len(sequence))])
    rows = []
    for t in range(len(sequence)):
        joint = np.zeros(k)
        for path in itertools.product(range(k), repeat=t + 1):
            # z_0 is drawn from the uniform prior, then moves once before e_1.
            p = sum((1 / k) * transition[z0, path[0]] for z0 in range(k))
            p *= e[0, path[0]]
            for i in range(1, t + 1):
                p *= transition[path[i - 1], path[i]] * e[i, path[i]]
            joint[path[t]] += p
        rows.append(dict(zip(skills, joint / joint.sum())))
    return rows


def literal_proba(library, history):
    """p_beta(next event | history) as the literal oracle computes it: M by
    scanning every hypothesis, the back-off in exact fractions from its
    definition (psl/oracle.py), nothing shared with the tracker the filter uses."""
    from psl import oracle

    return oracle.predict_proba(list(library), list(history))


@settings(max_examples=10)
@given(
    seed=st.integers(0, 10_000),
    switch=st.sampled_from([0.0, 0.05, 0.3]),
    tempering=st.sampled_from([1.0, 0.5]),
)
def test_bayes_filter_equals_the_sum_over_all_skill_paths(seed, switch, tempering):
    sources, demos = random_demos(seed, skills=2, stages=15)
    recognizer = BayesFilterComparison.train(
        demos, switch_probability=switch, epsilon=0.01, tempering=tempering
    )
    test = sample(sources["s0"], 4, random.Random(seed + 4), purity=0.6)
    assert_rows_close(recognizer, test, literal_bayes(recognizer, test), read=lambda r: r.lambdas())


def test_bayes_filter_follows_a_switch_within_a_few_events():
    demos = {"ab": ["ababababab"], "cd": ["cdcdcdcdcd"]}
    recognizer = BayesFilterComparison.train(demos, switch_probability=0.05, epsilon=0.01)
    recognizer.trace("abababab")
    assert recognizer.lambdas()["ab"] > 0.99
    for n, event in enumerate("cdcdcd", start=1):
        recognizer.update_one(event)
        if recognizer.lambdas()["cd"] > 0.9:
            break
    # A window of nu events would need about nu / 2 events to cross over.
    assert n <= 3


# ------------------------------------------------ properties of every kind


def train_all(demos, nu):
    return [
        PSLEComparison.train(demos, nu=nu),
        PSLHComparison.train(demos, nu=nu),
        AANNComparison.train(
            demos, nu=nu, featurize=featurize, is_action=is_action, hidden=3, epochs=20
        ),
        BayesFilterComparison.train(demos, switch_probability=0.02),
        PSLHFilter.train(demos, switch_probability=0.02, tempering=0.7),
    ]


toy_events = st.lists(st.sampled_from(ACTIONS + OBSERVATIONS), min_size=1, max_size=40)


@settings(max_examples=25)
@given(
    demos=st.dictionaries(
        st.sampled_from(["load", "corridor", "unload", "x"]),
        st.lists(toy_events, min_size=1, max_size=3),
        min_size=1,
        max_size=3,
    ),
    test=st.lists(st.sampled_from(ACTIONS + OBSERVATIONS + ["a9", "o9"]), max_size=60),
    nu=st.integers(1, 20),
)
def test_every_lambda_lies_in_0_1_and_sums_to_1_at_every_event(demos, test, nu):
    def toy_featurize(action, observation):
        # Unknown symbols (a9, o9) map to zeros: a featurizer decides that.
        vector = np.zeros(7)
        if action in ACTIONS:
            vector[ACTIONS.index(action)] = 1
        if observation in OBSERVATIONS:
            vector[3 + OBSERVATIONS.index(observation)] = 1
        return vector

    try:
        recognizers = [
            PSLEComparison.train(demos, nu=nu),
            PSLHComparison.train(demos, nu=nu),
            BayesFilterComparison.train(demos),
        ]
        recognizers.append(
            AANNComparison.train(demos, nu=nu, featurize=toy_featurize, hidden=2, epochs=10)
        )
    except RecognizerError as error:
        # Random demonstrations may hold no (action, observation) stage.
        assert "no stage" in str(error)
    for recognizer in recognizers:
        recognizer.reset()
        values = recognizer.lambdas()
        assert math.fsum(values.values()) == pytest.approx(1.0)
        for event in test:
            recognizer.update_one(event)
            values = recognizer.lambdas()
            assert set(values) == set(demos)
            assert all(0.0 <= v <= 1.0 for v in values.values()), values
            assert math.fsum(values.values()) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind", ["psle", "pslh", "aann", "bayes", "pslh-filter"])
def test_each_recognizer_ranks_the_true_skill_first_on_held_out_sequences(kind):
    rng = random.Random(11)
    sources = {f"s{k}": markov_source(100 + k) for k in range(3)}
    demos = {
        skill: [sample(source, 150, rng) for _ in range(3)] for skill, source in sources.items()
    }
    recognizer = {
        "psle": lambda: PSLEComparison.train(demos, nu=20),
        "pslh": lambda: PSLHComparison.train(demos, nu=20),
        "aann": lambda: AANNComparison.train(
            demos, nu=20, featurize=featurize, is_action=is_action, hidden=4, epochs=200
        ),
        "bayes": lambda: BayesFilterComparison.train(demos, switch_probability=0.01),
        "pslh-filter": lambda: PSLHFilter.train(demos, switch_probability=0.01),
    }[kind]()
    for skill, source in sources.items():
        for _ in range(2):
            held_out = sample(source, 60, rng)
            trace = recognizer.trace(held_out, read_after=lambda e: not is_action(e))
            mean = trace[10:].mean(axis=0)  # after the window has filled
            assert recognizer.skills[int(np.argmax(mean))] == skill, (skill, mean)


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    stages=st.integers(0, 40),
    nus=st.lists(st.integers(1, 50), min_size=1, max_size=3),
    every_event=st.booleans(),
    noise=st.sampled_from([0.6, 1.0]),
)
def test_trace_from_evidence_is_the_trace_bit_for_bit(seed, stages, nus, every_event, noise):
    # Choosing nu and the filters' parameters on validation runs draws each
    # run's evidence once and traces every candidate from it: the lambdas
    # must be exactly the ones the recognizer gives online, not close to them.
    sources, demos = random_demos(seed)
    test = sample(sources["s2"], stages, random.Random(seed + 3), purity=noise)
    # Symbols no demonstration holds: no prediction, no hypothesis, no stage vector.
    if stages:
        test[len(test) // 2] = "a9"
    read = None if every_event else [not is_action(e) for e in test]

    def toy_featurize(action, observation):
        return featurize(action if action in ACTIONS else ACTIONS[0], observation)

    trained = train_all(demos, nu=1)
    trained[2] = AANNComparison.train(
        demos, nu=1, featurize=toy_featurize, is_action=is_action, hidden=3, epochs=20
    )
    copies = (
        [r.with_nu(nu) for r in trained[:3] for nu in nus]
        + [
            trained[3].with_parameters(switch_probability=s, tempering=t)
            for s, t in [(0.001, 0.25), (0.03, 1.0)]
        ]
        + [trained[4].with_parameters(tempering=t) for t in (0.3, 1.0, 4.0)]
    )
    evidence = {id(r): r.evidence(test) for r in trained}
    for recognizer in copies:
        source = next(r for r in trained if type(r) is type(recognizer))
        expected = recognizer.trace(
            test, read_after=None if read is None else (lambda e: not is_action(e))
        )
        got = recognizer.trace_evidence(evidence[id(source)], read)
        assert got.shape == expected.shape
        assert np.array_equal(got, expected), recognizer.kind


@pytest.mark.parametrize("kind", ["psle", "pslh", "aann", "bayes", "pslh-filter"])
def test_reads_that_do_not_match_the_evidence_are_refused(kind):
    sources, demos = random_demos(5)
    recognizer = dict(
        zip(["psle", "pslh", "aann", "bayes", "pslh-filter"], train_all(demos, nu=4))
    )[kind]
    test = sample(sources["s0"], 5, random.Random(5))
    with pytest.raises(RecognizerError, match="each of the 10 events"):
        recognizer.trace_evidence(recognizer.evidence(test), [True] * 9)


# ------------------------------------------------------- saving and loading


@pytest.mark.parametrize("kind", ["psle", "pslh", "aann", "bayes", "pslh-filter"])
def test_saved_recognizer_reloads_through_json_and_gives_the_same_lambdas(kind):
    sources, demos = random_demos(21, stages=25)
    recognizer = dict(
        zip(["psle", "pslh", "aann", "bayes", "pslh-filter"], train_all(demos, nu=8))
    )[kind]
    text = json.dumps(recognizer.to_dict())
    extra = {"featurize": featurize, "is_action": is_action} if kind == "aann" else {}
    loaded = from_dict(json.loads(text), **extra)
    assert type(loaded) is type(recognizer)
    assert loaded.skills == recognizer.skills
    test = sample(sources["s0"], 30, random.Random(1), purity=0.7)
    np.testing.assert_array_equal(loaded.trace(test), recognizer.trace(test))


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda d: d.update(version=99), "version 99"),
        (lambda d: d.update(kind="magic"), "unknown recognizer kind 'magic'"),
        (lambda d: d.pop("nu"), "lacks the field 'nu'"),
        (lambda d: d.update(nu="8"), "field 'nu' is a string, expected an integer"),
        (lambda d: d.update(nu=0), "positive whole number"),
        (lambda d: d.update(positions=[1, 2]), "positions and activations for every skill"),
        (lambda d: d["activations"][0].append([10**9, 1]), "not in the library"),
        (lambda d: d["activations"][0].append(["x", 1]), "pairs of integers"),
        (lambda d: d.update(library="garbage"), "not a valid PSL library"),
    ],
)
def test_a_corrupt_pslh_state_says_what_is_wrong(corrupt, message):
    _, demos = random_demos(2, stages=15)
    state = json.loads(json.dumps(PSLHComparison.train(demos, nu=4).to_dict()))
    corrupt(state)
    with pytest.raises(RecognizerError, match=message):
        from_dict(state)


def test_a_corrupt_aann_state_says_what_is_wrong():
    _, demos = random_demos(2, stages=15)
    recognizer = AANNComparison.train(
        demos, nu=4, featurize=featurize, is_action=is_action, hidden=2, epochs=5
    )
    state = recognizer.to_dict()
    state["networks"][1]["w1"] = [[1.0, 2.0]]
    with pytest.raises(RecognizerError, match="skill 's1'.*inconsistent shapes"):
        from_dict(state, featurize=featurize)


def test_loading_aann_without_its_featurizer_is_refused():
    _, demos = random_demos(2, stages=15)
    state = AANNComparison.train(
        demos, nu=4, featurize=featurize, is_action=is_action, hidden=2, epochs=5
    ).to_dict()
    with pytest.raises(TypeError, match="featurize"):
        from_dict(state)


# ------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "demos, message",
    [
        ({}, "non-empty mapping"),
        ({"a": "abab"}, "list of sequences"),
        ({"a": [[]]}, "no demonstration events"),
        ({("a", 1): ["ab"]}, "strings or integers"),
    ],
)
def test_bad_demonstrations_are_refused_with_a_reason(demos, message):
    with pytest.raises(RecognizerError, match=message):
        PSLEComparison.train(demos, nu=3)


@pytest.mark.parametrize("nu", [0, -1, 2.5, True])
def test_a_window_that_is_not_a_positive_count_is_refused(nu):
    with pytest.raises(RecognizerError, match="nu"):
        PSLHComparison.train({"a": ["ab"]}, nu=nu)


@pytest.mark.parametrize(
    "train", [PSLEComparison.train, PSLHComparison.train, BayesFilterComparison.train]
)
def test_bad_psl_parameters_are_refused_as_recognizer_errors(train):
    kwargs = {} if train == BayesFilterComparison.train else {"nu": 3}
    with pytest.raises(RecognizerError, match="counting must be one of"):
        train({"a": ["ab"]}, counting="sometimes", **kwargs)


def test_bayes_parameters_outside_their_range_are_refused():
    with pytest.raises(RecognizerError, match="switch_probability"):
        BayesFilterComparison.train({"a": ["ab"]}, switch_probability=1.5)
    with pytest.raises(RecognizerError, match="epsilon"):
        BayesFilterComparison.train({"a": ["ab"]}, epsilon=0.0)


def test_a_featurizer_that_changes_its_length_is_refused():
    def ragged(action, observation):
        return np.zeros(3 if action == "a0" else 4)

    with pytest.raises(RecognizerError, match="one length"):
        AANNComparison.train({"a": [["a0", "o0", "a1", "o1"]]}, nu=2, featurize=ragged)


def test_normalized_refuses_a_negative_or_nan_lambda():
    with pytest.raises(RecognizerError, match="finite number >= 0"):
        normalized({"a": -0.1, "b": 1.0})
    with pytest.raises(RecognizerError, match="finite number >= 0"):
        normalized({"a": float("nan")})
    assert normalized({"a": 0.0, "b": 0.0, "c": 0.0}) == {"a": 1 / 3, "b": 1 / 3, "c": 1 / 3}


def test_update_stage_is_the_action_then_the_observation():
    _, demos = random_demos(4, stages=20)
    by_event, by_stage = PSLHComparison.train(demos, nu=6), PSLHComparison.train(demos, nu=6)
    test = sample(markov_source(40), 10, random.Random(2))
    for action, observation in zip(test[::2], test[1::2]):
        by_event.update_one(action)
        by_event.update_one(observation)
        by_stage.update_stage(action, observation)
        assert by_stage.lambdas() == by_event.lambdas()


def test_aann_with_networks_of_different_widths_matches_the_window_mean():
    sources, demos = random_demos(9, stages=15)
    trained = AANNComparison.train(
        demos, nu=5, featurize=featurize, is_action=is_action, hidden=3, epochs=20
    )
    x = stage_vectors(demos["s0"], featurize, is_action)
    networks = trained._networks | {
        "s0": AutoEncoder.fit((x - trained._mean) / trained._std, hidden=5, epochs=20)
    }
    mixed = AANNComparison(
        networks,
        trained._scales,
        trained._mean,
        trained._std,
        nu=5,
        featurize=featurize,
        is_action=is_action,
    )
    test = sample(sources["s1"], 20, random.Random(8))
    assert_rows_close(mixed, test, literal_aann(mixed, test))


@pytest.mark.parametrize("kind", ["psle", "pslh", "aann"])
def test_with_nu_equals_training_with_that_window(kind):
    sources, demos = random_demos(13, stages=20)
    train = {
        "psle": PSLEComparison.train,
        "pslh": PSLHComparison.train,
        "aann": lambda demos, nu: AANNComparison.train(
            demos, nu=nu, featurize=featurize, is_action=is_action, hidden=3, epochs=20
        ),
    }[kind]
    test = sample(sources["s2"], 30, random.Random(3), purity=0.6)
    original = train(demos, nu=4)
    before = original.trace(test)
    np.testing.assert_array_equal(original.with_nu(11).trace(test), train(demos, nu=11).trace(test))
    # The original keeps its own window and state.
    np.testing.assert_array_equal(original.trace(test), before)
    assert original.nu == 4


def test_bayes_with_parameters_equals_training_with_them():
    sources, demos = random_demos(14, stages=20)
    test = sample(sources["s0"], 30, random.Random(3), purity=0.6)
    base = BayesFilterComparison.train(demos)
    changed = base.with_parameters(switch_probability=0.2, tempering=0.5)
    direct = BayesFilterComparison.train(demos, switch_probability=0.2, tempering=0.5)
    np.testing.assert_array_equal(changed.trace(test), direct.trace(test))
    with pytest.raises(RecognizerError, match="no parameter 'nu'"):
        base.with_parameters(nu=3)


# ------------------------------------------------------------- PSLH filter


def literal_pslh_filter(recognizer, demos, sequence):
    """The PSLH filter by brute force: b(i) by scanning H (Algorithm 3),
    emissions from the counts over each skill's demonstrations, and the
    posterior summed over every path of skills."""
    hypotheses = list(recognizer.library)
    skills = recognizer.skills
    k = len(skills)
    s, tau, alpha = recognizer.switch_probability, recognizer.tempering, recognizer.pseudo_count
    symbols = len(hypotheses) + 1
    counts = {}
    for skill in skills:
        b = [x for seq in demos[skill] for x in literal_activation(hypotheses, seq)]
        counts[skill] = (b, len(b))
    b_test = literal_activation(hypotheses, sequence)
    e = np.array(
        [
            [
                ((counts[skill][0].count(h) + alpha) / (counts[skill][1] + alpha * symbols)) ** tau
                for skill in skills
            ]
            for h in b_test
        ]
    )
    transition = np.full((k, k), s / (k - 1) if k > 1 else 0.0)
    np.fill_diagonal(transition, 1 - s if k > 1 else 1.0)
    rows = []
    for t in range(len(sequence)):
        joint = np.zeros(k)
        for path in itertools.product(range(k), repeat=t + 1):
            p = sum((1 / k) * transition[z0, path[0]] for z0 in range(k)) * e[0, path[0]]
            for i in range(1, t + 1):
                p *= transition[path[i - 1], path[i]] * e[i, path[i]]
            joint[path[t]] += p
        rows.append(dict(zip(skills, joint / joint.sum())))
    return rows


@settings(max_examples=10)
@given(
    seed=st.integers(0, 10_000),
    switch=st.sampled_from([0.01, 0.3]),
    tempering=st.sampled_from([1.0, 0.4, 2.0]),
    alpha=st.sampled_from([1.0, 0.25]),
)
def test_pslh_filter_equals_the_sum_over_all_skill_paths(seed, switch, tempering, alpha):
    sources, demos = random_demos(seed, skills=2, stages=15)
    recognizer = PSLHFilter.train(
        demos, switch_probability=switch, tempering=tempering, pseudo_count=alpha
    )
    test = sample(sources["s1"], 4, random.Random(seed + 4), purity=0.6)
    assert_rows_close(
        recognizer, test, literal_pslh_filter(recognizer, demos, test), read=lambda r: r.lambdas()
    )


def test_pslh_filter_shares_pslh_counts_and_follows_a_switch_within_a_few_events():
    demos = {"ab": ["ababababab"], "cd": ["cdcdcdcdcd"]}
    pslh = PSLHComparison.train(demos, nu=4)
    recognizer = PSLHFilter.from_pslh(pslh, switch_probability=0.05, tempering=1.0)
    assert recognizer.library is pslh.library
    recognizer.trace("abababab")
    assert recognizer.lambdas()["ab"] > 0.9
    for n, event in enumerate("cdcdcd", start=1):
        recognizer.update_one(event)
        if recognizer.lambdas()["cd"] > 0.9:
            break
    assert n <= 4


@settings(max_examples=20)
@given(
    seed=st.integers(0, 10_000),
    switch=st.sampled_from([1e-4, 0.01, 0.2]),
    tempering=st.sampled_from([0.3, 1.0, 3.0]),
)
def test_pslh_filter_posterior_never_falls_below_its_bound(seed, switch, tempering):
    # The robustness argument of docs/recognition.md: after the transition
    # every skill has prior >= s / (K - 1), and one position's evidence
    # ratio is at most R = ((N_max + alpha (|H| + 1)) / alpha) ** tau, so the
    # posterior of every skill stays >= (s / (K - 1)) / R after any
    # sequence, however adversarial.
    sources, demos = random_demos(seed, skills=3, stages=20)
    recognizer = PSLHFilter.train(demos, switch_probability=switch, tempering=tempering)
    n_max = max(len(seq) for seqs in demos.values() for seq in [sum(map(list, seqs), [])])
    ratio = ((n_max + (len(recognizer.library) + 1)) / 1.0) ** tempering
    bound = switch / 2 / ratio
    rng = random.Random(seed)
    hostile = sample(sources["s0"], 40, rng, purity=1.0)  # all of one skill
    trace = recognizer.trace(hostile)
    assert trace.min() >= bound * (1 - 1e-9)


@pytest.mark.parametrize(
    "parameters, message",
    [
        ({"switch_probability": 0.0}, "in \\(0, 1\\)"),
        ({"switch_probability": 1.0}, "in \\(0, 1\\)"),
        ({"tempering": 0.0}, "tempering must be a finite number > 0"),
        ({"tempering": float("inf")}, "tempering must be a finite number > 0"),
        ({"pseudo_count": -1.0}, "pseudo_count must be a finite number > 0"),
    ],
)
def test_pslh_filter_parameters_outside_their_range_are_refused(parameters, message):
    demos = {"ab": ["abab"], "cd": ["cdcd"]}
    with pytest.raises(RecognizerError, match=message):
        PSLHFilter.train(demos, **parameters)
    with pytest.raises(RecognizerError, match="no parameter 'nu'"):
        PSLHFilter.train(demos).with_parameters(nu=3)


def test_pslh_filter_with_parameters_equals_training_with_them():
    sources, demos = random_demos(5)
    base = PSLHFilter.train(demos)
    changed = base.with_parameters(switch_probability=0.2, tempering=1.5)
    test = sample(sources["s2"], 30, random.Random(3))
    np.testing.assert_array_equal(
        changed.trace(test),
        PSLHFilter.train(demos, switch_probability=0.2, tempering=1.5).trace(test),
    )
