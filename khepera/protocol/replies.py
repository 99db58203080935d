"""The typed replies of the Khepera II protocol (sans-I/O)."""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Callable, Sequence

from khepera.protocol.table import (
    SENSOR_MAX,
    ADC_FULL_SCALE_VOLTS,
)


# --- typed replies ---------------------------------------------------------


@dataclass(frozen=True)
class Ack:
    """A setter's bare acknowledgement (``d`` for ``D``); ``letter`` is the
    upper-case command letter acknowledged."""

    letter: str


@dataclass(frozen=True)
class Versions:
    """``B``: software versions, as the robot prints them (e.g. "5.02")."""

    bios: str
    protocol: str


@dataclass(frozen=True)
class Speed:
    """``E``: measured wheel speeds, pulses per 10 ms (1 unit ~ 8 mm/s)."""

    left: int
    right: int


@dataclass(frozen=True)
class Position:
    """``H``: the wheel position counters, encoder pulses (~12 per mm)."""

    left: int
    right: int


@dataclass(frozen=True)
class Proximity:
    """``N``: the eight IR proximity values, 0..1023, higher = closer.
    Sensor order 0..7: left, front-left, front, front, front-right, right,
    back, back."""

    values: tuple[int, ...]


@dataclass(frozen=True)
class Ambient:
    """``O``: the eight ambient-light values, 0..1023, lower = brighter
    (about 500 in the dark)."""

    values: tuple[int, ...]


@dataclass(frozen=True)
class MotionStatus:
    """``K``: the motion controller of each wheel.

    ``on_target_*``: the position-mode target is reached; ``mode_*``:
    0 speed mode, 1 position mode; ``error_*``: position error, pulses.
    """

    on_target_left: bool
    mode_left: int
    error_left: int
    on_target_right: bool
    mode_right: int
    error_right: int


@dataclass(frozen=True)
class AdcValue:
    """``I``: one 10-bit A/D reading, counts 0..1023."""

    value: int

    @property
    def volts(self) -> float:
        """The reading in volts (0..4.096 V full scale)."""
        return self.value * ADC_FULL_SCALE_VOLTS / (SENSOR_MAX + 1)


@dataclass(frozen=True)
class BusByte:
    """``R``: one byte read from the extension bus, 0..255."""

    value: int


@dataclass(frozen=True)
class TurretReply:
    """``T``: a turret's answer: its id, the lower-case letter of the turret
    command, and the integer values that followed."""

    turret: int
    letter: str
    values: tuple[int, ...] = ()


Reply = (
    Ack
    | Versions
    | Speed
    | Position
    | Proximity
    | Ambient
    | MotionStatus
    | AdcValue
    | BusByte
    | TurretReply
)

# How the integer fields of each reading become its typed value.
_READING_TYPES: dict[str, Callable[[Sequence[int]], Reply]] = {
    "E": lambda v: Speed(*v),
    "H": lambda v: Position(*v),
    "I": lambda v: AdcValue(v[0]),
    "K": lambda v: MotionStatus(bool(v[0]), v[1], v[2], bool(v[3]), v[4], v[5]),
    "N": lambda v: Proximity(tuple(v)),
    "O": lambda v: Ambient(tuple(v)),
    "R": lambda v: BusByte(v[0]),
}


def _reading_fields(reply: Reply) -> tuple[str, tuple[int, ...]]:
    """The command letter and integer fields of a reading (for encoding)."""
    if isinstance(reply, Speed):
        return "E", (reply.left, reply.right)
    if isinstance(reply, Position):
        return "H", (reply.left, reply.right)
    if isinstance(reply, AdcValue):
        return "I", (reply.value,)
    if isinstance(reply, MotionStatus):
        return "K", (
            int(reply.on_target_left),
            reply.mode_left,
            reply.error_left,
            int(reply.on_target_right),
            reply.mode_right,
            reply.error_right,
        )
    if isinstance(reply, Proximity):
        return "N", tuple(reply.values)
    if isinstance(reply, Ambient):
        return "O", tuple(reply.values)
    if isinstance(reply, BusByte):
        return "R", (reply.value,)
    raise TypeError(f"not a reading reply: {reply!r}")
