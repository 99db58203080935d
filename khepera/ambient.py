"""The ambient-light part of an observation (sans-I/O): which side of the
robot is brightest, and how bright.

The eight sensors read ambient light with ``O`` (0..1023, lower = brighter;
the Khepera II reads about 500 in the dark and down to about 50 in bright
light, docs/simulator.md). They are taken in groups (default: left 0-1,
front 2-3, right 4-5, back 6-7); a group's reading is the mean of its
sensors'. The brightest group (the lowest reading; ties: the first) gets a
digit of 1 ("lit", reading below ``lit``) or 2 ("bright", below
``bright``); every other group, and the brightest one when it reads ``lit``
or more (nothing to tell the sides apart by), gets 0. So an ambient part of
four groups adds four digits 0..2 to the observation symbol, at most one of
them not 0: 1 + 4 * 2 = 9 values.

The thresholds are chosen from the demonstrations (:meth:`AmbientLevels.fitted_to`):
``lit`` the :data:`LIT_QUANTILE` and ``bright`` the :data:`BRIGHT_QUANTILE`
of the brightest group's reading over their stages, so "lit" is almost
everywhere the robot was shown (the side the light comes from is told
apart), and "bright" the brightest quarter of it (a push that has
got near the lamp reads bright, one that starts far from it lit). Before a fit (a recording
made before any demonstration exists) the provisional thresholds are from
the sensor's documented range: :data:`PROVISIONAL_LIT` and
:data:`PROVISIONAL_BRIGHT`.

With ``code="side"`` (the lamp task's, docs/tasks.md) the part is two
digits instead: the brightest group's level (0 dark, 1 lit, 2 bright, as
above, and 3 "glare" below a third threshold ``glare``) and which way the light is, from the four groups taken as left,
front, right, back: 1 when the left group reads brighter than the right one
by more than :data:`SIDE_MARGIN` of the dimmer reading, 2 the other way
round, else 0 when the front reads brighter than the back (the light is
ahead) and 3 when not (behind); 0 when the level is dark (nothing to tell
the sides apart by). The left and right groups hold the 45 and 90 deg
sensors, whose reading changes fastest with the light's bearing near
straight ahead (the slope of the cosine at 45 deg), where the front pair's
(at 0 deg) does not change at all: "which way to turn" is read there. So
``21`` is "bright, to the left", ``10`` "lit, straight ahead". 1 + 3 * 4 = 13
values.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from khepera.errors import ConfigError
from khepera.protocol import SENSOR_COUNT, SENSOR_MAX

#: Left (90 and 45 deg), front (two at 0 deg), right, back: Khepera II sensor order.
DEFAULT_GROUPS: tuple[tuple[int, ...], ...] = ((0, 1), (2, 3), (4, 5), (6, 7))
#: Ambient level digits (GLARE: the side code's only).
DARK, LIT, BRIGHT, GLARE = 0, 1, 2, 3
#: The sensor's documented range: about 500 in the dark (5 % noise, so 475
#: is "some light") and down to about 50 in bright light (275: half way).
PROVISIONAL_LIT = 475
PROVISIONAL_BRIGHT = 275
#: Quantiles of the brightest group's reading over the demonstrations.
LIT_QUANTILE = 0.95
BRIGHT_QUANTILE = 0.25
#: The side code's ``bright`` quantile: "bright" is the lamp's last 250 mm,
#: where a push ends, waits and backs away; "lit" where it starts, or where
#: a cylinder lost on the way is (docs/tasks.md, lamp).
SIDE_BRIGHT_QUANTILE = 0.4
#: The side code's ``glare`` quantile: "glare" is where the person stops
#: pushing, under the lamp (docs/tasks.md, lamp).
SIDE_GLARE_QUANTILE = 0.15
#: The ambient codes: one digit per group (the brightest's level), or the
#: level and the side the light is on (module docstring).
CODES = ("brightest", "side")
#: Left and right differ when one reads this fraction less than the other:
#: the +-5 % uniform noise per sensor (docs/simulator.md) makes the
#: difference of two 2-sensor means scatter by 0.05 * sqrt(1/3) = 2.9 % of
#: the reading (one standard deviation), so a difference of 3 % is the
#: light's, not the noise's, about five times in six.
SIDE_MARGIN = 0.03
#: The side digits.
AHEAD, LEFT, RIGHT, BEHIND = 0, 1, 2, 3


def _quantile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile of ``values`` (linear between order statistics)."""
    ordered = sorted(values)
    position = q * (len(ordered) - 1)
    low = math.floor(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (position - low) * (ordered[high] - ordered[low])


@dataclass(frozen=True)
class AmbientLevels:
    """How the ambient readings become digits: ``groups`` of sensor indices,
    thresholds ``lit`` > ``bright`` on a group's mean reading (0..1023)."""

    groups: tuple[tuple[int, ...], ...] = DEFAULT_GROUPS
    lit: int = PROVISIONAL_LIT
    bright: int = PROVISIONAL_BRIGHT
    code: str = "brightest"
    glare: int = 0

    def __post_init__(self) -> None:
        groups = self.groups
        if self.code not in CODES:
            raise ConfigError(f"ambient code: {self.code!r} is not one of {', '.join(CODES)}.")
        if self.code == "side" and (not isinstance(groups, tuple) or len(groups) != 4):
            raise ConfigError(
                f"ambient code side: needs four groups (left, front, right, back), not {groups!r}."
            )
        if (
            not isinstance(groups, tuple)
            or not 1 <= len(groups) <= SENSOR_COUNT
            or not all(isinstance(g, tuple) and g for g in groups)
        ):
            raise ConfigError(
                f"ambient groups: {groups!r} is not 1..{SENSOR_COUNT} non-empty groups of sensors."
            )
        flat = [s for g in groups for s in g]
        if not all(_is_int(s) and 0 <= s < SENSOR_COUNT for s in flat) or len(set(flat)) != len(
            flat
        ):
            raise ConfigError(
                f"ambient groups: {groups!r} must name sensors 0..{SENSOR_COUNT - 1}, each once."
            )
        if not (_is_int(self.lit) and _is_int(self.bright)):
            raise ConfigError(
                f"ambient thresholds: lit {self.lit!r} and bright {self.bright!r} are not integers."
            )
        if not (_is_int(self.glare) and 0 <= self.glare < self.bright):
            raise ConfigError(
                f"ambient thresholds: glare {self.glare!r} must be an integer 0 <= glare < "
                f"bright {self.bright} (0: no glare level)."
            )
        if self.glare and self.code != "side":
            raise ConfigError("ambient thresholds: only the side code has a glare level.")
        if not 0 < self.bright < self.lit <= SENSOR_MAX:
            raise ConfigError(
                f"ambient thresholds: bright {self.bright} and lit {self.lit} must satisfy "
                f"0 < bright < lit <= {SENSOR_MAX} (lower readings are brighter)."
            )

    def brightest(self, ambient: Sequence[int]) -> tuple[int, float]:
        """(index of the brightest group, its mean reading)."""
        means = [sum(ambient[s] for s in g) / len(g) for g in self.groups]
        best = min(range(len(means)), key=lambda i: (means[i], i))
        return best, means[best]

    def digits(self, ambient: Sequence[int]) -> str:
        """One digit per group, or the level and the side (module docstring)."""
        best, reading = self.brightest(ambient)
        level = BRIGHT if reading < self.bright else LIT if reading < self.lit else DARK
        if reading < self.glare:
            level = GLARE
        if self.code == "side":
            return f"{level}{self._side(ambient) if level != DARK else AHEAD}"
        return "".join(str(level) if i == best else str(DARK) for i in range(len(self.groups)))

    def _side(self, ambient: Sequence[int]) -> int:
        """Which way the light is: :data:`LEFT`, :data:`RIGHT`, :data:`AHEAD`
        or :data:`BEHIND` (module docstring)."""
        left, front, right, back = (sum(ambient[s] for s in g) / len(g) for g in self.groups)
        if left < right * (1.0 - SIDE_MARGIN):
            return LEFT
        if right < left * (1.0 - SIDE_MARGIN):
            return RIGHT
        return AHEAD if front <= back else BEHIND

    def fitted_to(self, readings: Iterable[Sequence[int]]) -> AmbientLevels:
        """The same groups with thresholds chosen from the demonstrations'
        ambient ``readings`` (module docstring); unchanged with none, or
        when the quantiles coincide (no light shown)."""
        values = [self.brightest(r)[1] for r in readings]
        if not values:
            return self
        # The side code keeps ``lit`` where light is told from the dark
        # through the noise (PROVISIONAL_LIT): the side is read wherever the
        # lamp can be seen, however much of the demonstrations is near it.
        lit = (
            self.lit
            if self.code == "side"
            else min(round(_quantile(values, LIT_QUANTILE)), SENSOR_MAX)
        )
        bright = round(
            _quantile(values, SIDE_BRIGHT_QUANTILE if self.code == "side" else BRIGHT_QUANTILE)
        )
        if not 0 < bright < lit:
            return self
        glare = 0
        if self.code == "side":
            glare = min(round(_quantile(values, SIDE_GLARE_QUANTILE)), bright - 1)
        return AmbientLevels(self.groups, lit, bright, self.code, max(glare, 0))

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "groups": [list(g) for g in self.groups],
            "lit": self.lit,
            "bright": self.bright,
        }
        if self.code != "brightest":  # the first code's settings stay as they were
            data["code"] = self.code
            data["glare"] = self.glare
        return data

    @classmethod
    def from_dict(cls, data: Any) -> AmbientLevels:
        """Rebuild from :meth:`to_dict`; :class:`ConfigError` says what is wrong."""
        if not isinstance(data, Mapping) or set(data) - {"code", "glare"} != {
            "groups",
            "lit",
            "bright",
        }:
            raise ConfigError(
                f"discretizer settings: ambient {data!r:.60} is not "
                "{'groups': [[sensor, ...], ...], 'lit': int, 'bright': int[, 'code': str]}."
            )
        groups = data["groups"]
        if not isinstance(groups, list) or not all(isinstance(g, list) for g in groups):
            raise ConfigError(
                f"discretizer settings: ambient groups {groups!r:.60} is not a list of lists."
            )
        code = data.get("code", "brightest")
        if not isinstance(code, str):
            raise ConfigError(f"discretizer settings: ambient code {code!r:.40} is not a string.")
        return cls(
            tuple(tuple(g) for g in groups), data["lit"], data["bright"], code, data.get("glare", 0)
        )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
