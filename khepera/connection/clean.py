"""The clean path: the connection's fast path for an exchange that goes as it
should, which replays into the general state machine
(:mod:`khepera.connection.machine`) at the first thing that is not clean."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from khepera import protocol as p
from khepera.connection.events import _DRAIN, Event, Read, Replies, Write, _Task
from khepera.connection.rules import Statistics
from khepera.errors import KheperaError


class _Link(Protocol):
    """What the clean path reads and changes of its connection
    (:class:`khepera.connection.Connection`): the state it checks before it
    starts, the caches it takes its events from, and what a clean exchange
    leaves behind."""

    strict: bool
    timeout: float
    poll: float
    stats: Statistics
    _now: float
    _owed: int
    _reset_pending: bool
    _lines: list[bytes]
    _framer: p.LineFramer

    def wire_time(self, nbytes: float) -> float: ...

    def _exchange(self, commands: list[p.Command], retries: int | None, closing: bool) -> _Task: ...

    def _write_event(self, batch: list[p.Command]) -> tuple[Write, int]: ...

    def _read_event(self, size: int, wait: float, command: p.Command) -> Read: ...

    def _remember_settings(self, commands: list[p.Command]) -> None: ...


class _CleanExchange:
    """The clean path: the general path's own decisions for an exchange
    that goes as it should, without its generators.

    The general path (:meth:`khepera.connection.Connection._exchange`:
    three generators deep at every event, a
    :class:`~khepera.protocol.ReplyMatcher` per attempt) covers every way
    an exchange can go wrong. Most exchanges go right: nothing stale on the
    line, no replies owed, no reset to re-apply, not strict, and every line
    that comes is a well-formed reply to the command at the head of the
    queue, in one attempt. For those this asks for the very events the
    general path asks for (the same Drain, Write and Read objects from the
    connection's caches, sized by the same functions:
    :func:`khepera.protocol.bytes_due`, the poll, the same deadline
    expression), and ends with the same replies and the same state
    (statistics, the settings remembered, the framer). The general path
    would take the same steps: why each step is its step is said where it
    is taken.

    It changes nothing of the connection's state before the exchange is
    done: it frames into a :class:`~khepera.protocol.LineFramer` of its own
    (the same code as the connection's) and keeps the replies aside. So at
    the first thing that is not clean (stale bytes, a read that brought
    nothing, a line that is not a well-formed reply to the head command, a
    deadline passed, more lines or bytes than the batch asked for) a step
    returns None and :meth:`replay` hands the exchange to the general path:
    it starts the general generator and gives it every input this exchange
    was given, at the same times. Deterministic in its inputs and in the
    connection's state, which is as it was, it asks for the same events
    (checked), stands where this exchange stood and decides from there.
    """

    def __init__(self, link: _Link):
        self.link = link
        self.framer = p.LineFramer()
        # Its partial line, in place (the same bytearray for ever).
        self.pending = self.framer.pending_view
        self.commands: list[p.Command] = []
        self.retries: int | None = None
        self.closing = False
        self.replies: list[p.Reply] = []
        # (now, answer, event given) of every next_event so far, for replay
        # (Connection.next_event keeps them).
        self.inputs: list[tuple[float, bytes | None, Event]] = []
        self.head = 0  # the command whose reply comes next
        self.deadline = 0.0
        self.wire_bytes = 0
        #: The step that takes the next event's (now, answer): the event the
        #: general path would give then, or None when the exchange is not
        #: clean (:meth:`replay` it).
        self.step: Callable[[float, bytes | None], Event | None] = self._start

    def begin(self, commands: list[p.Command], retries: int | None, closing: bool) -> None:
        """A new exchange of ``commands`` (at least one), as
        :meth:`khepera.connection.Connection.send` was asked."""
        self.commands, self.retries, self.closing = commands, retries, closing
        self.replies = []
        self.inputs.clear()
        self.step = self._start

    def replay(self) -> _Task:
        """The general generator of this exchange, given every input this
        exchange was given so far (the one that was not clean is not
        among them: the caller gives it next)."""
        link = self.link
        task = link._exchange(self.commands, self.retries, self.closing)
        for now, answer, expected in self.inputs:
            link._now = now
            try:
                event = task.send(answer)
            except (StopIteration, KheperaError):
                event = None
            if event != expected:
                raise AssertionError(
                    f"the clean path gave {expected!r} where the general path gives {event!r}"
                )
        return task

    # --- the steps, each given what the event before it brought ----------------------

    def _start(self, now: float, answer: bytes | None) -> Event | None:
        link = self.link
        if link._owed or link._reset_pending or (link.strict and not self.closing):
            # Owed replies: _drain settles first; a reset pending: the
            # settings are re-applied first; strict: copies and _agree.
            return None
        self.step = self._drained
        return _DRAIN  # _attempt's _drain, without a settle

    def _drained(self, now: float, answer: bytes | None) -> Event | None:
        link = self.link
        if answer or link._lines or link._framer.pending_view:
            return None  # stale input, which _drain counts and drops
        # _drain found nothing stale (it clears the framer: _done does);
        # _attempt writes the batch, all of it (the first attempt).
        write, self.wire_bytes = link._write_event(self.commands)
        self.step = self._written
        return write

    def _written(self, now: float, answer: bytes | None) -> Event | None:
        link = self.link
        # _attempt's deadline, the same expression at the same time.
        self.deadline = now + link.timeout + link.wire_time(self.wire_bytes)
        self.framer.clear()
        self.head = 0
        self.step = self._received
        return self._read(now)

    def _read(self, now: float) -> Event | None:
        """_read_line's read for the reply of the head command (every reply
        before it is in, none after it: the matcher's first unanswered)."""
        remaining = self.deadline - now
        if remaining <= 0:
            return None  # the deadline passed: a timeout
        link, pending = self.link, self.pending
        if pending.endswith(b"\r") and pending[:1].islower():
            size = 1  # a reply's LF is due
        else:
            size = p.bytes_due(self.commands[self.head], pending)
        poll = link.poll
        return link._read_event(size, poll if remaining >= poll else remaining, self.commands[0])

    def _received(self, now: float, answer: bytes | None) -> Event | None:
        if not answer:
            return None  # nothing in a poll, or a lost LF: _read_line's cases
        framer = self.framer
        discarded = framer.discarded_lines
        lines = framer.feed(answer)
        if framer.discarded_lines != discarded:
            return None  # an over-long line
        commands = self.commands
        for line in lines:
            if self.head == len(commands):
                return None  # a line beyond the batch
            # What the matcher does with the line at its head: parse_reply,
            # whose common case this is (a line from the framer has no LF,
            # and a clean reply no CR: nothing to strip; _read_line's split
            # at a lost LF leaves it whole). A reply-shaped line is no reset
            # banner (is_banner), so _attempt counts none.
            reply = p.parse_clean_reply(commands[self.head].letter, line)
            if reply is None:
                return None
            self.replies.append(reply)
            self.head += 1
        if self.head < len(commands):
            return self._read(now)
        if self.pending:
            return None  # bytes after the last reply, which the next drain counts
        return self._done()

    def _done(self) -> Replies:
        """Every reply in, in one attempt: what _attempt and _exchange
        leave behind for a clean attempt (nothing timed out, owed, discarded
        or refused; no reset; nothing to resend)."""
        link = self.link
        count = len(self.commands)
        link.stats.commands += count
        link.stats.sent += count
        link._framer.clear()  # _drain's, and the framer is empty after the last reply
        if not self.closing:
            link._remember_settings(self.commands)
        self.step = self._start
        return Replies(self.replies)
