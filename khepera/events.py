"""The event alphabet: stages to the paper's discrete events (sans-I/O).

A demonstration is the event sequence eta = (u_1, y_1, u_2, y_2, ...) of the
paper (section II). This module turns the raw values of a
:class:`~khepera.stage.Stage` into those symbols:

- an **action** ``u`` is one (left, right) speed pair of an :class:`ActionSet`,
  written ``"u:L,R"`` (e.g. ``"u:5,5"``), speeds in pulses per 10 ms;
- an **observation** ``y`` is the eight proximity sensors, each thresholded
  into far (0), medium (1) or close (2), written ``"y:"`` and eight digits,
  sensor 0 first (e.g. ``"y:00120000"``): 3^8 = 6561 symbols.

The two sets are disjoint by their prefix. The settings of a
:class:`Discretizer` (thresholds and action set) are a versioned, JSON-able
dict saved in every recording and model, so recognition discretizes exactly
as training did (:meth:`Discretizer.check_compatible`).

Examples
--------
>>> d = Discretizer()
>>> d.stage_events(Stage(k=0, t=0.0, action=(5, 5),
...                      proximity=(0, 300, 600, 0, 0, 0, 0, 0)))
('u:5,5', 'y:01200000')
"""

from __future__ import annotations

import re
from typing import Any, TypeGuard
from collections.abc import Iterable, Iterator, Mapping, Sequence

from khepera.ambient import AmbientLevels
from khepera.errors import ConfigError, KheperaError
from khepera.protocol import SENSOR_COUNT, SENSOR_MAX, SPEED_MAX
from khepera.stage import Stage

ACTION_PREFIX = "u:"
OBSERVATION_PREFIX = "y:"

#: Proximity levels, the digits of an observation symbol.
FAR, MEDIUM, CLOSE = 0, 1, 2

#: The IR response on white paper (K-Team manual via RoadNarrows' default
#: calibration): (distance mm, raw value). Used to document what thresholds
#: mean; a real sensor varies with surface colour and from sensor to sensor.
RESPONSE_CURVE_MM = (
    (10, 1000),
    (20, 450),
    (30, 275),
    (40, 190),
    (50, 150),
    (60, 125),
    (80, 100),
    (100, 80),
)

#: Default thresholds on the raw 0..1023 proximity value.
#: ``medium`` = 200 is just above the highest idle floor reported for real
#: Khepera II sensors (20..150 with nothing in range), so an empty
#: surrounding reads far on every sensor; on the response curve it means
#: about 39 mm. ``close`` = 450 is 20 mm: about the clearance at which a
#: 70 mm robot in a ~180 mm corridor is about to touch a wall. Together: the
#: paper's "distances of a few centimeters". Recordings are made with these;
#: ``khepera train`` re-discretizes the raw values with thresholds it
#: chooses on validation runs (medium 4-10 cm, close 2-5 cm on the curve
#: above), unless told ``--thresholds fixed``: in the simulated corridor
#: these defaults read far on almost every sensor (docs/recognition.md).
DEFAULT_MEDIUM = 200
DEFAULT_CLOSE = 450

SETTINGS_FORMAT = "khepera-discretizer"
SETTINGS_VERSION = 1

_ACTION_RE = re.compile(r"u:(-?[0-9]{1,3}),(-?[0-9]{1,3})\Z")
# Eight proximity digits, then the ambient part's digits if there is one.
#: The proximity levels are 0..2; an ambient part's digits 0..3 (its side
#: code's glare level and "behind", khepera/ambient.py).
_OBSERVATION_RE = re.compile(rf"y:[012]{{{SENSOR_COUNT}}}(?:[0-3]{{1,{SENSOR_COUNT}}})?\Z")


class DiscretizationError(KheperaError, ValueError):
    """A value has no symbol: an action outside the action set, a proximity
    reading of the wrong length or range, a malformed symbol."""


