"""Saving and loading PSL libraries: exact round trips, and refusing bad files."""

from __future__ import annotations

import gzip
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import psl
from psl import ModelFormatError

atoms = st.one_of(st.integers(-5, 5), st.text(max_size=3), st.integers(-(2**70), 2**70))
events = st.recursive(atoms, lambda inner: st.tuples(inner, inner) | st.tuples(inner), max_leaves=4)
tmp = settings(suppress_health_check=[HealthCheck.function_scoped_fixture])


def rows(model) -> list[tuple]:
    return [(h.id, h.body, h.head, h.hits, h.misses, h.updated) for h in model]


def trained(seqs, counting="paper", max_length=None):
    return psl.PSL(counting=counting, max_length=max_length).fit(seqs)


@tmp
@given(
    st.lists(
        st.lists(st.sampled_from([1, "a", (1, "a"), ((2,), "b"), "é\ud800"]), max_size=30),
        min_size=1,
        max_size=3,
    ),
    st.sampled_from(psl.COUNTING_POLICIES),
    st.sampled_from([None, 2]),
    st.sampled_from(["model.json", "model.json.gz"]),
)
def test_save_load_save_is_byte_identical(tmp_path, seqs, counting, cap, name):
    model = trained(seqs, counting, cap)
    first = tmp_path / name
    second = tmp_path / ("again-" + name)
    model.save(first)
    loaded = psl.PSL.load(first)
    loaded.save(second)
    assert first.read_bytes() == second.read_bytes()
    assert rows(loaded) == rows(model)
    assert (loaded.counting, loaded.max_length, loaded.clock) == (counting, cap, model.clock)


@given(
    st.lists(st.lists(events, max_size=20), min_size=1, max_size=2), st.lists(events, max_size=20)
)
def test_a_loaded_library_learns_and_predicts_as_the_original(seqs, more):
    model = trained(seqs)
    loaded = psl.PSL.from_dict(json.loads(json.dumps(model.to_dict())))
    for event in more:
        assert loaded.predict_one() == model.predict_one()
        model.learn_one(event)
        loaded.learn_one(event)
    assert rows(loaded) == rows(model)


def test_the_file_is_versioned_readable_json(tmp_path):
    path = tmp_path / "abcc.json"
    trained(["ABCCABCC"]).save(path)
    data = json.loads(path.read_text())
    assert data["format"] == "psl-library" and data["version"] == 1
    assert data["hypotheses"][4] == [4, ["B", "C"], "C", 1, 0, 9]


def test_tuples_are_tagged_in_the_file():
    data = trained([[(1, "a"), 2, (1, "a"), 3]]).to_dict()
    assert data["hypotheses"][0][1] == [{"tuple": [1, "a"]}]


def test_a_gz_name_writes_gzip(tmp_path):
    path = tmp_path / "abcc.json.gz"
    trained(["ABCCABCC"]).save(path)
    assert json.loads(gzip.decompress(path.read_bytes()))["version"] == 1


@pytest.mark.parametrize("event", [1.5, None, 2j, frozenset(), True, b"x"])
def test_saving_an_event_that_would_not_round_trip_is_refused(event, tmp_path):
    model = trained([["a", event, "a", "b"]])
    with pytest.raises(TypeError, match="only int, str and tuples of them round-trip"):
        model.save(tmp_path / "m.json")


def append_copy_of_first(d: dict) -> None:
    d["clock"] += 1
    d["hypotheses"].append([len(d["hypotheses"])] + d["hypotheses"][0][1:3] + [1, 0, d["clock"]])


def valid_dict() -> dict:
    return trained(["ABCCABCCABCC"]).to_dict()


