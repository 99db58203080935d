"""Commands built and checked, replies parsed and formatted (sans-I/O)."""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass
from typing import cast

from khepera.errors import CommandRefused, ProtocolError, UnexpectedLine
from khepera.protocol.table import (
    COMMAND_TERMINATOR,
    REPLY_TERMINATOR,
    REFUSAL_PREFIX,
    Field,
    CommandSpec,
    COMMANDS,
    TURRET_VALUE_MIN,
    TURRET_VALUE_MAX,
)
from khepera.protocol.replies import (
    Ack,
    Versions,
    TurretReply,
    Reply,
    _READING_TYPES,
    _reading_fields,
)
from khepera.protocol.clean import (
    parse_clean_reply,
)


# Only ASCII digits with an optional minus sign are numbers on this wire:
# Python's int() would also take " 12", "+5", "1_000" and non-ASCII digits.
_INTEGER = re.compile(rb"-?[0-9]+")
_VERSION = re.compile(rb"[0-9]+(?:\.[0-9]+)*")
_PRINTABLE = re.compile(rb"[\x20-\x7e]*")
# A line shaped like a reply or an echoed command: one letter, then nothing
# or a comma. Such a line is never taken for a banner.
_REPLY_SHAPE = re.compile(rb"[A-Za-z](?:,.*)?", re.DOTALL)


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