def is_int(value: Any) -> bool:
    """An integer and not a bool (bool is an int in Python, but True is never
    a speed, a sensor value or a stage number). The one copy: recordings and
    the key map check their integers with it too.

    >>> is_int(3), is_int(True), is_int(3.0)
    (True, False, False)
    """
    return isinstance(value, int) and not isinstance(value, bool)


def _speed_pair(pair: Any, where: str, error: type[KheperaError] = ConfigError) -> tuple[int, int]:
    """Validate one (left, right) speed pair, pulses per 10 ms."""
    if not isinstance(pair, (tuple, list)) or len(pair) != 2 or not all(is_int(v) for v in pair):
        raise error(f"{where}: {pair!r} is not a (left, right) pair of integer speeds.")
    left, right = pair
    if not (-SPEED_MAX <= left <= SPEED_MAX and -SPEED_MAX <= right <= SPEED_MAX):
        raise error(
            f"{where}: speed pair {pair!r} is outside -{SPEED_MAX}..{SPEED_MAX} pulses per 10 ms."
        )
    return int(left), int(right)


class ActionSet:
    """The discrete action alphabet: (left, right) wheel speeds, pulses/10 ms.

    The order of ``pairs`` is kept for display and for :meth:`to_dict`, but no
    behaviour depends on it: two sets with the same pairs are equal, give the
    same symbols, and :meth:`nearest` breaks ties without looking at order.

    >>> actions = ActionSet([(5, 5), (0, 0), (-3, 3)])
    >>> actions.symbol((5, 5)), actions.pair("u:-3,3"), (0, 0) in actions
    ('u:5,5', (-3, 3), True)
    >>> actions.nearest((4, 6))
    (5, 5)
    """

    def __init__(self, pairs: Sequence[tuple[int, int]]):
        if isinstance(pairs, (str, bytes)) or not isinstance(pairs, Sequence):
            raise ConfigError(f"action set: {pairs!r} is not a list of (left, right) pairs.")
        checked = [_speed_pair(p, f"action set entry {i}") for i, p in enumerate(pairs)]
        if not checked:
            raise ConfigError("action set: it is empty; it needs at least one (left, right) pair.")
        seen: set[tuple[int, int]] = set()
        for pair in checked:
            if pair in seen:
                raise ConfigError(f"action set: the pair {list(pair)} appears twice.")
            seen.add(pair)
        self._pairs = tuple(checked)
        self._set = frozenset(checked)
        self._symbols = frozenset(f"{ACTION_PREFIX}{left},{right}" for left, right in checked)

    @property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        return self._pairs

    @property
    def symbols(self) -> tuple[str, ...]:
        return tuple(self.symbol(p) for p in self._pairs)

    def __len__(self) -> int:
        return len(self._pairs)

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter(self._pairs)

    def __contains__(self, item: object) -> bool:
        """A (left, right) pair or a ``"u:L,R"`` symbol of this set."""
        if isinstance(item, str):
            return item in self._symbols
        if isinstance(item, (tuple, list)) and len(item) == 2 and all(is_int(v) for v in item):
            return (item[0], item[1]) in self._set
        return False

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ActionSet):
            return NotImplemented
        return self._set == other._set

    def __hash__(self) -> int:
        return hash(self._set)

    def __repr__(self) -> str:
        return f"ActionSet({list(self._pairs)!r})"

    def symbol(self, pair: tuple[int, int]) -> str:
        """``"u:L,R"`` for a pair of this set; :class:`DiscretizationError` otherwise."""
        checked = _speed_pair(pair, "action", error=DiscretizationError)
        if checked not in self._set:
            raise DiscretizationError(
                f"action {list(checked)} is not in the action set "
                f"{[list(p) for p in self._pairs]}; use nearest() to map it on purpose."
            )
        return f"{ACTION_PREFIX}{checked[0]},{checked[1]}"

    def pair(self, symbol: str) -> tuple[int, int]:
        """The (left, right) pair of a ``"u:L,R"`` symbol of this set."""
        match = _ACTION_RE.match(symbol) if isinstance(symbol, str) else None
        if not match:
            raise DiscretizationError(f"{symbol!r} is not an action symbol of the form 'u:L,R'.")
        pair = (int(match[1]), int(match[2]))
        if symbol not in self._symbols:
            raise DiscretizationError(f"action symbol {symbol!r} is not in the action set.")
        return pair

    def nearest(self, pair: tuple[int, int]) -> tuple[int, int]:
        """The pair of this set closest to ``pair`` (Euclidean, in speed units).

        Ties go to the slower pair (smaller |left| + |right|), then to the
        smaller (left, right), so the answer never depends on the set's order.
        A joystick or a controller that emits arbitrary speeds maps onto the
        alphabet only through this call: :meth:`symbol` refuses to guess.
        """
        left, right = _speed_pair(pair, "action", error=DiscretizationError)
        return min(
            self._pairs,
            key=lambda p: ((p[0] - left) ** 2 + (p[1] - right) ** 2, abs(p[0]) + abs(p[1]), p),
        )

    def to_dict(self) -> dict[str, Any]:
        return {"pairs": [list(p) for p in self._pairs]}

    @classmethod
    def from_dict(cls, data: Any) -> ActionSet:
        if not isinstance(data, Mapping) or set(data) != {"pairs"}:
            raise ConfigError(
                f"action set: expected {{'pairs': [[left, right], ...]}}, got {short_repr(data)}."
            )
        if not isinstance(data["pairs"], list):
            raise ConfigError(f"action set: 'pairs' is {short_repr(data['pairs'])}, not a list.")
        return cls(data["pairs"])


