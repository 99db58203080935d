"""Khepera II RS232 ASCII protocol: the command table and its codec (sans-I/O).

This module is shared by the driver (which builds commands and parses
replies) and the simulated firmware in :mod:`fakes` (which parses commands
and builds replies), so both sides agree on every letter, field count and
range. It does no I/O.

Framing: a command is one upper-case letter, then optional decimal integers
each preceded by a comma, no spaces, terminated by CR (the driver sends CR;
the firmware accepts CR, LF or CR LF). A reply is the letter in lower case,
then ``,v1,v2...``, then CR LF. A line starting with ``z,`` is a refusal.
Facts and sources: docs/protocol.md.
"""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass
from typing import cast
from collections.abc import Callable, Sequence

from khepera.errors import CommandRefused, ProtocolError, UnexpectedLine

#: Terminator the driver sends after every command.
COMMAND_TERMINATOR = b"\r"
#: Terminator of every reply line from the robot.
REPLY_TERMINATOR = b"\r\n"
#: Replies from the robot are at most ~42 characters; a "line" longer than
#: this is garbage (wrong baud rate, noise) and is discarded by the framer.
MAX_LINE_LENGTH = 200
#: Prefix of a refusal line.
REFUSAL_PREFIX = b"z,"
#: Refusal texts of the simulated firmware (the real BIOS's exact texts are
#: unconfirmed; any ``z,`` line is a refusal).
UNKNOWN_COMMAND_TEXT = "Command not found"
PROTOCOL_ERROR_TEXT = "Protocol error"

#: Bits on the wire per byte at 8N2: start + 8 data + 2 stop.
BITS_PER_BYTE = 11
#: Baud rates selectable by the robot's start mode.
BAUD_RATES = (9600, 19200, 38400, 57600, 115200)
DEFAULT_BAUD = 38400

SPEED_MAX = 127  # D: pulses per 10 ms (about 8 mm/s each)
MEASURED_SPEED_MAX = 255  # E: plausibility bound for measured speed
POSITION_TARGET_MAX = 2**23 - 2  # C: encoder pulses
COUNTER_MIN, COUNTER_MAX = -(2**31), 2**31 - 1  # G/H: 32-bit counters
PWM_MAX = 255  # P
SENSOR_MAX = 1023  # N/O/I: 10-bit A/D
PID_MAX = 32767  # A/F gains
ADC_CHANNELS = 6  # I: channels 0..5
BUS_ADDRESS_MAX = 63  # R/W extension bus
SENSOR_COUNT = 8


@dataclass(frozen=True)
class Field:
    """One integer field of a command or reply, with its inclusive range."""

    name: str
    lo: int
    hi: int
    unit: str = ""

    def accepts(self, value: int) -> bool:
        return self.lo <= value <= self.hi


@dataclass(frozen=True)
class CommandSpec:
    """One command of the protocol table.

    ``args`` are the integer arguments the host sends, ``reply`` the integer
    fields of the reply (empty for setters, which answer the bare letter).
    ``B`` (version strings) and ``T`` (turret pass-through, variable fields)
    have special reply shapes, flagged by ``reply_kind``.
    """

    letter: str
    name: str
    args: tuple[Field, ...]
    reply: tuple[Field, ...]
    doc: str
    reply_kind: str = "ints"  # "ints" | "versions" | "turret"

    @property
    def reply_letter(self) -> str:
        return self.letter.lower()

    @property
    def is_setter(self) -> bool:
        return self.reply_kind == "ints" and not self.reply


def _pid(prefix: str) -> tuple[Field, ...]:
    return tuple(Field(f"{prefix}{g}", 0, PID_MAX) for g in ("kp", "ki", "kd"))


def _eight(prefix: str) -> tuple[Field, ...]:
    return tuple(Field(f"{prefix}{i}", 0, SENSOR_MAX) for i in range(SENSOR_COUNT))


_LR_SPEED = (
    Field("left", -SPEED_MAX, SPEED_MAX, "pulses/10ms"),
    Field("right", -SPEED_MAX, SPEED_MAX, "pulses/10ms"),
)

