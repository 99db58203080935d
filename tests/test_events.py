"""The event alphabet: action set, thresholds, symbols, settings."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, strategies as st

from khepera.errors import ConfigError, KheperaError
from khepera.events import (
    CLOSE,
    DEFAULT_ACTIONS,
    FAR,
    MEDIUM,
    RESPONSE_CURVE_MM,
    TELEOP_KEYS,
    ActionSet,
    DiscretizationError,
    Discretizer,
    distance_mm,
    is_action,
    is_observation,
    observation_levels,
)
from khepera.stage import Stage

speeds = st.integers(-127, 127)
pairs = st.tuples(speeds, speeds)
readings = st.lists(st.integers(0, 1023), min_size=8, max_size=8).map(tuple)


# -- the default alphabet -------------------------------------------------------


def test_default_key_map_follows_teleop_twist_keyboard():
    forward_left, forward, forward_right = TELEOP_KEYS["u"], TELEOP_KEYS["i"], TELEOP_KEYS["o"]
    spin_left, stop, spin_right = TELEOP_KEYS["j"], TELEOP_KEYS["k"], TELEOP_KEYS["l"]
    back_left, back, back_right = TELEOP_KEYS["m"], TELEOP_KEYS[","], TELEOP_KEYS["."]
    assert forward[0] == forward[1] > 0
    assert back[0] == back[1] < 0
    assert stop == (0, 0)
    # turning left: the right wheel is faster; on the spot: opposite wheels.
    assert 0 < forward_left[0] < forward_left[1]
    assert 0 < forward_right[1] < forward_right[0]
    assert spin_left[0] == -spin_left[1] < 0 and spin_right[0] == -spin_right[1] > 0
    # teleop_twist_keyboard's m is (x=-1, th=-1): reversing, right wheel faster backwards.
    assert back_left[1] < back_left[0] < 0 and back_right[0] < back_right[1] < 0
    assert len(DEFAULT_ACTIONS) == len(set(TELEOP_KEYS.values())) == 9


def test_default_speeds_suit_a_corridor_at_ten_hertz():
    # 1 unit = 8 mm/s; at 10 Hz the forward step is a few mm, well under the
    # 20 mm of the close threshold, so close is seen several stages before contact.
    forward_mm_per_stage = TELEOP_KEYS["i"][0] * 8 / 10
    assert 2 <= forward_mm_per_stage <= 8
    left, right = TELEOP_KEYS["u"]
    radius_mm = 53 / 2 * (left + right) / (right - left)
    assert 70 / 2 < radius_mm < 180 - 70 / 2


# -- ActionSet ------------------------------------------------------------------


@given(pairs)
def test_every_pair_of_a_set_round_trips_through_its_symbol(pair):
    actions = ActionSet([pair, (0, 0)] if pair != (0, 0) else [pair])
    symbol = actions.symbol(pair)
    assert symbol == f"u:{pair[0]},{pair[1]}"
    assert actions.pair(symbol) == pair
    assert pair in actions and symbol in actions and is_action(symbol)


@given(pairs)
def test_an_action_outside_the_set_is_refused_not_guessed(pair):
    if pair in DEFAULT_ACTIONS:
        return
    assert pair not in DEFAULT_ACTIONS
    with pytest.raises(DiscretizationError, match=r"not in the action set"):
        DEFAULT_ACTIONS.symbol(pair)
    with pytest.raises(DiscretizationError):
        Discretizer().action(pair)


@given(pairs)
def test_nearest_is_a_closest_member_and_ignores_order(pair):
    nearest = DEFAULT_ACTIONS.nearest(pair)
    assert nearest in DEFAULT_ACTIONS
    best = min((a - pair[0]) ** 2 + (b - pair[1]) ** 2 for a, b in DEFAULT_ACTIONS)
    assert (nearest[0] - pair[0]) ** 2 + (nearest[1] - pair[1]) ** 2 == best
    assert ActionSet(list(reversed(DEFAULT_ACTIONS.pairs))).nearest(pair) == nearest


def test_nearest_of_a_member_is_itself_and_joystick_values_snap():
    for pair in DEFAULT_ACTIONS:
        assert DEFAULT_ACTIONS.nearest(pair) == pair
    assert DEFAULT_ACTIONS.nearest((6, 6)) == (5, 5)
    assert DEFAULT_ACTIONS.nearest((1, 0)) == (0, 0)


@pytest.mark.parametrize(
    "symbol", ["u:5", "u:5,5,5", "u: 5,5", "u:05,5", "u:-0,0", "y:5,5", "u:1,1", 5, None]
)
def test_malformed_or_foreign_action_symbols_are_errors(symbol):
    with pytest.raises(DiscretizationError):
        DEFAULT_ACTIONS.pair(symbol)
    assert symbol not in DEFAULT_ACTIONS


@pytest.mark.parametrize(
    "pairs, fragment",
    [
        ([], "empty"),
        ([(1, 1), (1, 1)], "twice"),
        ([(128, 0)], "outside"),
        ([(1.5, 0)], "integer"),
        ([(True, 0)], "integer"),
        ([(1, 2, 3)], "pair"),
        ("u:1,1", "not a list"),
    ],
)
def test_bad_action_sets_are_config_errors(pairs, fragment):
    with pytest.raises(ConfigError, match=fragment):
        ActionSet(pairs)


@given(st.lists(pairs, min_size=1, max_size=12, unique=True))
def test_action_set_dict_round_trip_through_json(pair_list):
    actions = ActionSet(pair_list)
    again = ActionSet.from_dict(json.loads(json.dumps(actions.to_dict())))
    assert again == actions and again.pairs == actions.pairs


# -- thresholds and observations ---------------------------------------------------


@pytest.mark.parametrize(
    "distance, level",
    [
        (10, CLOSE),
        (20, CLOSE),
        (30, MEDIUM),
        (40, FAR),
        (50, FAR),
        (60, FAR),
        (80, FAR),
        (100, FAR),
    ],
)
def test_default_thresholds_map_the_documented_distances(distance, level):
    # Documented: close nearer than 20 mm, medium nearer than about 39 mm.
    value = dict(RESPONSE_CURVE_MM)[distance]
    assert Discretizer().level(value) == level


def test_default_thresholds_mean_a_few_centimetres_and_ignore_the_idle_floor():
    medium_mm, close_mm = Discretizer().threshold_distances_mm()
    assert close_mm == pytest.approx(20)
    assert 35 < medium_mm < 40
    # a real sensor with nothing in range reads 20..150: always far.
    assert all(Discretizer().level(v) == FAR for v in range(20, 151))


def test_distance_interpolates_the_response_curve():
    for distance, value in RESPONSE_CURVE_MM:
        assert distance_mm(value) == pytest.approx(distance)
    assert distance_mm(1023) == 10 and distance_mm(0) == 100


@given(readings, st.integers(1, 1022), st.integers(1, 1022))
def test_observation_digit_is_the_level_of_each_sensor(proximity, a, b):
    if a == b:
        return
    medium, close = min(a, b), max(a, b)
    discretizer = Discretizer((medium, close))
    symbol = discretizer.observation(proximity)
    assert is_observation(symbol) and not is_action(symbol)
    for value, level in zip(proximity, observation_levels(symbol)):
        assert level == (2 if value >= close else 1 if value >= medium else 0)


@given(readings, readings)
def test_observation_is_monotone_in_each_sensor(low, high):
    # moving any obstacle closer never makes a sensor read farther.
    pointwise_max = tuple(max(x, y) for x, y in zip(low, high))
    d = Discretizer()
    for lo_level, hi_level in zip(
        observation_levels(d.observation(low)), observation_levels(d.observation(pointwise_max))
    ):
        assert hi_level >= lo_level


@pytest.mark.parametrize(
    "proximity",
    [(0,) * 7, (0,) * 9, (0,) * 7 + (1024,), (0,) * 7 + (-1,), (0,) * 7 + (1.0,), "00000000"],
)
def test_bad_proximity_readings_are_errors(proximity):
    with pytest.raises(DiscretizationError):
        Discretizer().observation(proximity)


@given(st.sampled_from(DEFAULT_ACTIONS.pairs), readings)
def test_action_and_observation_symbols_are_disjoint(pair, proximity):
    d = Discretizer()
    u, y = d.stage_events(Stage(k=0, t=0.0, action=pair, proximity=proximity))
    assert u != y
    assert is_action(u) and not is_observation(u)
    assert is_observation(y) and not is_action(y)


def test_events_interleave_actions_and_observations_in_stage_order():
    d = Discretizer()
    stages = [
        Stage(k=0, t=0.0, action=(5, 5), proximity=(0,) * 8),
        Stage(k=1, t=0.1, action=(0, 0), proximity=(1000,) + (300,) * 7),
    ]
    assert d.events(stages) == ["u:5,5", "y:00000000", "u:0,0", "y:21111111"]


def test_a_stage_outside_the_alphabet_names_its_stage():
    with pytest.raises(DiscretizationError, match=r"stage k=7: action \[9, 9\]"):
        Discretizer().stage_events(Stage(k=7, t=0.7, action=(9, 9), proximity=(0,) * 8))


# -- settings -------------------------------------------------------------------


@given(
    st.integers(1, 1022),
    st.integers(1, 1022),
    st.lists(pairs, min_size=1, max_size=12, unique=True),
)
def test_settings_round_trip_through_json(a, b, pair_list):
    if a == b:
        return
    d = Discretizer((min(a, b), max(a, b)), ActionSet(pair_list))
    again = Discretizer.from_settings(json.loads(json.dumps(d.settings())))
    assert again == d and again.settings() == d.settings()
    again.check_compatible(d)


def _settings(**changes):
    settings = Discretizer().settings()
    settings.update(changes)
    return settings


@pytest.mark.parametrize(
    "settings, fragment",
    [
        ([], "not a dict"),
        ({k: v for k, v in _settings().items() if k != "actions"}, "missing actions"),
        (_settings(extra=1), "unknown extra"),
        (_settings(format="psl-model"), "format"),
        (_settings(version=2), "version 2 is not supported"),
        (_settings(version=True), "version True"),
        (_settings(thresholds={"medium": 500, "close": 400}), "medium < close"),
        (_settings(thresholds={"medium": 0, "close": 400}), "0 < medium"),
        (_settings(thresholds={"medium": 100, "close": 1024}), "close <= 1023"),
        (_settings(thresholds={"medium": 100.5, "close": 400}), "integers"),
        (_settings(thresholds=[200, 450]), "thresholds"),
        (_settings(actions="u:5,5"), "actions"),
        (_settings(actions=[[5, 5], [5, 5]]), "twice"),
    ],
)
def test_invalid_settings_say_what_is_wrong(settings, fragment):
    with pytest.raises(ConfigError, match=fragment) as caught:
        Discretizer.from_settings(settings)
    assert str(caught.value).endswith(".") and "\n" not in str(caught.value)


def test_incompatible_thresholds_are_refused_naming_both_values():
    trained = Discretizer((200, 450))
    with pytest.raises(ConfigError, match=r"the recording .*medium 250.*medium 200"):
        trained.check_compatible(Discretizer((250, 450)), "the recording")
    assert trained != Discretizer((250, 450))


def test_incompatible_action_sets_are_refused_naming_the_differing_pairs():
    trained = Discretizer()
    other = Discretizer(actions=ActionSet(list(DEFAULT_ACTIONS.pairs[:-1]) + [(10, 10)]))
    with pytest.raises(ConfigError, match=r"\[\[10, 10\]\] only there, \[\[-5, -3\]\] only here"):
        trained.check_compatible(other, "the recording")


def test_order_of_the_action_set_does_not_make_settings_incompatible():
    reordered = Discretizer(actions=ActionSet(list(reversed(DEFAULT_ACTIONS.pairs))))
    Discretizer().check_compatible(reordered)
    assert reordered == Discretizer() and hash(reordered) == hash(Discretizer())


def test_discretization_errors_are_project_errors():
    assert issubclass(DiscretizationError, KheperaError)


def test_proximity_value_inverts_distance_on_the_response_curve():
    from khepera.events import RESPONSE_CURVE_MM, distance_mm, proximity_value

    for distance, value in RESPONSE_CURVE_MM:
        assert proximity_value(distance) == value
        assert distance_mm(value) == distance
    for distance in range(10, 101):
        assert abs(distance_mm(proximity_value(distance)) - distance) <= 1.0
