"""The symbols and keys the control code reads: stop, the push keys, the
sensors facing ahead and to the sides, and small tests on action pairs and
observation symbols. No state, no I/O."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from khepera.events import TELEOP_KEYS

if TYPE_CHECKING:
    from khepera.recording import Recording

STOP = (0, 0)
STOP_SYMBOL = "u:0,0"
#: The keys of a push: the key map's forward and forward arcs.
FORWARD_KEY, ARC_LEFT_KEY, ARC_RIGHT_KEY = TELEOP_KEYS["i"], TELEOP_KEYS["u"], TELEOP_KEYS["o"]
#: Sensors facing ahead (the Khepera II's 2 and 3, docs/khepera-protocol.md)
#: and the level that is "close" (the discretizer's third level).
FRONT_SENSORS, CLOSE_LEVEL = (2, 3), 2
#: The discretizer's second level ("medium": something seen, not yet close).
MEDIUM_LEVEL = 1
#: The sensors on either side, at 90 and 45 degrees (Khepera II: 0, 1 left; 4, 5 right).
LEFT_SIDE, RIGHT_SIDE = (0, 1), (4, 5)
#: The sensors at 45 degrees, left and right (Khepera II 1 and 4): they see
#: an object pushed ahead once it slips off to one side (the front pair,
#: 2 and 3, reads it close, often saturated, while it is anywhere in front).
SLIP_SENSORS = (1, 4)
#: Level steps (summed over the sensors) by which the observation may differ
#: from the one a stop began with and still be "unchanged": one sensor
#: flickering across a threshold with the noise is no change.
FLICKER_STEPS = 1


def is_spin(pair: tuple[int, int]) -> bool:
    """Turning on the spot: the wheels at opposite speeds."""
    return pair[0] == -pair[1] and pair[0] != 0


def is_forward(pair: tuple[int, ...]) -> bool:
    """Both wheels forward."""
    return pair[0] > 0 and pair[1] > 0


def pushing(pair: tuple[int, ...], y: str) -> bool:
    """Driving forward with something close ahead (observation symbol ``y``): a push."""
    return is_forward(pair) and any(int(y[2 + i]) >= CLOSE_LEVEL for i in FRONT_SENSORS)


def actions_of(run: Recording) -> list[tuple[int, int]]:
    """The wheel pairs of a demonstration's (a :class:`~khepera.recording.Recording`'s)
    stages, in order."""
    return [stage.action for stage in run.stages]


def pairs_of(events: Sequence[str]) -> list[tuple[str, str]]:
    """Events (u_0, y_0, u_1, y_1, ...) as their stages' (u, y) pairs."""
    return [(events[i], events[i + 1]) for i in range(0, len(events) - 1, 2)]


def pair_of(symbol: str) -> tuple[int, int]:
    """The wheel pair of an action symbol ``u:L,R``."""
    left, right = symbol[2:].split(",")
    return int(left), int(right)


def level_steps(a: str, b: str) -> int:
    """Level steps between two observation symbols, summed over the sensors."""
    if len(a) != len(b):
        return 1 << 20
    return sum(abs(int(p) - int(q)) for p, q in zip(a[2:], b[2:]))


def nearest(observation: str, known: frozenset, cache: dict) -> str:
    """The known observation nearest to ``observation``: the fewest level
    steps summed over the eight sensors (ties: the smallest symbol)."""
    found = cache.get(observation)
    if found is None:
        levels = observation[2:]
        found = min(
            known, key=lambda k: (sum(abs(int(a) - int(b)) for a, b in zip(levels, k[2:])), k)
        )
        cache[observation] = found
    return found