COMMANDS: dict[str, CommandSpec] = {
    spec.letter: spec
    for spec in (
        CommandSpec(
            "A", "set_speed_pid", _pid(""), (), "speed controller PID gains; default 3800,800,100"
        ),
        CommandSpec(
            "B",
            "version",
            (),
            (),
            "BIOS and protocol versions, e.g. b,5.02,5.01",
            reply_kind="versions",
        ),
        CommandSpec(
            "C",
            "move_to",
            (
                Field("left", -POSITION_TARGET_MAX, POSITION_TARGET_MAX, "pulses"),
                Field("right", -POSITION_TARGET_MAX, POSITION_TARGET_MAX, "pulses"),
            ),
            (),
            "position to reach (position mode), encoder pulses",
        ),
        CommandSpec(
            "D", "set_speed", _LR_SPEED, (), "wheel speeds, pulses per 10 ms (1 unit ~ 8 mm/s)"
        ),
        CommandSpec(
            "E",
            "read_speed",
            (),
            (
                Field("left", -MEASURED_SPEED_MAX, MEASURED_SPEED_MAX, "pulses/10ms"),
                Field("right", -MEASURED_SPEED_MAX, MEASURED_SPEED_MAX, "pulses/10ms"),
            ),
            "instantaneous wheel speeds",
        ),
        CommandSpec(
            "F",
            "set_position_pid",
            _pid(""),
            (),
            "position controller PID gains; default 3000,20,4000",
        ),
        CommandSpec(
            "G",
            "set_position",
            (
                Field("left", COUNTER_MIN, COUNTER_MAX, "pulses"),
                Field("right", COUNTER_MIN, COUNTER_MAX, "pulses"),
            ),
            (),
            "set the 32-bit position counters",
        ),
        CommandSpec(
            "H",
            "read_position",
            (),
            (
                Field("left", COUNTER_MIN, COUNTER_MAX, "pulses"),
                Field("right", COUNTER_MIN, COUNTER_MAX, "pulses"),
            ),
            "read the position counters, ~12 pulses per mm",
        ),
        CommandSpec(
            "I",
            "read_adc",
            (Field("channel", 0, ADC_CHANNELS - 1),),
            (Field("value", 0, SENSOR_MAX),),
            "10-bit A/D converter, 0..4.096 V",
        ),
        CommandSpec(
            "J",
            "set_profile",
            (
                Field("max_speed_left", 0, SPEED_MAX, "pulses/10ms"),
                Field("acceleration_left", 0, 255, "pulses/256/10ms^2"),
                Field("max_speed_right", 0, SPEED_MAX, "pulses/10ms"),
                Field("acceleration_right", 0, 255, "pulses/256/10ms^2"),
            ),
            (),
            "speed profile of position mode; default 20,64,20,64",
        ),
        CommandSpec(
            "K",
            "motion_status",
            (),
            (
                Field("on_target_left", 0, 1),
                Field("mode_left", 0, 1),
                Field("error_left", COUNTER_MIN, COUNTER_MAX, "pulses"),
                Field("on_target_right", 0, 1),
                Field("mode_right", 0, 1),
                Field("error_right", COUNTER_MIN, COUNTER_MAX, "pulses"),
            ),
            "motion controller status; mode 0 = speed, 1 = position",
        ),
        CommandSpec(
            "L",
            "set_led",
            (Field("led", 0, 1), Field("action", 0, 2)),
            (),
            "LED 0 or 1; action 0 off, 1 on, 2 toggle",
        ),
        CommandSpec(
            "N",
            "read_proximity",
            (),
            _eight("ir"),
            "eight IR proximity values, 0..1023, higher = closer",
        ),
        CommandSpec(
            "O",
            "read_ambient",
            (),
            _eight("ambient"),
            "eight ambient light values, 0..1023, lower = brighter, ~500 dark",
        ),
        CommandSpec(
            "P",
            "set_pwm",
            (Field("left", -PWM_MAX, PWM_MAX), Field("right", -PWM_MAX, PWM_MAX)),
            (),
            "direct motor PWM",
        ),
        CommandSpec(
            "R",
            "read_bus",
            (Field("address", 0, BUS_ADDRESS_MAX),),
            (Field("byte", 0, 255),),
            "read the extension bus",
        ),
        CommandSpec(
            "T",
            "turret",
            (Field("turret", 0, 255),),
            (),
            "pass a command to a turret: T,id,LETTER[,args]; reply t,id,letter[,values]",
            reply_kind="turret",
        ),
        CommandSpec(
            "W",
            "write_bus",
            (Field("data", 0, 255), Field("address", 0, BUS_ADDRESS_MAX)),
            (),
            "write the extension bus (data first, then address)",
        ),
    )
}


