"""The link's numbers and pure rules: wire times, retries sized from the
line's timing, whether strict reading fits a stage, what a reset banner
looks like, and the counters a connection keeps (:class:`Statistics`).
No state, no I/O: :class:`~khepera.connection.Connection` applies them."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from khepera import protocol as p

#: Seconds allowed for each reply beyond its time on the wire.
DEFAULT_TIMEOUT = 0.5
#: The longest silence (seconds) the driver rides out by default: retries
#: are sized from the line's timing so that a robot quiet for this long
#: (a stall of its BIOS, a cable moved) still gets its batch answered
#: (:func:`retries_for`). The fault suite's stalls are 2 s.
RIDE_OUT_S = 2.0
#: Bytes of received data kept for an error message, per attempt.
SEEN_LIMIT = 256
#: A port that keeps sending stray lines must not hold an attempt open
#: forever (a virtual clock does not move while data flows): at most this
#: many lines per command in flight, plus a few, end an attempt.
LINES_PER_COMMAND = 4
#: Commands whose reply is a reading and which change nothing on the robot:
#: strict mode reads these more than once. T (turret pass-through) is left
#: out: a turret command may act.
READ_ONLY = frozenset("BEHIKNOR")
#: Copies of each reading strict mode sends back to back; the reading is
#: taken only when every copy arrived intact and all are identical. Two are
#: not enough: a byte lost at the same place in both copies makes two
#: identical wrong replies (at 1 % lost bytes, 2 readings of ``n`` in 1000).
STRICT_COPIES = 3
#: Seconds beyond their time on the wire that the bytes certainly due may
#: take (the pump's poll is a longest reply plus this).
READ_SLACK_S = 0.005
#: A CR followed by a lower-case letter inside a framed line: the LF between
#: two replies was lost (a reply holds digits, commas, dots and its leading
#: letter, so no reply continues with a letter after a CR).
_LOST_LF = re.compile(rb"\r(?=[a-z])")
#: Rounds strict mode may add to ``retries`` for attempts in which every
#: line came back but a copy was damaged or the copies disagreed.
STRICT_EXTRA_ROUNDS = 30
#: The fastest a position counter can count: the top speed, 127 pulses per
#: 10 ms, in pulses per second.
COUNTER_PULSES_PER_S = p.SPEED_MAX * 100
#: Allowed, besides the wire, between two copies of ``H`` (the BIOS's own
#: reaction time; unmeasured on a real robot).
COUNTER_GAP_SLACK_S = 0.002
#: After replies went missing, the driver waits for the line to stay quiet
#: this long (plus one longest reply on the wire) before it sends again, so
#: that late replies to earlier copies of a command (a robot that stalled
#: with resends queued) are not taken for the replies to the next batch.
SETTLE_QUIET_S = 0.01
#: The longest reply of a reading without arguments (``n`` with eight
#: 4-digit values), bytes with CR LF.
MAX_REPLY_BYTES = max(p.max_reply_length(p.build(letter)) for letter in "EHKNO")
#: A word of three letters: a ROM banner has words; a reply damaged on the
#: wire ("n15,32,..." after a lost comma) has not.
_WORD = re.compile(rb"[A-Za-z]{3}")


def is_reset_banner(line: bytes) -> bool:
    """A line of text with a word in it, not shaped like a reply: the ROM's
    banner after a reset. Damaged replies that merely fail to look like
    replies (a lost comma) are not taken for resets."""
    return p.is_banner(line) and _WORD.search(line) is not None


def wire_time(nbytes: float, baudrate: int) -> float:
    """Seconds ``nbytes`` take on the wire at ``baudrate`` (8N2: 11 bits)."""
    return nbytes * p.BITS_PER_BYTE / baudrate


def exchange_bytes(commands: Iterable[p.Command], copies: int = 1) -> int:
    """Bytes of one exchange of ``commands`` at most: each command and its
    longest reply, read-only commands ``copies`` times (strict mode)."""
    return sum(
        (copies if c.letter in READ_ONLY else 1) * (len(c.encode()) + p.max_reply_length(c))
        for c in commands
    )


def strict_stage_seconds(
    commands: Iterable[p.Command], baudrate: int, copies: int = STRICT_COPIES
) -> float:
    """Seconds a strict exchange of ``commands`` takes on the wire at most,
    commands and replies counted one after the other: no credit for the
    full-duplex overlap, so it also bounds a BIOS that reads the next
    command only after it has answered the last."""
    return wire_time(exchange_bytes(commands, copies), baudrate)


def strict_fits(
    commands: Iterable[p.Command], baudrate: int, period_s: float, copies: int = STRICT_COPIES
) -> bool:
    """Whether strict reading leaves room in a stage period: a strict
    exchange of the stage's ``commands`` fits in ``period_s`` at
    ``baudrate`` (:func:`strict_stage_seconds`). The rule the driver's
    default follows (docs/reliability.md).

    >>> from khepera import protocol as p
    >>> stage = [p.build("D", 0, 0), p.build("N"), p.build("H"), p.build("E")]
    >>> strict_fits(stage, 38400, 0.1), strict_fits(stage, 9600, 0.1)
    (True, False)
    """
    return strict_stage_seconds(commands, baudrate, copies) <= period_s


def retries_for(
    commands: Sequence[p.Command], baudrate: int, timeout: float, ride_out_s: float = RIDE_OUT_S
) -> int:
    """Resends that let an exchange of ``commands`` ride out a silence of
    ``ride_out_s`` seconds: an attempt lasts ``timeout`` plus its bytes'
    time on the wire, a silence spoils at most ``ceil(ride_out_s /
    attempt) + 1`` attempts (it may begin inside one), and one more allows
    for a reply damaged as the robot wakes.

    >>> from khepera import protocol as p
    >>> retries_for([p.build("N")], 38400, 0.5)
    5
    """
    attempt = timeout + wire_time(exchange_bytes(commands), baudrate)
    return math.ceil(ride_out_s / attempt) + 1


@dataclass
class Statistics:
    """Counters of the driver's exchanges since the port was opened.

    ``commands``: commands asked for (each once, however often sent);
    ``sent``: commands written, resends included; ``retries``: resends;
    ``timeouts``: attempts that ended at their deadline with replies missing;
    ``discarded_lines``: lines thrown away (garbage, banners, stray replies,
    over-long lines); ``resets_seen``: reset banners (the robot restarted;
    :func:`is_reset_banner`);
    ``refusals``: ``z,`` lines; ``drained_bytes``: stale input dropped
    before sending; ``settles``: waits for a quiet line after replies went
    missing (late replies drained); ``lost_line_feeds``: lines ended at a
    CR whose LF never came; ``state_reapplied``: times the settings were re-applied
    after a reset; ``disagreements``: strict-mode reads whose copies
    differed (all read again); ``counter_jumps``: strict-mode counters
    taken although unreachable from the last ones, because two attempts in
    a row agreed on them (a reset whose banner was lost).
    """

    commands: int = 0
    sent: int = 0
    retries: int = 0
    timeouts: int = 0
    discarded_lines: int = 0
    resets_seen: int = 0
    refusals: int = 0
    drained_bytes: int = 0
    settles: int = 0
    lost_line_feeds: int = 0
    state_reapplied: int = 0
    disagreements: int = 0
    counter_jumps: int = 0


def _reachable(
    before: tuple[float, p.Position], after: tuple[float, p.Position], spread: int
) -> bool:
    """Whether counters ``after`` (time s, Position) can follow ``before``:
    no wheel faster than the top speed in between (32-bit wrap allowed),
    plus the ``spread`` of one reading's copies."""
    (then, last), (now, pair) = before, after
    bound = COUNTER_PULSES_PER_S * max(0.0, now - then) + spread
    for wheel in ("left", "right"):
        step = (getattr(pair, wheel) - getattr(last, wheel)) % 2**32
        if min(step, 2**32 - step) > bound:
            return False
    return True
