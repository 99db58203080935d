"""The design note's worked facts about PSL, and the learner's public API."""

from __future__ import annotations

import pytest

import psl


def library(model) -> dict:
    """``{"BC=>C": (hits, misses)}`` for one-character events."""
    return {f"{''.join(h.body)}=>{h.head}": (h.hits, h.misses) for h in model}


def test_abccabcc_under_paper_gives_the_papers_library():
    model = psl.PSL().fit(["ABCCABCC"])
    assert library(model) == {
        "A=>B": (2, 0),
        "B=>C": (2, 0),
        "C=>C": (2, 1),
        "C=>A": (1, 1),
        "BC=>C": (1, 0),
    }


def test_abccabcc_creates_hypotheses_in_the_papers_order():
    model = psl.PSL().fit(["ABCCABCC"])
    assert [(h.id, h.body, h.head) for h in model] == [
        (0, ("A",), "B"),
        (1, ("B",), "C"),
        (2, ("C",), "C"),
        (3, ("C",), "A"),
        (4, ("B", "C"), "C"),
    ]


def test_stamps_within_a_step_count_h_max_then_create_then_count_h_c():
    # t=7 of ABCCABCC: C=>A (h_max) missed at 8, BC=>C created at 9, C=>C hit at 10.
    model = psl.PSL().fit(["ABCCABCC"])
    stamps = {f"{''.join(h.body)}=>{h.head}": h.updated for h in model}
    assert stamps == {"A=>B": 6, "B=>C": 7, "C=>A": 8, "BC=>C": 9, "C=>C": 10}
    assert model.clock == 10


def test_three_periods_under_reference_give_the_same_five_hypotheses():
    model = psl.PSL(counting="reference").fit(["ABCCABCCABCC"])
    assert set(library(model)) == {"A=>B", "B=>C", "C=>C", "C=>A", "BC=>C"}


def test_three_periods_under_paper_add_cc_to_a():
    model = psl.PSL().fit(["ABCCABCCABCC"])
    assert set(library(model)) == {"A=>B", "B=>C", "C=>C", "C=>A", "BC=>C", "CC=>A"}


def test_retraining_on_a_perfectly_predicted_sequence_adds_nothing():
    model = psl.PSL().fit(["ABCCABCCABCC"])
    tracker = model.tracker()
    predictions = []
    for event in "ABCCABCC":
        predictions.append(tracker.predict())
        tracker.push(event)
    assert predictions[1:] == list("BCCABCC")  # perfect after the first event
    before = [(h.body, h.head) for h in model]
    model.fit(["ABCCABCC"])
    assert [(h.body, h.head) for h in model] == before


def test_support_counts_every_matching_hypothesis():
    model = psl.PSL(counting="support").fit(["ABCCABCC"])
    counts = library(model)
    # At t=7 both C=>C and C=>A match: C=>C is hit, C=>A missed; BC=>C is new.
    assert counts["C=>C"] == (2, 1)
    assert counts["C=>A"] == (1, 1)
    assert counts["BC=>C"] == (1, 0)


def test_max_length_stops_longer_hypotheses():
    model = psl.PSL(max_length=1).fit(["ABCCABCCABCC"])
    assert set(library(model)) == {"A=>B", "B=>C", "C=>C", "C=>A"}
    assert model.counts_by_length() == {1: 4}


def test_counts_by_length():
    model = psl.PSL().fit(["ABCCABCCABCC"])
    assert model.counts_by_length() == {1: 4, 2: 2}


def test_a_short_history_cannot_hold_a_longer_body():
    # Third sequence: h_max A=>B misses, h_c is A=>C, but a body of two
    # events does not fit a one-event history: nothing is created; h_c is hit.
    model = psl.PSL().fit(["AC", "AB", "AC"])
    assert library(model) == {"A=>C": (2, 1), "A=>B": (1, 1)}


def test_reset_starts_a_new_sequence_but_keeps_the_library():
    model = psl.PSL()
    for event in "ABAB":
        model.learn_one(event)
    assert model.predict_one() == "A"
    model.reset()
    assert model.predict_one() is None
    assert len(model) == 2


def test_predict_one_is_none_before_anything_matches():
    model = psl.PSL()
    assert model.predict_one() is None
    assert model.predict_proba_one() == {}
    model.learn_one("A")
    assert model.predict_one() is None
    assert model.best_match() is None


def test_selection_prefers_longer_then_more_confident_then_newer():
    model = psl.PSL().fit(["ABCCABCCABCC"])
    for event in "ABCC":
        model.learn_one(event)
    # Both C=>C and C=>A match at length 1, but CC=>A is longer.
    assert model.best_match().body == ("C", "C")
    assert model.predict_one() == "A"