# ---------------------------------------------------------------------------
# The codec: typed replies, command builders, the reply parser, line framing
# and in-order matching of pipelined replies. Still no I/O.
# ---------------------------------------------------------------------------

#: Range of the integer arguments and reply values of turret pass-through
#: (``T``): the turrets' own tables are not in our sources, so only "fits a
#: 32-bit signed integer" is checked.
TURRET_VALUE_MIN, TURRET_VALUE_MAX = COUNTER_MIN, COUNTER_MAX
TURRET_ID_MAX = 255
#: Full-scale voltage of the A/D converter (``I``), volts, for 1024 counts.
ADC_FULL_SCALE_VOLTS = 4.096

LED_OFF, LED_ON, LED_TOGGLE = 0, 1, 2
MODE_SPEED, MODE_POSITION = 0, 1

# Only ASCII digits with an optional minus sign are numbers on this wire:
# Python's int() would also take " 12", "+5", "1_000" and non-ASCII digits.
_INTEGER = re.compile(rb"-?[0-9]+")
_VERSION = re.compile(rb"[0-9]+(?:\.[0-9]+)*")
_PRINTABLE = re.compile(rb"[\x20-\x7e]*")
# A line shaped like a reply or an echoed command: one letter, then nothing
# or a comma. Such a line is never taken for a banner.
_REPLY_SHAPE = re.compile(rb"[A-Za-z](?:,.*)?", re.DOTALL)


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


# --- commands ----------------------------------------------------------------


def _show(data: bytes, limit: int = 60) -> str:
    """Bytes for a message: Python's repr, cut to ``limit`` bytes."""
    if len(data) > limit:
        return repr(bytes(data[:limit]))[:-1] + "...'"
    return repr(bytes(data))


def _check_int(letter: str, field: Field, value: object) -> int:
    # bool is an int subclass, but True as a wheel speed is a bug, not a 1.
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(
            f"command {letter}: {field.name} must be an integer in "
            f"{field.lo}..{field.hi}, not {value!r}"
        )
    number = int(value)
    if not field.accepts(number):
        raise ValueError(
            f"command {letter}: {field.name} = {number} is outside "
            f"{field.lo}..{field.hi}{' ' + field.unit if field.unit else ''}"
        )
    return number


_TURRET_ARG = Field("turret argument", TURRET_VALUE_MIN, TURRET_VALUE_MAX)


@dataclass(frozen=True)
class Command:
    """One command, checked on construction so that no invalid command can be
    built, let alone sent. Build with :func:`build` or :func:`build_turret`.

    ``letter``: upper-case command letter; ``args``: its integer arguments
    (for ``T``: the turret id, then the turret command's arguments);
    ``turret_letter``: the turret command letter (``T`` only).
    """

    letter: str
    args: tuple[int, ...] = ()
    turret_letter: str | None = None

    def __post_init__(self) -> None:
        spec = COMMANDS.get(self.letter) if isinstance(self.letter, str) else None
        if spec is None:
            raise ValueError(
                f"{self.letter!r} is not a command of the Khepera II "
                f"protocol (known: {' '.join(COMMANDS)})"
            )
        args = tuple(self.args)
        if spec.reply_kind == "turret":
            if len(args) < 1:
                raise ValueError(
                    "command T: needs a turret id (0..255) and a turret command letter"
                )
            checked = [_check_int("T", spec.args[0], args[0])]
            checked += [_check_int("T", _TURRET_ARG, a) for a in args[1:]]
            turret_letter = self.turret_letter
            if not (
                isinstance(turret_letter, str)
                and len(turret_letter) == 1
                and "A" <= turret_letter <= "Z"
            ):
                raise ValueError(
                    f"command T: the turret command must be one upper-case "
                    f"letter A..Z, not {turret_letter!r}"
                )
        else:
            if self.turret_letter is not None:
                raise ValueError(f"command {self.letter}: only T takes a turret command letter")
            fields = spec.args
            if len(args) == len(fields) and all(
                type(a) is int and f.lo <= a <= f.hi for f, a in zip(fields, args)
            ):
                # The common case, plain ints in range: what _check_int would
                # return, without its per-field calls (every stage builds D).
                object.__setattr__(self, "args", args)
                return
            if len(args) != len(spec.args):
                names = ", ".join(f.name for f in spec.args) or "no arguments"
                raise ValueError(
                    f"command {self.letter} ({spec.name}) takes "
                    f"{len(spec.args)} argument(s) ({names}), not {len(args)}"
                )
            checked = [_check_int(self.letter, f, a) for f, a in zip(spec.args, args)]
        object.__setattr__(self, "args", tuple(checked))

    @property
    def spec(self) -> CommandSpec:
        return COMMANDS[self.letter]

    def encode(self) -> bytes:
        """The bytes to send, terminator included: ``b"D,5,-5\\r"``."""
        # Cached on the (immutable) command: the driver encodes each command
        # several times per exchange (the write, its wire-time bounds).
        encoded = self.__dict__.get("_encoded")
        if encoded is None:
            encoded = self._encode()
            object.__setattr__(self, "_encoded", encoded)
        return encoded

    def _encode(self) -> bytes:
        if self.turret_letter is not None:
            fields = [str(self.args[0]), self.turret_letter] + [str(a) for a in self.args[1:]]
        else:
            fields = [str(a) for a in self.args]
        return ",".join([self.letter] + fields).encode("ascii") + COMMAND_TERMINATOR

    def __str__(self) -> str:
        return self.encode()[: -len(COMMAND_TERMINATOR)].decode("ascii")