#: Cruising speed of the default key map, pulses per 10 ms: 40 mm/s, 4 mm per
#: stage at 10 Hz, so the close threshold (20 mm) is five stages from contact.
CRUISE = 5
#: Inner wheel of an arc: radius = 26.5 mm * (5 + 3) / (5 - 3) = 106 mm, a bend
#: that fits a ~180 mm corridor.
ARC_INNER = 3
#: Wheel speed of a spin on the spot: 24 mm/s per wheel, about 52 deg/s with
#: the 53 mm wheel base, so a half turn takes ~3.5 s (35 stages).
SPIN = 3

#: The teleoperation key map, in the layout of ROS teleop_twist_keyboard:
#:
#:     u i o      forward-left   forward   forward-right
#:     j k l      spin left      stop      spin right
#:     m , .      back-left      back      back-right
#:
#: "back-left" is the twist (x=-1, th=-1) of teleop_twist_keyboard: reversing
#: with the right wheel faster. Values: (left, right), pulses per 10 ms.
TELEOP_KEYS: dict[str, tuple[int, int]] = {
    "u": (ARC_INNER, CRUISE),
    "i": (CRUISE, CRUISE),
    "o": (CRUISE, ARC_INNER),
    "j": (-SPIN, SPIN),
    "k": (0, 0),
    "l": (SPIN, -SPIN),
    "m": (-ARC_INNER, -CRUISE),
    ",": (-CRUISE, -CRUISE),
    ".": (-CRUISE, -ARC_INNER),
}

#: The nine pairs of :data:`TELEOP_KEYS`: about ten actions, as in the paper.
#: No faster speed levels: each level would add nine more actions, and the
#: paper's alphabet is about ten.
DEFAULT_ACTIONS = ActionSet(list(TELEOP_KEYS.values()))


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for a one-line message
    about a bad value (recordings use it too).

    >>> short_repr("x" * 100, limit=10)
    "'xxxxxx..."
    """
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _printable(key: Any) -> str:
    """A key for a message: as it is, or its repr if it has a line break or
    other control character (a message is one line)."""
    text = str(key)
    return text if text.isprintable() else short_repr(key)


def distance_mm(value: float) -> float:
    """The distance (mm) a raw proximity value means on :data:`RESPONSE_CURVE_MM`,
    interpolated linearly; clamped to the curve's ends (10..100 mm)."""
    curve = RESPONSE_CURVE_MM
    if value >= curve[0][1]:
        return float(curve[0][0])
    for (d_near, v_near), (d_far, v_far) in zip(curve, curve[1:]):
        if value >= v_far:
            return d_near + (v_near - value) / (v_near - v_far) * (d_far - d_near)
    return float(curve[-1][0])


