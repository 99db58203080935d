"""The frame codec of the CAN layout (docs/canbus.md): stages to frames and
frames to typed parts, pure (no bus, no clock, no thread).

:class:`FrameLayout` is what both ends agree on; :func:`encode_stage` turns
a stage into :class:`Frame` records in sending order; :func:`decode_frame`
turns one frame back into a :class:`HeaderPart`, :class:`ProximityPart` or
:class:`LambdaPart`, or raises :class:`FrameError` saying how it is counted.
The frame layout itself is in the package's docstring (:mod:`khepera.canbus`).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING

from khepera.errors import ConfigError

# The robot's ranges: 8 sensors of 0..1023, speeds within +-127 (which an i8 holds).
from khepera.protocol import SENSOR_COUNT, SENSOR_MAX, SPEED_MAX
from khepera.stage import Stage

if TYPE_CHECKING:
    import can

#: Default base identifier: offsets +0..+6 stay well inside 11 bits.
DEFAULT_BASE = 0x180
STANDARD_ID_MAX = 0x7FF
#: The marks byte has one bit per skill.
MAX_SKILLS = 8
COUNTER_MODULUS = 1 << 16
TIME_MODULUS_MS = 1 << 24
LAMBDA_SCALE = 65535

HEADER, PROXIMITY_LOW, PROXIMITY_HIGH, LAMBDA_FIRST = 0, 1, 2, 3
CLASSIC_LENGTH = 8
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)

_HEADER = struct.Struct("<HbbB3s")
_COUNTER = struct.Struct("<H")
_LAMBDA_HEAD = struct.Struct("<HBB")


class FrameError(ValueError):
    """A frame that is not a valid part of a stage.

    ``kind`` says how it is counted: ``"foreign"`` (an identifier outside the
    layout: another node's traffic), ``"unexpected"`` (ours by identifier but
    not in this configuration: FD vs classic, remote, extended, another skill
    count) or ``"malformed"`` (ours, but its bytes are wrong).
    """

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


# -- the layout ---------------------------------------------------------------


@dataclass(frozen=True)
class FrameLayout:
    """What both ends of the bus agree on.

    ``base``: the header's 11-bit identifier; ``skills``: the skill names in
    bus order (bit/slot i is ``skills[i]``); ``fd``: CAN FD frames.
    """

    base: int = DEFAULT_BASE
    skills: tuple[str, ...] = ()
    fd: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "skills", tuple(self.skills))
        if len(self.skills) > MAX_SKILLS:
            raise ConfigError(
                f"the CAN layout carries at most {MAX_SKILLS} skills (one bit "
                f"each in the marks byte), not {len(self.skills)}."
            )
        if len(set(self.skills)) != len(self.skills):
            raise ConfigError(
                f"the CAN layout's skills {', '.join(self.skills)} name a skill twice."
            )
        if not isinstance(self.base, int) or isinstance(self.base, bool):
            raise ConfigError(f"the CAN base identifier must be an integer, not {self.base!r}.")
        top = self.base + self.last_offset
        if self.base < 0 or top > STANDARD_ID_MAX:
            raise ConfigError(
                f"the CAN base identifier 0x{self.base:X} puts identifiers "
                f"up to 0x{top:X} on the bus, but 11-bit identifiers end at "
                f"0x{STANDARD_ID_MAX:X}."
            )

    @property
    def lambda_frames(self) -> int:
        """Lambda frames per stage when lambdas are published."""
        if not self.skills:
            return 0
        return 1 if self.fd else math.ceil(len(self.skills) / 2)

    @property
    def last_offset(self) -> int:
        """The highest offset the layout may use (every possible lambda frame)."""
        most = 1 if self.fd else math.ceil(MAX_SKILLS / 2)
        return LAMBDA_FIRST + most - 1

    def identifiers(self) -> range:
        """Every identifier the layout claims (others are foreign traffic)."""
        return range(self.base, self.base + self.last_offset + 1)


@dataclass(frozen=True)
class Frame:
    """One CAN frame, without a bus: 11-bit ``arbitration_id``, ``data``
    (0..8 bytes classic, up to 64 FD), and the flags that matter here."""

    arbitration_id: int
    data: bytes
    is_fd: bool = False
    is_extended_id: bool = False
    is_remote_frame: bool = False
    is_error_frame: bool = False

    @classmethod
    def from_message(cls, message: can.Message) -> Frame:
        """A frame from a ``can.Message``."""
        return cls(
            int(message.arbitration_id),
            bytes(message.data),
            bool(message.is_fd),
            bool(message.is_extended_id),
            bool(message.is_remote_frame),
            bool(message.is_error_frame),
        )

    def to_message(self, timestamp: float = 0.0) -> can.Message:
        """The ``can.Message`` of this frame (imports python-can)."""
        can_ = _import_can()
        message: can.Message = can_.Message(
            timestamp=timestamp,
            arbitration_id=self.arbitration_id,
            data=self.data,
            is_fd=self.is_fd,
            bitrate_switch=self.is_fd,
            is_extended_id=self.is_extended_id,
            is_remote_frame=self.is_remote_frame,
            is_error_frame=self.is_error_frame,
        )
        return message


# -- encoding -------------------------------------------------------------------


def _pack_lanes(values: Sequence[int]) -> bytes:
    packed = 0
    for i, value in enumerate(values):
        packed |= value << (12 * i)
    return packed.to_bytes(len(values) * 12 // 8, "little")


def _unpack_lanes(data: bytes, count: int) -> tuple[int, ...]:
    packed = int.from_bytes(data, "little")
    return tuple((packed >> (12 * i)) & 0xFFF for i in range(count))


def _fd_length(length: int) -> int:
    return next(size for size in FD_LENGTHS if size >= length)


def _check_int(name: str, value: object, low: int, high: int, stage: Stage) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(
            f"stage k={stage.k}: {name} {value!r} cannot go on the CAN bus "
            f"(it must be an integer {low}..{high})."
        )
    return value


def winner_index(values: Sequence[float]) -> int:
    """Index of the largest value, the first on ties."""
    return max(range(len(values)), key=lambda i: (values[i], -i))


def encode_lambdas(counter: int, lambdas: Mapping[str, float], layout: FrameLayout) -> list[Frame]:
    """The lambda frames of one stage: ``lambdas`` maps every skill of the
    layout to a value in 0..1."""
    skills = layout.skills
    if set(lambdas) != set(skills):
        raise ConfigError(
            f"the lambdas name skills {', '.join(sorted(lambdas))} but the CAN "
            f"layout carries {', '.join(skills) or 'none'}."
        )
    values = []
    for skill in skills:
        value = lambdas[skill]
        if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= 1.0):
            raise ConfigError(f"lambda of {skill!r} is {value!r}: only 0..1 goes on the CAN bus.")
        values.append(round(float(value) * LAMBDA_SCALE))
    winner = winner_index(values)
    head = _LAMBDA_HEAD.pack(counter, winner, len(skills))
    if layout.fd:
        body = head + struct.pack(f"<{len(values)}H", *values)
        body += bytes(_fd_length(len(body)) - len(body))
        return [Frame(layout.base + LAMBDA_FIRST, body, is_fd=True)]
    frames = []
    for j in range(layout.lambda_frames):
        pair = values[2 * j : 2 * j + 2] + [0] * (2 - len(values[2 * j : 2 * j + 2]))
        frames.append(Frame(layout.base + LAMBDA_FIRST + j, head + struct.pack("<2H", *pair)))
    return frames


def encode_stage(
    stage: Stage, layout: FrameLayout, lambdas: Mapping[str, float] | None = None
) -> list[Frame]:
    """The frames of one stage, in sending order: proximity, lambdas (when
    given), header last (it commits the stage).

    Raises ConfigError for a value the layout cannot carry (a speed beyond
    +-127, a proximity value beyond 0..1023, a mark not among the skills, a
    negative time): no wrong number goes on the bus.
    """
    k = _check_int("k", stage.k, 0, 2**63, stage)
    counter = k % COUNTER_MODULUS
    left = _check_int("left speed", stage.action[0], -SPEED_MAX, SPEED_MAX, stage)
    right = _check_int("right speed", stage.action[1], -SPEED_MAX, SPEED_MAX, stage)
    if len(stage.proximity) != SENSOR_COUNT:
        raise ConfigError(
            f"stage k={stage.k}: {len(stage.proximity)} proximity values, the "
            f"CAN layout carries {SENSOR_COUNT}."
        )
    proximity = [
        _check_int(f"proximity {i}", v, 0, SENSOR_MAX, stage) for i, v in enumerate(stage.proximity)
    ]
    marks = 0
    for mark in stage.marks:
        if mark not in layout.skills:
            raise ConfigError(
                f"stage k={stage.k} marks {mark!r}, which is not among the CAN "
                f"layout's skills ({', '.join(layout.skills) or 'none'})."
            )
        marks |= 1 << layout.skills.index(mark)
    if not (isinstance(stage.t, (int, float)) and math.isfinite(stage.t) and stage.t >= 0):
        raise ConfigError(
            f"stage k={stage.k}: time {stage.t!r} s cannot go on the CAN bus "
            f"(it must be a finite number >= 0)."
        )
    t_ms = round(stage.t * 1000) % TIME_MODULUS_MS
    counter_bytes = _COUNTER.pack(counter)
    if layout.fd:
        frames = [
            Frame(
                layout.base + PROXIMITY_LOW,
                counter_bytes + _pack_lanes(proximity) + bytes(2),
                is_fd=True,
            )
        ]
    else:
        frames = [
            Frame(layout.base + PROXIMITY_LOW, counter_bytes + _pack_lanes(proximity[:4])),
            Frame(layout.base + PROXIMITY_HIGH, counter_bytes + _pack_lanes(proximity[4:])),
        ]
    if lambdas is not None:
        frames += encode_lambdas(counter, lambdas, layout)
    header = _HEADER.pack(counter, left, right, marks, t_ms.to_bytes(3, "little"))
    frames.append(Frame(layout.base + HEADER, header, is_fd=layout.fd))
    return frames


# -- decoding -------------------------------------------------------------------


@dataclass(frozen=True)
class HeaderPart:
    counter: int
    action: tuple[int, int]
    marks: frozenset[str]
    t_ms: int  # mod 2**24


@dataclass(frozen=True)
class ProximityPart:
    counter: int
    first: int  # index of the first sensor in ``values``
    values: tuple[int, ...]


@dataclass(frozen=True)
class LambdaPart:
    counter: int
    index: int  # lambda frame index j
    winner: int
    values: tuple[int, ...]  # raw u16 of skills 2j, 2j+1 (classic) or all (FD)


Part = HeaderPart | ProximityPart | LambdaPart


def _expect_length(frame: Frame, length: int, what: str) -> None:
    if len(frame.data) != length:
        raise FrameError(
            "malformed",
            f"{what} frame 0x{frame.arbitration_id:03X} has {len(frame.data)} bytes, not {length}",
        )


def _lanes(frame: Frame, data: bytes, count: int) -> tuple[int, ...]:
    values = _unpack_lanes(data, count)
    if max(values) > SENSOR_MAX:
        raise FrameError(
            "malformed",
            f"proximity frame 0x{frame.arbitration_id:03X} has a "
            f"value {max(values)} above {SENSOR_MAX}",
        )
    return values


def decode_frame(frame: Frame, layout: FrameLayout) -> Part:
    """One frame as a typed part of a stage; raises :class:`FrameError` (with
    its ``kind``) for anything else. Pure: no state, no bus."""
    if frame.is_error_frame:
        raise FrameError("unexpected", "an error frame")
    offset = frame.arbitration_id - layout.base
    if frame.is_extended_id or not 0 <= offset <= layout.last_offset:
        raise FrameError("foreign", f"identifier 0x{frame.arbitration_id:X} is not in the layout")
    if frame.is_remote_frame:
        raise FrameError("unexpected", f"a remote frame 0x{frame.arbitration_id:03X}")
    if frame.is_fd != layout.fd:
        raise FrameError(
            "unexpected",
            f"{'an FD' if frame.is_fd else 'a classic'} frame "
            f"0x{frame.arbitration_id:03X} on a "
            f"{'FD' if layout.fd else 'classic'} layout",
        )
    data = frame.data
    if offset == HEADER:
        _expect_length(frame, CLASSIC_LENGTH, "header")
        counter, left, right, marks, t_bytes = _HEADER.unpack(data)
        if marks >> len(layout.skills):
            raise FrameError(
                "malformed",
                f"header 0x{frame.arbitration_id:03X} marks bits "
                f"0x{marks:02X} beyond the {len(layout.skills)} "
                f"skills",
            )
        if not (-SPEED_MAX <= left <= SPEED_MAX and -SPEED_MAX <= right <= SPEED_MAX):
            raise FrameError(
                "malformed",
                f"header 0x{frame.arbitration_id:03X} has speed "
                f"({left}, {right}) beyond +-{SPEED_MAX}",
            )
        named = frozenset(s for i, s in enumerate(layout.skills) if marks >> i & 1)
        return HeaderPart(counter, (left, right), named, int.from_bytes(t_bytes, "little"))
    if offset in (PROXIMITY_LOW, PROXIMITY_HIGH):
        if layout.fd:
            if offset == PROXIMITY_HIGH:
                raise FrameError(
                    "unexpected", f"frame 0x{frame.arbitration_id:03X} is unused with CAN FD"
                )
            _expect_length(frame, 16, "proximity")
            if any(data[14:]):
                raise FrameError("malformed", "proximity FD frame padding is not zero")
            return ProximityPart(_COUNTER.unpack_from(data)[0], 0, _lanes(frame, data[2:14], 8))
        _expect_length(frame, CLASSIC_LENGTH, "proximity")
        first = 0 if offset == PROXIMITY_LOW else 4
        return ProximityPart(_COUNTER.unpack_from(data)[0], first, _lanes(frame, data[2:], 4))
    index = offset - LAMBDA_FIRST
    if index >= layout.lambda_frames:
        raise FrameError(
            "unexpected",
            f"lambda frame {index} (0x{frame.arbitration_id:03X}) "
            f"is beyond the {len(layout.skills)} skills configured",
        )
    count = len(layout.skills)
    slots = count if layout.fd else 2
    length = _fd_length(4 + 2 * count) if layout.fd else CLASSIC_LENGTH
    _expect_length(frame, length, "lambda")
    counter, winner, skills_on_bus = _LAMBDA_HEAD.unpack_from(data)
    if skills_on_bus != count:
        raise FrameError(
            "unexpected",
            f"lambda frame 0x{frame.arbitration_id:03X} carries "
            f"{skills_on_bus} skills, this end is configured with "
            f"{count}",
        )
    if winner >= count:
        raise FrameError(
            "malformed",
            f"lambda frame 0x{frame.arbitration_id:03X} names winner {winner} of {count} skills",
        )
    values = struct.unpack_from(f"<{slots}H", data, 4)
    used = min(2, count - 2 * index) if not layout.fd else count
    if any(values[used:]) or any(data[4 + 2 * slots :]):
        raise FrameError(
            "malformed", f"lambda frame 0x{frame.arbitration_id:03X} has a non-zero unused slot"
        )
    return LambdaPart(counter, index, winner, tuple(values[:used]))


# -- python-can, imported only when a frame meets a bus -------------------------


def _import_can() -> ModuleType:
    try:
        import can
    except ImportError:
        raise ConfigError("the CAN bus needs python-can: pip install 'khepera-psl[can]'.") from None
    return can