def build(letter: str, *args: object) -> Command:
    """Build a command from its letter and integer arguments, range-checked.

    Raises ValueError naming the command, the field and its range.
    ``build("T", turret, "LETTER", *ints)`` is :func:`build_turret`.

    >>> build("D", 5, -5).encode()
    b'D,5,-5\\r'
    """
    if letter == "T":
        if len(args) < 2:
            raise ValueError("command T: needs a turret id (0..255) and a turret command letter")
        return build_turret(args[0], args[1], *args[2:])  # type: ignore[arg-type]
    return Command(letter, tuple(args))  # type: ignore[arg-type]


def build_turret(turret: int, letter: str, *args: int) -> Command:
    """``T,turret,LETTER[,args]``: pass a command to turret ``turret``
    (1 gripper, 2 K213 camera, 4 radio)."""
    return Command("T", (turret, *args), turret_letter=letter)


# --- replies -----------------------------------------------------------------


def _strip_terminator(line: bytes) -> bytes:
    if line.endswith(b"\r\n"):
        return line[:-2]
    if line.endswith(b"\n") or line.endswith(b"\r"):
        return line[:-1]
    return line


def _parse_int(token: bytes, field: Field, letter: str, line: bytes) -> int:
    if not _INTEGER.fullmatch(token):
        raise ProtocolError(
            f"the reply to {letter} has {field.name} = {_show(token)}, "
            f"which is not a decimal integer, in {_show(line)}",
            line=line,
        )
    value = int(token)
    if not field.accepts(value):
        raise ProtocolError(
            f"the reply to {letter} has {field.name} = {value}, outside "
            f"{field.lo}..{field.hi}, in {_show(line)}",
            line=line,
        )
    return value


def _parse_own(
    spec: CommandSpec, fields: list[bytes], line: bytes, command: Command | None
) -> Reply:
    """Parse a line whose first field is ``spec``'s reply letter."""
    letter = spec.letter
    values = fields[1:]
    if spec.reply_kind == "versions":
        if len(values) != 2 or not all(_VERSION.fullmatch(v) for v in values):
            raise ProtocolError(
                f"the reply to B must be b,BIOS,PROTOCOL with dotted "
                f"version numbers, not {_show(line)}",
                line=line,
            )
        return Versions(values[0].decode("ascii"), values[1].decode("ascii"))
    if spec.reply_kind == "turret":
        if len(values) < 2 or len(values[1]) != 1 or not b"a" <= values[1] <= b"z":
            raise ProtocolError(
                f"the reply to T must be t,ID,letter[,values], not {_show(line)}", line=line
            )
        turret = _parse_int(values[0], spec.args[0], letter, line)
        numbers_ = tuple(_parse_int(v, _TURRET_ARG, letter, line) for v in values[2:])
        reply = TurretReply(turret, values[1].decode("ascii"), numbers_)
        if command is not None:
            asked = cast(str, command.turret_letter)  # a T command's: checked when made
            if reply.turret != command.args[0] or reply.letter != asked.lower():
                raise UnexpectedLine(
                    f"{_show(line)} answers another turret command, not {command}", line=line
                )
        return reply
    if len(values) != len(spec.reply):
        raise ProtocolError(
            f"the reply to {letter} must have {len(spec.reply)} value(s), "
            f"not {len(values)}: {_show(line)}",
            line=line,
        )
    ints = [_parse_int(v, f, letter, line) for f, v in zip(spec.reply, values)]
    if spec.is_setter:
        return Ack(letter)
    return _READING_TYPES[letter](ints)