def proximity_value(distance: float) -> int:
    """The raw proximity value at ``distance`` mm on :data:`RESPONSE_CURVE_MM`
    (the inverse of :func:`distance_mm`), rounded; clamped to the curve."""
    curve = RESPONSE_CURVE_MM
    if distance <= curve[0][0]:
        return curve[0][1]
    for (d_near, v_near), (d_far, v_far) in zip(curve, curve[1:]):
        if distance <= d_far:
            return round(v_near + (distance - d_near) / (d_far - d_near) * (v_far - v_near))
    return curve[-1][1]


class Discretizer:
    """Stages to (action, observation) symbols.

    Args:
        thresholds: (medium, close) on the raw proximity value, 0..1023,
            medium < close. A sensor reading >= close is close (2), >= medium
            is medium (1), else far (0). Defaults (200, 450): about 39 mm and
            20 mm on the white-paper response curve.
        actions: the action alphabet; an action outside it is an error.
        ambient: None (the default: proximity only, the paper's symbols), or
            an :class:`~khepera.ambient.AmbientLevels`: the observation then
            also has one digit per ambient group (:mod:`khepera.ambient`),
            and every stage must carry its ambient readings (``O``).
    """

    def __init__(
        self,
        thresholds: tuple[int, int] = (DEFAULT_MEDIUM, DEFAULT_CLOSE),
        actions: ActionSet = DEFAULT_ACTIONS,
        ambient: AmbientLevels | None = None,
    ):
        if (
            not isinstance(thresholds, (tuple, list))
            or len(thresholds) != 2
            or not all(is_int(v) for v in thresholds)
        ):
            raise ConfigError(
                f"discretizer thresholds: {short_repr(thresholds)} is not a pair of "
                "integers (medium, close)."
            )
        medium, close = thresholds
        if not 0 < medium < close <= SENSOR_MAX:
            raise ConfigError(
                f"discretizer thresholds: medium {medium} and close {close} must "
                f"satisfy 0 < medium < close <= {SENSOR_MAX}."
            )
        if not isinstance(actions, ActionSet):
            raise ConfigError(f"discretizer actions: {short_repr(actions)} is not an ActionSet.")
        if ambient is not None and not isinstance(ambient, AmbientLevels):
            raise ConfigError(f"discretizer ambient: {short_repr(ambient)} is not AmbientLevels.")
        self.medium = int(medium)
        self.close = int(close)
        self.actions = actions
        self.ambient = ambient

    @property
    def readings(self) -> tuple[str, ...]:
        """The loop's readings besides ``N`` these symbols need: ``("O",)``
        with an ambient part, else none."""
        return ("O",) if self.ambient is not None else ()

    def with_thresholds(self, thresholds: tuple[int, int]) -> Discretizer:
        """The same symbols at other proximity thresholds ``(medium, close)``
        (the training's threshold search); the ambient part is kept."""
        return Discretizer(thresholds, self.actions, self.ambient)

    def fitted_to(self, stages: Iterable[Stage]) -> Discretizer:
        """The ambient thresholds chosen from the demonstrations ``stages``
        (:meth:`AmbientLevels.fitted_to`); itself without an ambient part."""
        if self.ambient is None:
            return self
        readings = [s.ambient for s in stages if s.ambient is not None]
        return Discretizer(self.thresholds, self.actions, self.ambient.fitted_to(readings))

    @property
    def thresholds(self) -> tuple[int, int]:
        return (self.medium, self.close)

    def threshold_distances_mm(self) -> tuple[float, float]:
        """What the thresholds mean on the response curve: (medium, close), mm."""
        return (distance_mm(self.medium), distance_mm(self.close))

    def level(self, value: int) -> int:
        """0 far, 1 medium, 2 close for one raw proximity value."""
        if not is_int(value) or not 0 <= value <= SENSOR_MAX:
            raise DiscretizationError(
                f"proximity value {value!r} is not an integer in 0..{SENSOR_MAX}."
            )
        return CLOSE if value >= self.close else MEDIUM if value >= self.medium else FAR

    def observation(self, proximity: Sequence[int]) -> str:
        """``"y:dddddddd"`` for the eight raw proximity values."""
        if isinstance(proximity, (str, bytes)) or len(proximity) != SENSOR_COUNT:
            raise DiscretizationError(
                f"proximity {short_repr(proximity)} does not have {SENSOR_COUNT} values."
            )
        return OBSERVATION_PREFIX + "".join(str(self.level(v)) for v in proximity)

    def action(self, pair: tuple[int, int]) -> str:
        """``"u:L,R"``; an action not in the set is a :class:`DiscretizationError`."""
        return self.actions.symbol(pair)

    def ambient_digits(self, ambient: Sequence[int] | None) -> str:
        """The ambient part of an observation symbol ("" without one)."""
        if self.ambient is None:
            return ""
        if (
            ambient is None
            or isinstance(ambient, (str, bytes))
            or len(ambient) != SENSOR_COUNT
            or not all(is_int(v) and 0 <= v <= SENSOR_MAX for v in ambient)
        ):
            raise DiscretizationError(
                f"ambient {short_repr(ambient)} is not {SENSOR_COUNT} integers in "
                f"0..{SENSOR_MAX} (these observations need the ambient light, O)."
            )
        return self.ambient.digits(ambient)

    def stage_events(self, stage: Stage) -> tuple[str, str]:
        """The stage's (u_k, y_k) symbols."""
        try:
            observation = self.observation(stage.proximity) + self.ambient_digits(stage.ambient)
            return self.action(stage.action), observation
        except DiscretizationError as error:
            raise DiscretizationError(f"stage k={stage.k}: {error}") from None

    def events(self, stages: Iterable[Stage]) -> list[str]:
        """(u_1, y_1, u_2, y_2, ...) for the stages, in order."""
        sequence: list[str] = []
        for stage in stages:
            sequence.extend(self.stage_events(stage))
        return sequence

    # -- settings -----------------------------------------------------------

    def settings(self) -> dict[str, Any]:
        """JSON-able, versioned settings: saved in recordings and models."""
        settings: dict[str, Any] = {
            "format": SETTINGS_FORMAT,
            "version": SETTINGS_VERSION,
            "thresholds": {"medium": self.medium, "close": self.close},
            "actions": self.actions.to_dict()["pairs"],
        }
        if self.ambient is not None:  # absent, not null, without: ltu's files as they were
            settings["ambient"] = self.ambient.to_dict()
        return settings

    @classmethod
    def from_settings(cls, settings: Any) -> Discretizer:
        """Rebuild from :meth:`settings`; :class:`ConfigError` says what is wrong."""
        if not isinstance(settings, Mapping):
            raise ConfigError(f"discretizer settings: {short_repr(settings)} is not a dict.")
        expected = {"format", "version", "thresholds", "actions"}
        if "ambient" in settings:
            expected.add("ambient")
        if set(settings) != expected:
            missing = sorted(expected - set(settings))
            extra = sorted(set(settings) - expected, key=str)
            raise ConfigError(
                "discretizer settings: "
                + "; ".join(
                    part
                    for part in (
                        missing and f"missing {', '.join(missing)}",
                        extra and f"unknown {', '.join(_printable(k) for k in extra)}",
                    )
                    if part
                )
                + "."
            )
        if settings["format"] != SETTINGS_FORMAT:
            raise ConfigError(
                f"discretizer settings: format is {short_repr(settings['format'])}, "
                f"expected {SETTINGS_FORMAT!r}."
            )
        if not is_int(settings["version"]) or settings["version"] != SETTINGS_VERSION:
            raise ConfigError(
                f"discretizer settings: version {short_repr(settings['version'])} "
                f"is not supported (this program reads version {SETTINGS_VERSION})."
            )
        thresholds = settings["thresholds"]
        if not isinstance(thresholds, Mapping) or set(thresholds) != {"medium", "close"}:
            raise ConfigError(
                f"discretizer settings: thresholds {short_repr(thresholds)} is not "
                "{'medium': int, 'close': int}."
            )
        if not isinstance(settings["actions"], list):
            raise ConfigError(
                f"discretizer settings: actions {short_repr(settings['actions'])} "
                "is not a list of [left, right] pairs."
            )
        ambient = AmbientLevels.from_dict(settings["ambient"]) if "ambient" in settings else None
        return cls(
            (thresholds["medium"], thresholds["close"]), ActionSet(settings["actions"]), ambient
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Discretizer):
            return NotImplemented
        return (
            self.thresholds == other.thresholds
            and self.actions == other.actions
            and self.ambient == other.ambient
        )

    def __hash__(self) -> int:
        return hash((self.thresholds, self.actions, self.ambient))

    def __repr__(self) -> str:
        extra = f", ambient={self.ambient!r}" if self.ambient is not None else ""
        return f"Discretizer(thresholds={self.thresholds!r}, actions={self.actions!r}{extra})"

    def check_compatible(self, other: Discretizer, other_name: str = "the other") -> None:
        """Raise :class:`ConfigError` naming what differs, if ``other`` would
        give different symbols for the same stages."""
        if not isinstance(other, Discretizer):
            raise ConfigError(f"{other_name} has no discretizer settings to compare.")
        if self.thresholds != other.thresholds:
            raise ConfigError(
                f"{other_name} was discretized with other proximity thresholds: medium "
                f"{other.medium}, close {other.close} there against medium {self.medium}, "
                f"close {self.close} here."
            )
        if self.ambient != other.ambient:

            def said(a: AmbientLevels | None) -> str:
                return "none" if a is None else f"{a.to_dict()}"

            raise ConfigError(
                f"{other_name} was discretized with another ambient-light part: "
                f"{said(other.ambient)} there against {said(self.ambient)} here."
            )
        if self.actions != other.actions:
            only_here = sorted(set(self.actions) - set(other.actions))
            only_there = sorted(set(other.actions) - set(self.actions))
            raise ConfigError(
                f"{other_name} uses another action set: "
                f"{[list(p) for p in only_there] or 'nothing'} only there, "
                f"{[list(p) for p in only_here] or 'nothing'} only here."
            )