@pytest.mark.parametrize(
    "change, problem",
    [
        (lambda d: d.update(version=2), "version 2 is not supported"),
        (lambda d: d.update(format="other"), "not a PSL library"),
        (lambda d: d.update(counting="greedy"), "counting must be one of"),
        (lambda d: d.update(max_length=1), "longer than max_length 1"),
        (lambda d: d.update(clock=3), "after the library's clock 3"),
        (
            lambda d: d["hypotheses"][2].__setitem__(3, -1),
            "hypothesis 2 hits must be an integer from 1",
        ),
        (
            lambda d: d["hypotheses"][2].__setitem__(3, 2**64),
            "hypothesis 2 hits must be an integer from 1",
        ),
        (
            lambda d: d["hypotheses"][2].__setitem__(4, "1"),
            "hypothesis 2 misses must be an integer",
        ),
        (lambda d: d["hypotheses"][1].__setitem__(0, 7), "hypothesis 1 has id 7"),
        (lambda d: d["hypotheses"][1].__setitem__(1, []), "body must be a non-empty list"),
        (
            lambda d: d["hypotheses"][1].__setitem__(2, 1.5),
            "hypothesis 1 head: 1.5 is not an event",
        ),
        (lambda d: d["hypotheses"][1].__setitem__(5, d["hypotheses"][0][5]), "shares the stamp"),
        (lambda d: append_copy_of_first(d), "repeats the body and head"),
        (lambda d: d.pop("clock"), "missing keys ['clock']"),
        (lambda d: d["hypotheses"].append([6, ["A"]]), "must be a list of 6 fields"),
    ],
)
def test_a_wrong_file_names_itself_and_the_problem(tmp_path, change, problem):
    data = valid_dict()
    change(data)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ModelFormatError) as raised:
        psl.PSL.load(path)
    assert str(raised.value).startswith(f"{path}: ")
    assert problem in str(raised.value)
    assert isinstance(raised.value, ValueError)


def test_a_truncated_file_is_refused(tmp_path):
    path = tmp_path / "cut.json"
    trained(["ABCCABCC"]).save(path)
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ModelFormatError, match=r"cut\.json: not valid JSON .*truncated or corrupt"):
        psl.PSL.load(path)


def test_a_truncated_gzip_file_is_refused(tmp_path):
    path = tmp_path / "cut.json.gz"
    trained(["ABCCABCC"]).save(path)
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ModelFormatError, match=r"cut\.json\.gz: not a readable gzip file"):
        psl.PSL.load(path)


def test_a_missing_file_is_the_os_error():
    with pytest.raises(FileNotFoundError):
        psl.PSL.load("/nonexistent/model.json")


@given(st.binary(max_size=200))
def test_arbitrary_bytes_raise_model_format_error_only(raw):
    with pytest.raises(ModelFormatError):
        psl.modelfile.loads(raw, "junk.json")


@given(st.binary(max_size=200))
def test_arbitrary_gzip_payloads_raise_model_format_error_only(raw):
    with pytest.raises(ModelFormatError):
        psl.modelfile.loads(gzip.compress(raw), "junk.json.gz")


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4)
    ),
    max_leaves=12,
)


@given(json_values)
def test_arbitrary_json_raises_model_format_error_only(value):
    with pytest.raises(ModelFormatError):
        psl.modelfile.loads(json.dumps(value).encode(), "junk.json")


@given(st.data())
def test_a_valid_file_with_one_field_replaced_loads_or_raises_model_format_error(data):
    d = valid_dict()
    row = data.draw(st.integers(0, len(d["hypotheses"]) - 1))
    column = data.draw(st.integers(0, 5))
    d["hypotheses"][row][column] = data.draw(json_values)
    try:
        model = psl.PSL.from_dict(d, source="edited.json")
    except ModelFormatError as error:
        assert str(error).startswith("edited.json: ")
    else:
        assert len(model) == len(d["hypotheses"])


def test_deeply_nested_events_are_refused_not_crashed():
    nested = "x"
    for _ in range(5000):
        nested = {"tuple": [nested]}
    d = valid_dict()
    d["hypotheses"][0][2] = nested
    with pytest.raises(ModelFormatError, match="nested too deeply"):
        psl.PSL.from_dict(d, source="deep.json")