def _as_spec(expected: Command | CommandSpec | str) -> tuple[CommandSpec, Command | None]:
    if isinstance(expected, Command):
        return expected.spec, expected
    if isinstance(expected, CommandSpec):
        return expected, None
    if isinstance(expected, str) and expected.upper() in COMMANDS:
        return COMMANDS[expected.upper()], None
    raise ValueError(f"{expected!r} is not a command of the Khepera II protocol")


def is_banner(line: bytes) -> bool:
    """True for a line of text that is no reply at all, such as the ROM's
    reset banner ("ROM of minirobot KHEPERA ..."): printable ASCII with at
    least one letter, and not shaped like a reply (one letter, then a comma
    or nothing)."""
    body = _strip_terminator(line)
    if body[:1].isalpha() and body[1:2] in (b"", b","):
        return False  # shaped like a reply (the common case; see _REPLY_SHAPE)
    return (
        bool(body)
        and _PRINTABLE.fullmatch(body) is not None
        and re.search(rb"[A-Za-z]", body) is not None
        and _REPLY_SHAPE.fullmatch(body) is None
    )


def _well_formed_reply_to(line: bytes) -> str | None:
    """The command letter ``line`` is a well-formed reply to, or None."""
    body = _strip_terminator(line)
    if not body or not b"a" <= body[:1] <= b"z":
        return None
    spec = COMMANDS.get(body[:1].decode("ascii").upper())
    if spec is None:
        return None
    try:
        _parse_own(spec, body.split(b","), line, None)
    except ProtocolError:
        return None
    return spec.letter


def parse_reply(expected: Command | CommandSpec | str, line: bytes) -> Reply:
    """Parse one reply line (terminator optional) to the command ``expected``
    (a :class:`Command`, a spec from :data:`COMMANDS`, or the letter).

    Returns the typed value. Raises :class:`CommandRefused` for a ``z,...``
    line, :class:`UnexpectedLine` for a well-formed reply to another command
    or a line of text that is no reply (a banner), and :class:`ProtocolError`
    for anything malformed: wrong letter shape, wrong field count, a field
    that is not ``-?[0-9]+`` in ASCII, or a value out of range. Never returns
    numbers from a line that was not a well-formed reply.
    """
    spec, command = _as_spec(expected)
    body = _strip_terminator(bytes(line))
    # A well-formed integer reply in range (the common case): the value the
    # checks below would give. Anything else takes the full path, which
    # words the error.
    clean = parse_clean_reply(spec.letter, body)
    if clean is not None:
        return clean
    shown = str(command) if command is not None else spec.letter
    sent = command.encode() if command is not None else None
    try:
        if body.startswith(REFUSAL_PREFIX):
            text = body[len(REFUSAL_PREFIX) :].decode("ascii", "replace")
            raise CommandRefused(f"the robot refused {shown}: {text!r}", line=line)
        if _PRINTABLE.fullmatch(body) is None:
            raise ProtocolError(
                f"expected the reply to {shown} but got bytes that are not text: {_show(body)}",
                line=line,
            )
        fields = body.split(b",")
        if fields[0] == spec.reply_letter.encode("ascii"):
            return _parse_own(spec, fields, line, command)
        other = _well_formed_reply_to(body)
        if other is not None:
            raise UnexpectedLine(
                f"expected the reply to {shown} but got {_show(body)}, a reply to {other}",
                line=line,
            )
        if is_banner(body):
            raise UnexpectedLine(
                f"expected the reply to {shown} but got {_show(body)}, "
                f"a line that is no reply (a reset banner?)",
                line=line,
            )
        raise ProtocolError(f"expected the reply to {shown} but got {_show(body)}", line=line)
    except ProtocolError as error:
        error.command = sent
        raise


def format_reply(reply: Reply) -> bytes:
    """The line a robot sends for ``reply``, CR LF included (the inverse of
    :func:`parse_reply`; used by tests and scripted ports)."""
    if isinstance(reply, Ack):
        fields = [reply.letter.lower()]
    elif isinstance(reply, Versions):
        fields = ["b", reply.bios, reply.protocol]
    elif isinstance(reply, TurretReply):
        fields = ["t", str(reply.turret), reply.letter] + [str(v) for v in reply.values]
    else:
        letter, values = _reading_fields(reply)
        fields = [letter.lower()] + [str(v) for v in values]
    return ",".join(fields).encode("ascii") + REPLY_TERMINATOR