def is_action(symbol: object) -> TypeGuard[str]:
    """Whether ``symbol`` has the form of an action symbol ``"u:L,R"``."""
    return isinstance(symbol, str) and bool(_ACTION_RE.match(symbol))


def is_observation(symbol: object) -> bool:
    """Whether ``symbol`` has the form of an observation symbol ``"y:dddddddd"``."""
    return isinstance(symbol, str) and bool(_OBSERVATION_RE.match(symbol))


def observation_levels(symbol: str) -> tuple[int, ...]:
    """The digits of an observation symbol: the eight proximity levels (0
    far, 1 medium, 2 close), then the ambient part's if it has one (0..3)."""
    if not is_observation(symbol):
        raise DiscretizationError(
            f"{symbol!r} is not an observation symbol 'y:' + {SENSOR_COUNT} digits 0..2."
        )
    return tuple(int(c) for c in symbol[len(OBSERVATION_PREFIX) :])


__all__ = [
    "ACTION_PREFIX",
    "OBSERVATION_PREFIX",
    "FAR",
    "MEDIUM",
    "CLOSE",
    "RESPONSE_CURVE_MM",
    "proximity_value",
    "DEFAULT_MEDIUM",
    "DEFAULT_CLOSE",
    "TELEOP_KEYS",
    "DEFAULT_ACTIONS",
    "ActionSet",
    "Discretizer",
    "DiscretizationError",
    "distance_mm",
    "is_action",
    "is_observation",
    "observation_levels",
]
