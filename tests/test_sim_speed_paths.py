"""The speed-ups of issue 24 (item 5) in what every simulated stage runs (the
teacher's wall clearance, the discretizer's observation symbol, the symbol
check, a recording's integer lists) give, bit for bit, what the code they
replace gave: each is pinned here against that code, kept as the reference,
on inputs drawn by Hypothesis. The behaviour digest (``khepera bench sim
--digest``) checks the whole simulated loop."""

from __future__ import annotations

import math
import re

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import examples

from fakes.arena import ARENA_NAMES, ROBOT_RADIUS, Segment, load_arena, point_segment_distance
from fakes.teacher import wall_clearance
from khepera import events, recording_format
from khepera.events import Discretizer, is_observation

#: Any worker may run any of these tests (tests/conftest.py).
SPREAD_OVER_WORKERS = True

_WALLS = {name: load_arena(name).varied(7).walls for name in ARENA_NAMES}
_coordinate = st.floats(-500.0, 2500.0, allow_nan=False)


def _reference_wall_clearance(walls, x: float, y: float) -> float:
    """wall_clearance as it was: min of point_segment_distance, less the radius."""
    return min(point_segment_distance(x, y, s) for s in walls) - ROBOT_RADIUS


@settings(max_examples=examples(200), deadline=None)
@given(
    points=st.lists(
        st.tuples(st.sampled_from(ARENA_NAMES), _coordinate, _coordinate), min_size=1, max_size=6
    )
)
def test_the_teachers_wall_clearance_is_the_minimum_over_the_walls_bit_for_bit(points):
    # Arenas in turn: the per-walls terms it keeps must follow the walls asked about.
    for name, x, y in points:
        walls = _WALLS[name]
        assert wall_clearance(walls, x, y) == _reference_wall_clearance(walls, x, y)
        # Any iterable of walls, and a zero-length wall, as before.
        listed = [*walls, Segment(x, y, x, y)]
        assert wall_clearance(listed, x + 1, y) == _reference_wall_clearance(listed, x + 1, y)
        assert math.copysign(1.0, wall_clearance(listed, x, y)) == -1.0  # on the point wall


def _outcome(function, *args):
    try:
        return ("value", function(*args))
    except Exception as error:
        return (type(error).__name__, str(error))


def _reference_observation(discretizer: Discretizer, proximity) -> str:
    """Discretizer.observation as it was: level() of each value."""
    if isinstance(proximity, (str, bytes)) or len(proximity) != 8:
        raise events.DiscretizationError(
            f"proximity {events.short_repr(proximity)} does not have 8 values."
        )
    return "y:" + "".join(str(discretizer.level(v)) for v in proximity)


_reading = st.one_of(
    st.integers(0, 1023),
    st.integers(0, 1023),
    st.integers(-3, 1030),
    st.booleans(),
    st.floats(0, 1023),
    st.integers(0, 1023).map(np.int64),
)


@settings(max_examples=examples(200), deadline=None)
@given(
    medium=st.integers(1, 1022),
    gap=st.integers(1, 1022),
    readings=st.lists(st.lists(_reading, min_size=7, max_size=9), min_size=1, max_size=4),
)
def test_the_observation_symbol_is_the_levels_of_the_readings(medium, gap, readings):
    discretizer = Discretizer((medium, min(medium + gap, 1023)))
    for proximity in readings:
        assert _outcome(discretizer.observation, proximity) == _outcome(
            _reference_observation, discretizer, proximity
        )
        assert _outcome(discretizer.observation, tuple(proximity)) == _outcome(
            _reference_observation, discretizer, tuple(proximity)
        )


def test_the_observation_symbol_follows_thresholds_changed_after_use():
    discretizer = Discretizer((200, 450))
    assert discretizer.observation((199, 200, 449, 450, 0, 1023, 5, 300)) == "y:01120201"
    discretizer.medium, discretizer.close = 100, 300
    assert discretizer.observation((199, 200, 449, 450, 0, 1023, 5, 300)) == "y:11220202"


_OBSERVATION = re.compile(r"y:[012]{8}(?:[0-3]{1,8})?\Z")


@settings(max_examples=examples(200), deadline=None)
@given(
    symbols=st.lists(
        st.one_of(
            st.from_regex(_OBSERVATION, fullmatch=True),
            st.text("y:u0123,-", max_size=14),
            st.integers(),
            st.none(),
        ),
        max_size=20,
    )
)
def test_the_observation_check_is_the_regex_whatever_it_saw_before(symbols):
    for symbol in symbols + symbols:  # the second time from what it kept
        expected = isinstance(symbol, str) and bool(_OBSERVATION.match(symbol))
        assert is_observation(symbol) is expected


def test_the_observation_check_keeps_a_bounded_number_of_answers():
    for k in range(events._OBSERVATION_ANSWERS_KEPT + 10):
        assert not is_observation(f"y:{k}")
    assert len(events._OBSERVATION_ANSWERS) <= events._OBSERVATION_ANSWERS_KEPT
    assert is_observation("y:01201201") and not is_observation("y:0120120")


