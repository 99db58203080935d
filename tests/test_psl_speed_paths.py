"""The speed-ups of issue 24 (item 5) in PSL's trackers and PSLH's window
copies give, bit for bit, what the code they replace gave: the whole-run
queries written out (:meth:`psl.tracker.Tracker.predictions`,
:meth:`~psl.tracker.Tracker.best_correct_ids`) against the general loop they
replace (``_follow`` with the one-event query), the walk's shortcut
(``psl.tracker._step``) against the walk (``psl.trie._reach``), and
:meth:`PSLHComparison.with_nu` against the constructor, on inputs drawn by
Hypothesis."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples

import psl
from psl.recognizers import PSLHComparison, RecognizerError
from psl.trie import _best_correct_at, _reach

#: Any worker may run any of these tests (tests/conftest.py).
SPREAD_OVER_WORKERS = True

_policies = st.sampled_from(psl.COUNTING_POLICIES)
_caps = st.sampled_from([None, 1, 2, 3, 6])
_sequences = st.lists(st.text(alphabet="ABCD", max_size=60), min_size=1, max_size=4)


def _path(node) -> list:
    """The keys from ``node`` up to the root: which context a node is."""
    keys = []
    while node is not None and node.depth:
        keys.append(node.key)
        node = node.parent
    return keys


def _memos(library) -> list:
    """Every node's two walk memos (as contexts): what a walk leaves behind."""
    out, todo = [], [library._root]
    while todo:
        node = todo.pop()
        out.append((tuple(_path(node)), tuple(_path(node.goto)), tuple(_path(node.goto2))))
        todo.extend(node[key] for key in sorted(node))
    return out


def _reference_follow(tracker, sequence, ask):
    """Tracker._follow as it was: ``ask(end, event)``, push, ``_reach``."""
    root = tracker._model._root
    history = tracker._history
    end = tracker._path_end()
    answers = []
    for event in sequence:
        answers.append(ask(end, event))
        history.append(event)
        end = _reach(root, end, history)
        if len(history) > tracker._trim_at:
            tracker._trim()
    tracker._end = end
    tracker._size = len(tracker._model._head)
    return answers


def _pair(seqs, counting, cap, loaded):
    """Two libraries with the same hypotheses and memos, and a tracker of each."""
    one = psl.PSL(counting=counting, max_length=cap).fit(seqs)
    two = psl.PSL(counting=counting, max_length=cap).fit(seqs)
    if loaded:  # a loaded library can have contexts with no hypothesis
        one, two = psl.PSL.from_dict(one.to_dict()), psl.PSL.from_dict(two.to_dict())
    return one, two


@settings(max_examples=examples(200), deadline=None)
@given(
    _sequences,
    st.text(alphabet="ABCD", max_size=10),
    st.text(alphabet="ABCDE", max_size=80),
    _policies,
    _caps,
    st.booleans(),
)
def test_whole_run_queries_answer_as_the_general_loop_and_leave_the_same_trie(
    seqs, before, probe, counting, cap, loaded
):
    for query, ask in (
        ("predictions", lambda tracker: tracker._prediction_at),
        ("best_correct_ids", lambda tracker: _best_correct_at),
    ):
        fast_library, slow_library = _pair(seqs, counting, cap, loaded)
        fast, slow = fast_library.tracker(), slow_library.tracker()
        for event in before:
            fast.push(event)
            slow.push(event)
        assert getattr(fast, query)(probe) == _reference_follow(slow, probe, ask(slow)), query
        assert _path(fast._end) == _path(slow._end)
        assert fast._history == slow._history
        assert _memos(fast_library) == _memos(slow_library)
        assert fast.predict() == slow.predict()


def test_whole_run_queries_over_a_trimmed_history_answer_as_the_general_loop():
    rng = np.random.default_rng(3)
    library = psl.PSL().fit(["".join(rng.choice(list("ABC"), 400))])
    probe = "".join(rng.choice(list("ABC"), 20_000))  # past the tracker's trim
    for query, ask in (("predictions", "_prediction_at"), ("best_correct_ids", None)):
        fast, slow = library.tracker(), library.tracker()
        answer = _best_correct_at if ask is None else getattr(slow, ask)
        assert getattr(fast, query)(probe) == _reference_follow(slow, probe, answer)
        assert len(fast._history) < len(probe)  # it trimmed
        assert fast._history == slow._history and _path(fast._end) == _path(slow._end)


@settings(max_examples=examples(100), deadline=None)
@given(_sequences, st.text(alphabet="ABCDE", max_size=60), _policies)
def test_push_walks_to_the_same_end_and_memos_as_the_walk(seqs, probe, counting):
    fast_library, slow_library = _pair(seqs, counting, None, False)
    fast, slow = fast_library.tracker(), slow_library.tracker()
    root = slow_library._root
    for event in probe:
        fast.push(event)
        slow._history.append(event)
        slow._end = _reach(root, slow._end, slow._history)
        assert _path(fast._end) == _path(slow._end)
    assert _memos(fast_library) == _memos(slow_library)


def _state(recognizer) -> dict:
    state = dict(vars(recognizer))
    state["_tracker"] = (state["_tracker"]._history, state["_tracker"]._end)
    state["_ring"] = state["_ring"].values()
    return state


@settings(max_examples=examples(100), deadline=None)
@given(
    st.lists(st.text(alphabet="ABC", min_size=1, max_size=30), min_size=1, max_size=3),
    st.lists(st.text(alphabet="ABC", min_size=1, max_size=30), min_size=1, max_size=3),
    st.integers(1, 40),
    st.integers(1, 40),
    st.text(alphabet="ABC", max_size=50),
)
def test_pslh_with_nu_is_the_recognizer_the_constructor_makes(first, second, nu, other, probe):
    trained = PSLHComparison.train({"x": first, "y": second}, nu=nu)
    made = PSLHComparison(trained.library, trained.activations, trained.positions, nu=other)
    copy = trained.with_nu(other)
    assert type(copy) is PSLHComparison
    assert _state(copy) == _state(made)
    np.testing.assert_array_equal(copy.trace(probe), made.trace(probe))
    evidence = made.evidence(probe)
    np.testing.assert_array_equal(copy.trace_evidence(evidence), made.trace_evidence(evidence))
    # The copy's counts are its own: the original's are not changed by it.
    assert trained.activations == made.activations and trained.nu == nu


@pytest.mark.parametrize("nu", [0, -1, 2.0, True, "3"])
def test_pslh_with_a_bad_nu_is_refused_as_the_constructor_refuses_it(nu):
    trained = PSLHComparison.train({"x": ["ABAB"], "y": ["BBA"]}, nu=3)
    with pytest.raises(RecognizerError) as constructor:
        PSLHComparison(trained.library, trained.activations, trained.positions, nu=nu)
    with pytest.raises(RecognizerError) as copy:
        trained.with_nu(nu)
    assert str(copy.value) == str(constructor.value)