# The reply of an integer-reply command: its letter, then exactly one
# ``,-?[0-9]+`` per field (what parse_reply checks field by field).
_FAST_REPLY = {
    spec.letter: re.compile(
        re.escape(spec.reply_letter.encode("ascii")) + rb",-?[0-9]+" * len(spec.reply)
    )
    for spec in COMMANDS.values()
    if spec.reply_kind == "ints"
}


# (lo, hi) of the commands whose reply fields all share one range (N, O:
# 0..1023): one min/max instead of a check per field.
_SHARED_BOUNDS = {
    spec.letter: (spec.reply[0].lo, spec.reply[0].hi) if spec.reply else (0, 0)
    for spec in COMMANDS.values()
    if spec.reply_kind == "ints" and len({(f.lo, f.hi) for f in spec.reply}) <= 1
}

#: The widest range of a reply field that parse_clean_reply reads from a
#: table of its tokens (N, O and I: 0..1023; E: -255..255; R: 0..255).
TOKEN_TABLE_SPAN = 1024


def _token_readings() -> dict[str, tuple[bytes, int, dict[bytes, int]]]:
    """For each reading whose fields share one range of at most
    :data:`TOKEN_TABLE_SPAN` values: its reply letter and comma, its field
    count, and the canonical decimal token (``str(v)``) of every value in
    the range, to the value."""
    tables: dict[tuple[int, int], dict[bytes, int]] = {}
    readings = {}
    for letter, (lo, hi) in _SHARED_BOUNDS.items():
        spec = COMMANDS[letter]
        if spec.reply and hi - lo < TOKEN_TABLE_SPAN:
            table = tables.setdefault(
                (lo, hi), {str(v).encode("ascii"): v for v in range(lo, hi + 1)}
            )
            readings[letter] = (spec.reply_letter.encode("ascii") + b",", len(spec.reply), table)
    return readings


_TOKEN_READINGS = _token_readings()

# One frozen Ack per setter letter: a setter's reply carries nothing else.
_ACKS = {spec.letter: Ack(spec.letter) for spec in COMMANDS.values() if spec.is_setter}


def parse_clean_reply(letter: str, body: bytes) -> Reply | None:
    """The reply to a command of ``letter`` that ``body`` (a line without
    its terminator) is, when it is a well-formed integer reply in range;
    None for anything else (a refusal, garbage, another command's reply, a
    value out of range, a B or T reply), which :func:`parse_reply` words.

    The common case of :func:`parse_reply`, which calls it first: one
    regular expression per letter instead of the field-by-field checks
    (``_FAST_REPLY``: the reply letter, then exactly one ``,-?[0-9]+`` per
    field, which is what ``_parse_int`` accepts), then the fields' ranges.
    The driver's clean exchange calls it directly (khepera/connection/clean.py).
    """
    fast = _FAST_REPLY.get(letter)
    if fast is None:
        return None
    acknowledgement = _ACKS.get(letter)
    if acknowledgement is not None:
        # A setter's pattern is its reply letter alone: a fullmatch of it is
        # equality with it.
        return acknowledgement if body == fast.pattern else None
    tokens = _TOKEN_READINGS.get(letter)
    if tokens is not None and body[:2] == tokens[0]:
        # Every field's value read from the table of its canonical tokens:
        # a token found is ``-?[0-9]+`` (the pattern matches) and its value
        # is int()'s and in range, so this is the value the lines below
        # give, without a regex, an int() per field or the range check.
        fields = body[2:].split(b",")
        if len(fields) == tokens[1]:
            values = tuple(map(tokens[2].get, fields))
            if None not in values:
                return _READING_TYPES[letter](values)  # type: ignore[arg-type]  # no None
        # (a leading zero, damage, a value out of range: the lines below)
    if fast.fullmatch(body) is None:
        return None
    # The fields are the tokens between the commas after the reply letter
    # (the pattern allows no comma inside one); split and map beat the
    # match's groups and a comprehension.
    ints = tuple(map(int, body[2:].split(b",")))
    bounds = _SHARED_BOUNDS.get(letter)
    if bounds is not None:
        if not (bounds[0] <= min(ints) and max(ints) <= bounds[1]):
            return None
    elif not all(f.lo <= v <= f.hi for f, v in zip(COMMANDS[letter].reply, ints)):
        return None
    return _READING_TYPES[letter](ints)