def _reference_int_list(value, name, count, lo, hi, unit):
    """recording_format._int_list as it was."""
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise recording_format._Invalid(
            f"{name} is {events.short_repr(value)}, not a list of {count} integers"
        )
    for item in value:
        if not events.is_int(item):
            raise recording_format._Invalid(
                f"{name} holds {events.short_repr(item)}, which is not an integer"
            )
        if not lo <= item <= hi:
            raise recording_format._Invalid(
                f"{name} value {item} is outside {lo}..{hi} {unit}".rstrip()
            )
    return tuple(int(item) for item in value)


@settings(max_examples=examples(200), deadline=None)
@given(value=st.one_of(st.lists(_reading, max_size=9), st.integers(), st.text(max_size=3)))
def test_a_recordings_integer_list_is_checked_as_before(value):
    for unit in ("", "pulses/10 ms"):
        args = (value, "proximity", 8, 0, 1023, unit)
        new = _outcome(recording_format._int_list, *args)
        assert new == _outcome(_reference_int_list, *args)
        if new[0] == "value":
            assert all(type(v) is int for v in new[1])


def _reference_symbol(actions: events.ActionSet, pair) -> str:
    """ActionSet.symbol as it was: the pair checked, then looked up."""
    checked = events._speed_pair(pair, "action", error=events.DiscretizationError)
    if checked not in actions._set:
        raise events.DiscretizationError(
            f"action {list(checked)} is not in the action set "
            f"{[list(p) for p in actions._pairs]}; use nearest() to map it on purpose."
        )
    return f"u:{checked[0]},{checked[1]}"


_speed = st.one_of(st.integers(-6, 6), st.integers(-130, 130), st.booleans(), st.floats(-6, 6))


@settings(max_examples=examples(200), deadline=None)
@given(
    pairs=st.lists(st.tuples(st.integers(-6, 6), st.integers(-6, 6)), min_size=1, unique=True),
    asked=st.lists(st.lists(_speed, min_size=1, max_size=3), max_size=10),
)
def test_an_actions_symbol_is_the_checked_pair_of_the_set(pairs, asked):
    actions = events.ActionSet(pairs)
    for pair in [*pairs, *asked]:
        for form in (tuple(pair), list(pair)):
            assert _outcome(actions.symbol, form) == _outcome(_reference_symbol, actions, form)


def _reference_contains(actions: events.ActionSet, item) -> bool:
    """ActionSet.__contains__ as it was."""
    if isinstance(item, str):
        return item in actions._symbols
    if isinstance(item, (tuple, list)) and len(item) == 2 and all(events.is_int(v) for v in item):
        return (item[0], item[1]) in actions._set
    return False


@settings(max_examples=examples(200), deadline=None)
@given(
    pairs=st.lists(st.tuples(st.integers(-6, 6), st.integers(-6, 6)), min_size=1, unique=True),
    asked=st.lists(st.lists(_speed, max_size=3), max_size=10),
)
def test_an_action_set_holds_what_it_held(pairs, asked):
    actions = events.ActionSet(pairs)
    for item in [*pairs, *asked]:
        for form in (tuple(item), list(item)):
            assert (form in actions) is _reference_contains(actions, form)


def _reference_decode(raw: bytes):
    """recording_format._decode as it was: json.loads with parse_constant."""
    import json

    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise recording_format._Invalid(f"byte {error.start} is not UTF-8 text") from None
    try:
        return json.loads(text, parse_constant=recording_format._reject_constant)
    except RecursionError:
        raise recording_format._Invalid("the JSON is nested too deeply") from None
    except ValueError as error:
        raise recording_format._Invalid(
            f"it is not valid JSON ({str(error).split(':')[0]})"
        ) from None


_JSON_PIECES = ['{"k":', "1", ",", '"t":', "0.5", "NaN", "-Infinity", "[", "]", "{", "}", '"x"']


@settings(max_examples=examples(200), deadline=None)
@given(
    text=st.one_of(
        st.lists(st.sampled_from(_JSON_PIECES), max_size=12).map("".join),
        st.text(max_size=20),
    ),
    prefix=st.sampled_from(["", "\ufeff", " ", "\n"]),
)
def test_a_recording_line_decodes_as_json_loads_did(text, prefix):
    for raw in ((prefix + text).encode("utf-8"), b"\xff" + text.encode("utf-8")):
        assert _outcome(recording_format._decode, raw) == _outcome(_reference_decode, raw)


def test_a_recording_line_nested_too_deeply_is_refused_as_before():
    deep = b"[" * 100_000 + b"]" * 100_000
    assert _outcome(recording_format._decode, deep) == _outcome(_reference_decode, deep)
    assert _outcome(recording_format._decode, deep)[0] == "_Invalid"


#: ``digest(60)`` of khepera.app.bench.sim (every case, 60 stages each), as
#: the code before these speed-ups gave it (a0a42fe). A change of the
#: simulated robot's behaviour changes it: then it is a change to make on
#: purpose, with its physical reason in docs/simulator.md, and this value
#: is updated with it. (The IR cast's last bits depend on the machine's
#: BLAS kernel, docs/simulator.md; the readings hashed are rounded integers,
#: which a last bit practically never moves.)
DIGEST_60 = "ac1701ede047f83de825a8ecc75ca3f73fc4bfaefcd4d2403ab3145488dcef81"


def test_the_simulated_loop_behaves_as_before_the_speed_ups():
    from khepera.app.bench.sim import digest

    result = digest(60)
    assert (result["digest"], result["replies"]) == (DIGEST_60, 2299)
