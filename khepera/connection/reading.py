"""The reads and writes of an exchange on the general path: draining stale
input, letting owed replies pass, reading one line against a deadline, and
the events that ask for them (a base of
:class:`khepera.connection.Connection`)."""

from __future__ import annotations

from collections.abc import Generator

from khepera import protocol as p
from khepera.connection.events import _DRAIN, Drain, Read, Write
from khepera.connection.rules import (
    MAX_REPLY_BYTES,
    SEEN_LIMIT,
    _LOST_LF,
    Statistics,
    is_reset_banner,
    wire_time,
)


class _LineReader:
    """The reading half of :class:`~khepera.connection.Connection`; the
    attributes are the connection's (set in its ``__init__``)."""

    baudrate: int
    timeout: float
    poll: float
    stats: Statistics
    _framer: p.LineFramer
    _lines: list[bytes]
    _now: float
    _owed: int
    _reads: dict[tuple[int, float, int], Read]
    _writes: dict[tuple[p.Command, ...], tuple[Write, int]]

    def wire_time(self, nbytes: float) -> float:
        """Seconds ``nbytes`` take on the wire at this baud rate (8N2)."""
        return wire_time(nbytes, self.baudrate)

    def _write_event(self, batch: list[p.Command]) -> tuple[Write, int]:
        """The Write of ``batch`` and the bytes of the attempt on the wire at
        most (the commands and their longest replies); remembered for the
        last batches sent, as a loop sends the same few batches again and
        again (events are immutable)."""
        key = tuple(batch)
        known = self._writes.get(key)
        if known is None:
            data = b"".join(command.encode() for command in batch)
            if len(self._writes) > 256:
                self._writes.clear()
            known = self._writes[key] = (
                Write(data, batch[0]),
                len(data) + sum(p.max_reply_length(c) for c in batch),
            )
        return known

    def _bytes_due(
        self, batch: list[p.Command], matcher: p.ReplyMatcher, pending: bytes | bytearray
    ) -> int:
        """Bytes certainly still to come before the next line is complete
        (:func:`khepera.protocol.bytes_due`), ``pending`` being the partial
        line received: waiting for them in one read costs one wake-up
        instead of one per byte, which is what lets the loop approach the
        line rate at 115200 baud."""
        for index, reply in enumerate(matcher.replies):  # the first unanswered
            if reply is None:
                return p.bytes_due(batch[index], pending)
        return 1

    def _drain(self, settle: bool = False) -> Generator[Write | Read | Drain, bytes | None, int]:
        """Drop stale input: late replies, a partial line, a banner. A
        banner among them still means the robot restarted (between two
        batches), so the stale lines are looked at before they go. When
        replies went missing before, first wait for the line to go quiet
        (:meth:`_settle`). Returns the number of reset banners dropped."""
        stale = (yield from self._settle()) if settle and self._owed else b""
        stale += (yield _DRAIN) or b""
        framer, kept = self._framer, self._lines
        if not stale and not kept and not framer.pending_view:
            framer.clear()  # (an over-long line being skipped is forgotten too)
            return 0  # nothing stale (the common case): nothing to count or drop
        self.stats.drained_bytes += (
            len(stale) + len(framer.pending_view) + sum(len(line) + 2 for line in kept)
        )
        lines = kept + (framer.feed(stale) if stale else [])
        framer.clear()
        kept.clear()  # (cleared in place: _read_line holds it)
        self.stats.discarded_lines += len(lines)
        return sum(1 for line in lines if is_reset_banner(line))

    def _settle(self) -> Generator[Write | Read | Drain, bytes | None, bytes]:
        """Read until the line has been quiet for :attr:`poll` (one longest
        reply's time plus :data:`SETTLE_QUIET_S`), at most for the owed
        replies' time on the wire plus the timeout; return what came (to be
        dropped).

        A robot that stalled holds every copy of a resent command and
        answers them all when it wakes: their replies are identical in
        shape to the next batch's, so only their timing tells them apart.
        A live robot sends queued replies back to back, so a quiet line
        means they are all in (or lost)."""
        self.stats.settles += 1
        limit = self._now + self.timeout + self.wire_time(self._owed * MAX_REPLY_BYTES)
        received = bytearray()
        while (remaining := limit - self._now) > 0:
            data = yield Read(1, self._wait(remaining))
            if not data:
                break
            received += data
        self._owed = 0
        return bytes(received)

    def _wait(self, remaining: float) -> float:
        """The wait of one read: :attr:`poll`, or what is left of a
        deadline nearer than that."""
        return self.poll if remaining >= self.poll else remaining

    def _read_line(
        self,
        deadline: float,
        seen: bytearray,
        command: p.Command,
        batch: list[p.Command] | None = None,
        matcher: p.ReplyMatcher | None = None,
        quiet_by: float | None = None,
    ) -> Generator[Write | Read | Drain, bytes | None, bytes | None]:
        """The next complete line, or None at the deadline (or, with
        ``quiet_by``, when nothing came by then: a soft limit, checked
        between reads of :attr:`poll`, that never shortens a read). With a
        ``batch`` and its ``matcher``, asks for the bytes certainly still to
        come in one read (:meth:`_bytes_due` of the partial line received so
        far); otherwise for one byte at a time.

        A reply (a line starting with a lower-case letter) that has its CR
        but whose LF does not follow within a poll is complete: the LF was
        lost on the wire, and waiting for the deadline would only cost a
        resend. (An LF that comes later is an empty line, which the framer
        skips; a CR inside a line is followed by more bytes at once, and
        the line is refused as not text.)"""
        lines, framer, poll = self._lines, self._framer, self.poll
        # The framer's partial line, read in place (no copy per read: this
        # loop runs once per read of every exchange).
        pending = framer.pending_view
        while not lines:
            remaining = deadline - self._now
            if remaining <= 0 or (quiet_by is not None and self._now >= quiet_by):
                return None
            lf_due = pending.endswith(b"\r") and pending[:1].islower()
            if lf_due or matcher is None:
                size = 1
            else:
                # A matcher is only ever given with its batch (the exchange's).
                size = self._bytes_due(batch, matcher, pending)  # type: ignore[arg-type]
            wait = poll if remaining >= poll else remaining
            data = (yield self._read_event(size, wait, command)) or b""
            if not data and lf_due:
                self.stats.lost_line_feeds += 1
                data = b"\n"
            if data:
                if len(seen) < SEEN_LIMIT:
                    seen += data[: SEEN_LIMIT - len(seen)]
                for line in framer.feed(data):
                    if b"\r" in line:  # (the split's one-line result, without it)
                        lines += _LOST_LF.split(line)
                    else:
                        lines.append(line)
        return lines.pop(0)

    def _read_event(self, size: int, wait: float, command: p.Command) -> Read:
        """``Read(size, wait, command)``, one object per (size, wait, command)
        as a loop asks for the same few reads again and again (events are
        immutable)."""
        key = (size, wait, id(command))
        event = self._reads.get(key)
        if event is None or event.command is not command:
            if len(self._reads) > 256:
                self._reads.clear()
            event = self._reads[key] = Read(size, wait, command)
        return event