def test_predict_proba_backs_off_to_shorter_contexts():
    model = psl.PSL().fit(["ABCCABCC"])
    tracker = model.tracker()
    for event in "ABC":
        tracker.push(event)
    # BC=>C (confidence 1) claims all the mass.
    assert tracker.predict_proba() == {"C": 1.0}
    tracker.reset()
    tracker.push("C")
    # C=>C at 2/3 and C=>A at 1/2 share the length-1 level.
    proba = tracker.predict_proba()
    assert proba == pytest.approx({"C": (2 / 3) / (2 / 3 + 1 / 2), "A": (1 / 2) / (2 / 3 + 1 / 2)})


def test_predict_proba_gives_a_doubtful_context_s_leftover_to_shorter_ones():
    # Hand-built: XY=>A at 1/4 over Y=>B at 1: A keeps 1/4, B gets the rest.
    model = psl.PSL.from_dict(
        {
            "format": "psl-library",
            "version": 1,
            "counting": "paper",
            "max_length": None,
            "clock": 2,
            "fields": ["id", "body", "head", "hits", "misses", "updated"],
            "hypotheses": [[0, ["Y"], "B", 1, 0, 1], [1, ["X", "Y"], "A", 1, 3, 2]],
        }
    )
    tracker = model.tracker()
    tracker.push("X")
    tracker.push("Y")
    assert tracker.predict() == "A"
    assert tracker.predict_proba() == pytest.approx({"A": 0.25, "B": 0.75})


def test_hypothesis_lookup_by_id():
    model = psl.PSL().fit(["ABCCABCC"])
    assert model.hypothesis(4).body == ("B", "C")
    assert model.hypothesis(4).length == 2
    assert model.hypothesis(2).confidence == pytest.approx(2 / 3)
    with pytest.raises(KeyError, match="no hypothesis with id 5"):
        model.hypothesis(5)


def test_tracker_does_not_learn():
    model = psl.PSL().fit(["ABCCABCC"])
    before = [(h.id, h.hits, h.misses, h.updated) for h in model]
    tracker = model.tracker()
    for event in "CABXYZABCCA":
        tracker.best_correct(event)
        tracker.predict()
        tracker.predict_proba()
        tracker.push(event)
    assert [(h.id, h.hits, h.misses, h.updated) for h in model] == before


def test_tracker_best_correct_is_the_longest_with_that_head():
    model = psl.PSL().fit(["ABCCABCC"])
    tracker = model.tracker()
    tracker.push("B")
    tracker.push("C")
    assert tracker.best_correct("C").body == ("B", "C")
    assert tracker.best_correct("A").body == ("C",)
    assert tracker.best_correct("B") is None


def test_bad_parameters_are_refused_with_a_clear_sentence():
    with pytest.raises(ValueError, match="counting must be one of"):
        psl.PSL(counting="greedy")
    with pytest.raises(ValueError, match="max_length must be None or an integer >= 1"):
        psl.PSL(max_length=0)
    with pytest.raises(TypeError, match="wrap it in a list"):
        psl.PSL().fit("ABCC")


def test_events_may_be_any_hashable():
    model = psl.PSL().fit([[1, (2, "x"), 1, (2, "x"), 1]])
    model.learn_one(1)
    assert model.predict_one() == (2, "x")


def test_long_sequences_keep_only_recent_history_but_predict_the_same():
    # Past the trimming threshold the learner must still match as deep as before.
    pattern = "ABCDABCEABCDABCF" * 40
    model = psl.PSL().fit([pattern])
    from psl import oracle

    reference = oracle.PSL().fit([pattern])
    assert [(h.body, h.head, h.hits, h.misses) for h in model] == [
        (r.body, r.head, r.hits, r.misses) for r in reference
    ]


def test_the_docstring_examples_run():
    import doctest

    import psl.learner

    failed, tried = doctest.testmod(psl.learner)
    assert tried > 0 and failed == 0


def test_hypotheses_are_live_views_equal_by_library_and_id():
    model = psl.PSL().fit(["ABCCABCC"])
    view = model.hypothesis(0)
    assert view == next(iter(model)) and hash(view) == hash(model.hypothesis(0))
    assert view != psl.PSL().fit(["ABCCABCC"]).hypothesis(0)
    hits = view.hits
    for event in "AB":
        model.learn_one(event)
    assert view.hits == hits + 1
    assert (
        repr(view)
        == f"Hypothesis(id=0, body=('A',), head='B', hits={hits + 1}, misses=0, updated=11)"
    )