# The reply letter (a byte's value) and field count of each integer reply.
_INT_REPLY_SHAPE = {
    spec.letter: (ord(spec.reply_letter), len(spec.reply))
    for spec in COMMANDS.values()
    if spec.reply_kind == "ints"
}


def max_reply_length(command: Command) -> int:
    """Upper bound of the reply's length in bytes, terminator included (for
    deadlines that allow for the time on the wire)."""
    # A function of the command's letter only: computed once per letter.
    length = _MAX_REPLY_LENGTH.get(command.letter)
    if length is None:
        length = _MAX_REPLY_LENGTH[command.letter] = _max_reply_length(command.spec)
    return length


_MAX_REPLY_LENGTH: dict[str, int] = {}


def _max_reply_length(spec: CommandSpec) -> int:
    if spec.reply_kind == "versions":
        return 40
    if spec.reply_kind == "turret":
        return MAX_LINE_LENGTH
    width = sum(1 + max(len(str(f.lo)), len(str(f.hi))) for f in spec.reply)
    return 1 + width + len(REPLY_TERMINATOR)


def min_reply_length(command: Command) -> int:
    """Lower bound of the reply's length in bytes, terminator included."""
    spec = command.spec
    if spec.reply_kind == "versions":
        return len(b"b,0,0") + len(REPLY_TERMINATOR)
    if spec.reply_kind == "turret":
        return len(b"t,0,a") + len(REPLY_TERMINATOR)
    return 1 + 2 * len(spec.reply) + len(REPLY_TERMINATOR)


#: The shortest refusal the driver waits for in one read: ``z,`` and a word.
#: A shorter refusal still parses; it only costs the reply's deadline.
MIN_REFUSAL_LENGTH = len(b"z,Error") + len(REPLY_TERMINATOR)


def bytes_due(command: Command, pending: bytes | bytearray) -> int:
    """Bytes certainly still to come before the reply to ``command`` is a
    complete line, given the ``pending`` start of that line (at least 1).

    Lets a driver wait for them in one read instead of one wake-up per
    byte. Conservative: it counts a bare LF terminator (1 byte), decides
    nothing before a line's first two bytes, and for a refusal waits for no
    more than :data:`MIN_REFUSAL_LENGTH`. Over-estimating would only cost
    the reply's deadline, never a wrong value.
    """
    # (Called before most reads of every reply: written with few calls.)
    length = len(pending)
    if length < 2:
        # Any line is at least a letter and LF ("d\n"); which line it is
        # shows only from its first two bytes.
        return 2 - length
    if pending.startswith(REFUSAL_PREFIX):
        return max(1, MIN_REFUSAL_LENGTH - 1 - length)
    shape = _INT_REPLY_SHAPE.get(command.letter)  # (reply letter's byte, field count)
    if shape is None or pending[0] != shape[0]:
        return 1
    missing_fields = shape[1] - pending.count(b",")
    if missing_fields < 0:
        return 1  # more fields than the reply has: only its LF is certain
    need = 2 * missing_fields + 1  # ",d" per field still to start, then LF
    if pending.endswith(b","):
        need += 1  # the field just started needs a digit
    return need


# --- framing -----------------------------------------------------------------


