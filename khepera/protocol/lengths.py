"""How long a reply can be, and how many of its bytes are certainly still
to come (for reads and deadlines; sans-I/O)."""

from __future__ import annotations

from khepera.protocol.table import (
    REPLY_TERMINATOR,
    MAX_LINE_LENGTH,
    REFUSAL_PREFIX,
    CommandSpec,
    COMMANDS,
)
from khepera.protocol.codec import (
    Command,
)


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
