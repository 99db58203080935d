"""The clean path of the reply parser: a well-formed integer reply in range
read with one regular expression or a table of tokens (sans-I/O)."""

from __future__ import annotations

import re

from khepera.protocol.table import (
    COMMANDS,
)
from khepera.protocol.replies import (
    Ack,
    Reply,
    _READING_TYPES,
)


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
