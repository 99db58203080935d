"""Line framing of received bytes, and in-order matching of pipelined
replies to their commands (sans-I/O)."""

from __future__ import annotations

from collections.abc import Sequence

from khepera.errors import CommandRefused, ProtocolError, UnexpectedLine
from khepera.protocol.table import (
    MAX_LINE_LENGTH,
)
from khepera.protocol.replies import (
    Reply,
)
from khepera.protocol.codec import (
    Command,
    is_banner,
    parse_reply,
)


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