class LineFramer:
    """Receive buffer: feed bytes as they come, get complete lines back.

    A line ends with LF (the robot sends CR LF; a bare LF is tolerated); the
    terminator is removed. Empty lines are skipped. A line longer than
    ``max_line_length`` bytes (wrong baud rate, noise) is discarded up to its
    LF and counted in ``discarded_lines``.
    """

    def __init__(self, max_line_length: int = MAX_LINE_LENGTH):
        self.max_line_length = max_line_length
        self.discarded_lines = 0
        self._buffer = bytearray()
        self._skipping = False  # inside an over-long line, until its LF

    @property
    def pending(self) -> bytes:
        """Bytes received after the last complete line (a partial line)."""
        return bytes(self._buffer)

    @property
    def pending_view(self) -> bytearray:
        """The partial line itself, not a copy: it changes as bytes are fed
        (for a reader that looks at it before every read). Do not modify."""
        return self._buffer

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return the lines they complete, in order."""
        lines: list[bytes] = []
        self._buffer += data
        while True:
            end = self._buffer.find(b"\n")
            if end < 0:
                if len(self._buffer) > self.max_line_length:
                    if not self._skipping:
                        self.discarded_lines += 1
                    self._skipping = True
                    self._buffer.clear()
                return lines
            line = bytes(self._buffer[:end])
            del self._buffer[: end + 1]
            if self._skipping:
                self._skipping = False
                continue
            if line.endswith(b"\r"):
                line = line[:-1]
            if len(line) > self.max_line_length:
                self.discarded_lines += 1
            elif line:
                lines.append(line)

    def clear(self) -> bytes:
        """Drop the partial line (after draining the port); return it."""
        dropped = bytes(self._buffer)
        self._buffer.clear()
        self._skipping = False
        return dropped


# --- pipelining --------------------------------------------------------------


class ReplyMatcher:
    """Matches reply lines to commands sent back to back, in order.

    The robot answers one line per command, in command order. Feed each
    received line; a reply to the command at the head of the queue is
    taken, a ``z,`` line is the head's refusal, a reply to a command further
    down the queue means the replies before it were lost. Garbage and banner
    lines ("noise") are counted; the k-th noise line since the last match is
    charged to the k-th unanswered command. Stray replies to commands not in
    the queue (late answers to earlier ones) are skipped.

    ``finished`` is true when every command has its reply, or when as many
    noise lines arrived as commands remain unanswered (nothing more is due).
    ``replies[i]`` is the reply to ``commands[i]`` or None;
    ``failures[i]`` is the error that explains a missing reply, or None if
    no line was seen for it (a timeout).
    """

    def __init__(self, commands: Sequence[Command]):
        self.commands = tuple(commands)
        self.replies: list[Reply | None] = [None] * len(self.commands)
        self.failures: list[ProtocolError | None] = [None] * len(self.commands)
        self.garbage_lines = 0
        self.banner_lines = 0
        self.stray_lines = 0
        self.refusals = 0
        self._head = 0
        self._noise_since_match = 0

    @property
    def finished(self) -> bool:
        remaining = len(self.commands) - self._head
        return remaining == 0 or self._noise_since_match >= remaining

    def unanswered(self) -> list[int]:
        """Indices of the commands without a reply."""
        return [i for i, r in enumerate(self.replies) if r is None]

    def to_resend(self) -> list[int]:
        """Indices of the commands to send again, in order, after this batch.

        A reply does not name its command's arguments (``i,512`` answers
        ``I,0`` as well as ``I,5``), so when the reply to one command with
        letter X is missing, a reply matched to an earlier X command may
        have been its neighbour's: those are resent too, unless every X
        command of the batch is the same. And so that the robot ends in the
        state the batch asked for, every setter after the first resent
        command is resent as well (replaying ``D,1,1`` after ``D,2,2`` would
        leave the wrong speed). The replies of commands resent are dropped.
        """
        unanswered = self.unanswered()
        if not unanswered:
            return []
        failed = set(unanswered)
        for u in unanswered:
            letter = self.commands[u].letter
            same = [k for k, c in enumerate(self.commands) if c.letter == letter]
            if len({self.commands[k] for k in same}) > 1:
                failed.update(k for k in same if k < u)
        first = min(failed)
        failed.update(
            k for k in range(first + 1, len(self.commands)) if not self.commands[k].spec.reply
        )
        resend = sorted(failed)
        for k in resend:
            self.replies[k] = None
        return resend

    def _advance_to(self, index: int) -> None:
        self._head = index + 1
        self._noise_since_match = 0

    def feed(self, line: bytes) -> None:
        """Account for one received line."""
        if self._head >= len(self.commands):
            self.stray_lines += 1
            return
        head = self._head
        try:
            self.replies[head] = parse_reply(self.commands[head], line)
            self._advance_to(head)
            return
        except CommandRefused as refusal:
            self.failures[head] = refusal
            self.refusals += 1
            self._advance_to(head)
            return
        except ProtocolError as error:
            first_error = error
        for later in range(head + 1, len(self.commands)):
            try:
                reply = parse_reply(self.commands[later], line)
            except ProtocolError:
                continue
            self.replies[later] = reply
            self._advance_to(later)
            return
        if isinstance(first_error, UnexpectedLine) and not is_banner(line):
            self.stray_lines += 1
            return
        if is_banner(line):
            self.banner_lines += 1
        else:
            self.garbage_lines += 1
        charged = min(head + self._noise_since_match, len(self.commands) - 1)
        if self.failures[charged] is None:
            self.failures[charged] = first_error
        self._noise_since_match += 1
