"""The general state machine of the link: every rule of an exchange, every
way it can go wrong (:class:`Connection`). Exchanges are tried on the clean
path first (:mod:`khepera.connection.clean`), which hands over to the
general path here at the first thing that is not clean."""

from __future__ import annotations

import logging
import math
from collections.abc import Generator, Iterable, Sequence

from khepera import protocol as p
from khepera.connection.clean import _CleanExchange
from khepera.connection.events import _DRAIN, Drain, Event, Failed, Read, Replies, Write, _Task
from khepera.connection.rules import (
    COUNTER_GAP_SLACK_S,
    COUNTER_PULSES_PER_S,
    DEFAULT_TIMEOUT,
    LINES_PER_COMMAND,
    MAX_REPLY_BYTES,
    READ_ONLY,
    SEEN_LIMIT,
    SETTLE_QUIET_S,
    STRICT_COPIES,
    STRICT_EXTRA_ROUNDS,
    _LOST_LF,
    Statistics,
    _reachable,
    is_reset_banner,
    retries_for,
    wire_time,
)
from khepera.errors import (
    CommandRefused,
    ConfigError,
    KheperaError,
    KheperaTimeout,
    ProtocolError,
    UnexpectedLine,
)

log = logging.getLogger("khepera.robot")


class Connection:
    """The protocol state of one link to a Khepera II.

    ``baudrate``: the line's rate (for wire times); ``timeout``: seconds
    allowed for each reply beyond its time on the wire; ``retries``: resends
    after a failed attempt, or None to size them per batch from the line's
    timing (:func:`retries_for`); ``strict``: read every read-only command
    ``strict_copies`` times back to back and take it only when all copies
    arrived intact and agree; ``name``: the port, for messages.

    One exchange at a time: :meth:`send`, then :meth:`next_event` until it
    gives :class:`Replies` or :class:`Failed`, answering every :class:`Read`
    and :class:`Drain` with :meth:`receive_data`. ``now`` is always seconds
    on the driver's clock (virtual time on a simulated port).
    """

    def __init__(
        self,
        baudrate: int = p.DEFAULT_BAUD,
        timeout: float = DEFAULT_TIMEOUT,
        retries: int | None = None,
        *,
        strict: bool = False,
        strict_copies: int = STRICT_COPIES,
        name: str = "the robot",
    ):
        if not (
            isinstance(timeout, (int, float))
            and not isinstance(timeout, bool)
            and math.isfinite(timeout)
            and timeout > 0
        ):
            raise ConfigError(
                f"the reply timeout must be a positive number of seconds, not {timeout!r}."
            )
        if retries is not None and (
            isinstance(retries, bool) or not isinstance(retries, int) or retries < 0
        ):
            raise ConfigError(f"retries must be a whole number >= 0, not {retries!r}.")
        if isinstance(baudrate, bool) or not isinstance(baudrate, int) or baudrate <= 0:
            raise ConfigError(f"the baud rate must be a positive whole number, not {baudrate!r}.")
        if not isinstance(strict, bool):
            raise ConfigError(f"strict must be True or False, not {strict!r}.")
        if (
            isinstance(strict_copies, bool)
            or not isinstance(strict_copies, int)
            or strict_copies < 2
        ):
            raise ConfigError(f"strict_copies must be a whole number >= 2, not {strict_copies!r}.")
        self.baudrate = baudrate
        self.timeout = float(timeout)
        self.retries = retries
        self.strict = strict
        self.strict_copies = strict_copies
        self.name = name
        self.stats = Statistics()
        #: The one wait the connection asks a read for, seconds: one longest
        #: reply on the wire plus :data:`SETTLE_QUIET_S`. It is also how long
        #: the line must stay silent to count as quiet.
        self.poll = SETTLE_QUIET_S + self.wire_time(MAX_REPLY_BYTES)
        self._framer = p.LineFramer()
        self._lines: list[bytes] = []
        # The settings this driver has set and would lose to a robot reset,
        # by what they set (a later command of the same kind replaces an
        # earlier one), in the order they were first set.
        self._settings: dict[object, p.Command] = {}
        self._leds = [p.LED_OFF, p.LED_OFF]  # the power-on state
        self._reset_pending = False
        self._reapplying = False
        # Strict mode: (clock time, Position) of the counters last taken, for
        # the plausibility of the next reading; None when unknown.
        self._last_counters: tuple[float, p.Position] | None = None
        # Strict mode: counters whose copies agreed but which were not
        # reachable from the last counters taken (time, Position), or None.
        self._implausible: tuple[float, p.Position] | None = None
        # Replies possibly still on their way: commands sent in attempts
        # that ended with fewer lines than commands.
        self._owed = 0
        self._now = 0.0
        self._task: _Task | None = None
        self._answer: bytes | None = None
        self._awaiting: Read | Drain | None = None
        # The exchange in progress on the clean path (_CleanExchange), or
        # None when there is none or it runs as the general generator.
        self._clean: _CleanExchange | None = None
        self._clean_path = _CleanExchange(self)
        #: Whether exchanges may take the clean path (tests compare both).
        self.clean_path_enabled = True
        # The Read events asked for, by (size, wait, id of the command).
        self._reads: dict[tuple[int, float, int], Read] = {}
        # Write events and wire bytes by batch (see _write_event).
        self._writes: dict[tuple[p.Command, ...], tuple[Write, int]] = {}
        self._retries: dict[tuple[tuple[p.Command, ...], int, float], int] = {}

    # --- the interface ---------------------------------------------------------

    def wire_time(self, nbytes: float) -> float:
        """Seconds ``nbytes`` take on the wire at this baud rate (8N2)."""
        return wire_time(nbytes, self.baudrate)

    @property
    def busy(self) -> bool:
        """An exchange is in progress."""
        return self._task is not None or self._clean is not None

    def send(
        self,
        commands: Iterable[p.Command],
        now: float,
        *,
        retries: int | None = None,
        closing: bool = False,
    ) -> None:
        """Begin an exchange of ``commands`` (sent back to back, replies in
        order). ``retries`` overrides the connection's for this exchange;
        ``closing``: the last exchange (no strict copies, no re-application
        after a reset, nothing remembered)."""
        if self._task is not None or self._clean is not None:
            raise RuntimeError(
                "an exchange is in progress: finish it (next_event until "
                "Replies or Failed) or abandon() it first"
            )
        commands = list(commands)
        for command in commands:
            if not isinstance(command, p.Command):
                raise TypeError(
                    f"the driver sends khepera.protocol.Command objects (made by "
                    f"khepera.protocol.build), not {command!r}"
                )
        self._now = now
        self._answer = None
        if self.clean_path_enabled and commands:
            # Tried first: it gives up (and the general generator takes over,
            # see next_event) at the first thing that is not a clean exchange.
            self._clean = self._clean_path
            self._clean.begin(commands, retries, closing)
        else:
            self._task = self._exchange(commands, retries, closing)

    def next_event(self, now: float) -> Event:
        """What to do next, at ``now`` (driver clock seconds)."""
        if self._task is None and self._clean is None:
            raise RuntimeError("no exchange in progress: call send() first")
        if self._awaiting is not None:
            raise RuntimeError(f"{type(self._awaiting).__name__} is waiting for receive_data()")
        self._now = now
        answer, self._answer = self._answer, None
        clean = self._clean
        if clean is not None:
            event = clean.step(now, answer)
            if event is not None:
                clean.inputs.append((now, answer, event))
                if type(event) is Read or event is _DRAIN:
                    self._awaiting = event
                elif type(event) is Replies:
                    self._clean = None
                return event
            # Not a clean exchange after all: the general path, given every
            # input the clean path was given, has reached this very point
            # (_CleanExchange.replay) and goes on with this one.
            self._clean = None
            self._task = clean.replay()
            self._now = now
        try:
            # Not None: the check above found a task or a clean exchange, and a
            # clean one that gave no event left its replay as the task.
            event = self._task.send(answer)  # type: ignore[union-attr]
        except StopIteration as done:
            self._task = None
            return Replies(done.value)
        except KheperaError as error:
            self._task = None
            return Failed(error)
        if isinstance(event, (Read, Drain)):
            self._awaiting = event
        return event

    def receive_data(self, data: bytes, now: float) -> None:
        """The bytes a :class:`Read` or :class:`Drain` brought (``b""``:
        none came), at ``now``."""
        if self._awaiting is None:
            raise RuntimeError("receive_data() without a Read or Drain to answer")
        self._awaiting = None
        self._now = now
        self._answer = bytes(data)

    def abandon(self) -> None:
        """Give up the exchange in progress (the port failed, or a signal
        unwound the pump); the next :meth:`send` starts afresh."""
        task, self._task = self._task, None
        self._clean = None
        self._awaiting = None
        self._answer = None
        if task is not None:
            task.close()

    @property
    def settings(self) -> list[p.Command]:
        """The commands re-applied after a robot reset, in order."""
        motion = self._settings.get("motion")
        kept = [c for key, c in self._settings.items() if key != "motion"]
        return kept + ([motion] if motion is not None else [])

    # --- one exchange ------------------------------------------------------------

    def _exchange(self, commands: list[p.Command], retries: int | None, closing: bool) -> _Task:
        # Strict: each read-only command is followed by its copies; ``first[i]``
        # is where command i of the caller's list went.
        strict = self.strict and not closing
        sent: list[p.Command] = []
        first: list[int] = []
        for command in commands:
            first.append(len(sent))
            sent.append(command)
            if strict and command.letter in READ_ONLY:
                sent += [command] * (self.strict_copies - 1)
        if retries is None:
            retries = self.retries
        if retries is None:
            retries = self._retries_for(sent) if sent else 0
        self.stats.commands += len(commands)
        count = len(sent)
        replies: list[p.Reply | None] = [None] * count
        failures: list[ProtocolError | None] = [None] * count
        todo = list(range(count))
        seen = bytearray()
        attempts = 0
        budget = retries
        while todo and attempts <= budget:
            if attempts:
                self.stats.retries += len(todo)
            attempts += 1
            batch = [sent[i] for i in todo]
            seen = bytearray()
            if self._reset_pending and not closing and not self._reapplying:
                yield from self._reapply_settings()
            timeouts_before = self.stats.timeouts
            matcher, resets = yield from self._attempt(batch, seen, settle=attempts == 1)
            if resets and not closing:
                # The robot restarted during this batch: what it had done of
                # the batch is undone, and replies after the banner describe
                # the reset robot. Re-apply the settings (unless this batch
                # is that re-application), then send the whole batch again.
                self._reset_pending = not self._reapplying
                restarted = UnexpectedLine(
                    f"{self.name} restarted (a reset banner) during the batch", port=self.name
                )
                replies = [None] * count
                failures = [failure or restarted for failure in failures]
                todo = list(range(count))
                continue
            resend = matcher.to_resend()
            for k, index in enumerate(todo):
                replies[index] = matcher.replies[k]
                failures[index] = matcher.failures[k]
            if strict:
                todo = self._agree(sent, first, todo, [todo[k] for k in resend], replies, failures)
                if (
                    todo
                    and self.stats.timeouts == timeouts_before
                    and budget < retries + STRICT_EXTRA_ROUNDS
                ):
                    # Every line came, some damaged or disagreeing: a noisy
                    # line, not a silent robot. Strict mode needs every copy
                    # intact, so it gets more rounds; each costs wire time
                    # only, never a deadline.
                    budget += 1
            else:
                todo = [todo[k] for k in resend]
        if todo:
            index = todo[0]
            raise self._failure(
                sent[index],
                failures[index],
                attempts,
                bytes(seen),
                others=len({sent[i] for i in todo}) - 1,
            )
        if not closing and not self._reapplying:
            self._remember_settings(commands)
        taken: list[p.Reply] = []
        for index in first:
            reply = replies[index]
            if reply is None:  # every index left todo raised above
                raise ProtocolError(
                    f"no reply to {sent[index]} from {self.name}",
                    command=sent[index].encode(),
                    port=self.name,
                )
            taken.append(reply)
        return taken

    def _agree(
        self,
        sent: list[p.Command],
        first: list[int],
        sent_now: list[int],
        resend: list[int],
        replies: list[p.Reply | None],
        failures: list[ProtocolError | None],
    ) -> list[int]:
        """Strict mode: the indices to send again after an attempt.

        A reading is taken when all its copies, sent back to back in this
        attempt, arrived intact and are identical; otherwise all its copies
        are sent again, together. Copies read back to back usually hold one
        sensor sample (sensors refresh every 20 ms); copies from different
        attempts often hold two, so they are never mixed."""
        sent_now_set = set(sent_now)
        again = set(resend)
        copies = self.strict_copies
        for index in first:
            group = range(index, index + copies)
            if not (index + copies <= len(sent) and all(sent[i] is sent[index] for i in group)):
                continue  # not a copied reading
            if index not in sent_now_set:
                continue  # taken in an earlier attempt
            values = [reply for i in group if (reply := replies[i]) is not None]
            agreed = self._agreed(sent[index], values) if len(values) == copies else None
            if agreed is not None:
                for i in group:
                    replies[i] = agreed
                    again.discard(i)
                continue
            if len(set(map(repr, values))) > 1:
                self.stats.disagreements += 1
                error = ProtocolError(
                    f"the {copies} reads of {sent[index]} never all agreed (last: "
                    f"{', '.join(map(str, values))})",
                    command=sent[index].encode(),
                    port=self.name,
                )
                for i in group:
                    failures[i] = error
            for i in group:
                replies[i] = None
                again.add(i)
        return sorted(again)

    def _agreed(self, command: p.Command, values: list[p.Reply]) -> p.Reply | None:
        """The value all intact copies of ``command`` agree on, or None.

        Readings are held between refreshes, so their copies must be
        identical. The position counters (``H``) count encoder pulses as
        the wheels turn, so copies read back to back may differ by the
        motion in between: they must be monotonic per wheel, spread by no
        more than the top speed allows over the copies' time on the wire,
        and two neighbouring copies must be identical (their value is
        taken). A lost digit (a factor of ten) or a changed one in a single
        copy fails this; only the same damage in two copies would pass."""
        if command.letter != "H":
            return values[0] if all(v == values[0] for v in values) else None
        counters = [v for v in values if isinstance(v, p.Position)]
        if len(counters) != len(values):
            return None
        gap = (
            self.wire_time(len(command.encode()) + p.max_reply_length(command))
            + COUNTER_GAP_SLACK_S
        )
        spread = math.ceil(COUNTER_PULSES_PER_S * gap) * (len(counters) - 1)
        for wheel in ("left", "right"):
            counts = [getattr(v, wheel) for v in counters]
            steps = [b - a for a, b in zip(counts, counts[1:])]
            if not (all(s >= 0 for s in steps) or all(s <= 0 for s in steps)):
                return None
            if abs(counts[-1] - counts[0]) > spread:
                return None
        pair = next((a for a, b in zip(counters, counters[1:]) if a == b), None)
        if pair is None:
            return None
        # Plausibility against the last counters strict mode took: a wheel
        # cannot count faster than the top speed. This is what catches the
        # same digit lost in every copy (299918 read as 29918 three times:
        # a run of equal digits gives the same damage from each of them).
        now = self._now
        if self._last_counters is not None and not _reachable(
            self._last_counters, (now, pair), spread
        ):
            # Two attempts in a row whose copies agree, and agree with each
            # other over the time between them, but not with the counters
            # taken before: those are stale (a reset whose banner was lost
            # on the wire zeroed the counters), not the new copies damaged,
            # which would need the same damage in six copies. Without this,
            # strict mode would refuse the robot's counters for ever.
            candidate, self._implausible = self._implausible, (now, pair)
            if candidate is None or not _reachable(candidate, (now, pair), spread):
                return None
            log.warning(
                "%s: the position counters jumped from %s to %s (a reset whose "
                "banner was lost?); taking the new counters and re-applying the "
                "settings",
                self.name,
                self._last_counters[1],
                pair,
            )
            self.stats.counter_jumps += 1
            # Treated as the reset it most likely was: re-applying settings
            # the robot still has costs a batch; not re-applying ones it
            # lost leaves it running with its power-on gains.
            self._reset_pending = not self._reapplying
        self._implausible = None
        self._last_counters = (now, pair)
        return pair

    # --- settings kept across robot resets ------------------------------------------

    def _remember_settings(self, commands: Sequence[p.Command]) -> None:
        """Note the settings a completed batch has set, to re-apply them
        after a reset. Counters (G) and position-mode targets (C) are not
        kept: a reset zeroes the counters, so the counts since the last read
        are lost, and re-applying either would silently put the robot
        somewhere else than asked (docs/reliability.md)."""
        for command in commands:
            letter = command.letter
            if letter in ("A", "F", "J"):
                self._settings[letter] = command
            elif letter in ("D", "P"):
                self._settings["motion"] = command
            elif letter == "C":
                self._settings.pop("motion", None)
            elif letter == "G":
                self._last_counters = (self._now, p.Position(*command.args))
            elif letter == "L":
                led, action = command.args
                state = 1 - self._leds[led] if action == p.LED_TOGGLE else action
                self._leds[led] = state
                self._settings[("L", led)] = p.build("L", led, state)

    def _reapply_settings(self) -> Generator[Write | Read | Drain, bytes | None, None]:
        """After a reset: the power-on state is the robot's, the settings
        the driver has set are re-applied (then the caller's batch)."""
        self._reset_pending = False
        self._last_counters = None  # the reset zeroed the counters
        self._implausible = None
        commands = self.settings
        log.warning(
            "%s restarted (reset banner); re-applying %s",
            self.name,
            ", ".join(str(c) for c in commands) or "nothing (no settings were set)",
        )
        self._leds = [
            state if ("L", led) in self._settings else p.LED_OFF
            for led, state in enumerate(self._leds)
        ]
        self.stats.state_reapplied += 1
        if not commands:
            return
        self._reapplying = True
        try:
            yield from self._exchange(commands, None, False)
        finally:
            self._reapplying = False

    # --- one attempt -------------------------------------------------------------------

    def _attempt(
        self, batch: list[p.Command], seen: bytearray, settle: bool = False
    ) -> Generator[Write | Read | Drain, bytes | None, tuple[p.ReplyMatcher, int]]:
        """Drain (first letting owed replies arrive, if ``settle``), send
        ``batch`` back to back, match lines until every reply is in, nothing
        more is due, or the deadline passes. Returns the matcher and the
        number of reset banners seen. Late replies to an earlier attempt of
        the same batch are replies to the same commands, so only a new batch
        settles."""
        resets = yield from self._drain(settle)
        write, wire_bytes = self._write_event(batch)
        yield write
        self.stats.sent += len(batch)
        deadline = self._now + self.timeout + self.wire_time(wire_bytes)
        matcher = p.ReplyMatcher(batch)
        discarded_before = self._framer.discarded_lines
        line_budget = LINES_PER_COMMAND * len(batch) + 4
        lines = 0
        timed_out = False
        # Every command is answered by one line: once as many lines as
        # commands were matched or charged (not counting stray replies to
        # earlier commands), nothing more is due even if the matcher still
        # waits for a reply that came damaged.
        while not matcher.finished and line_budget > 0 and lines - matcher.stray_lines < len(batch):
            line = yield from self._read_line(deadline, seen, batch[0], batch, matcher)
            if line is None:
                self.stats.timeouts += 1
                timed_out = True
                break
            line_budget -= 1
            lines += 1
            resets += is_reset_banner(line)
            matcher.feed(line)
        passed = 0
        if matcher.unanswered() and not timed_out:
            # Finished early: damaged lines were charged to the missing
            # replies, but the robot's own replies may still be on their
            # way. Let them pass until the line is quiet before anything is
            # resent, or the resend would be answered by them, one reply
            # behind, ever after.
            while passed < line_budget:
                line = yield from self._read_line(
                    deadline, seen, batch[0], quiet_by=self._now + self.poll
                )
                if line is None:
                    break
                passed += 1
                resets += is_reset_banner(line)
        self._owed += max(0, len(batch) - lines - passed)
        self.stats.discarded_lines += (
            matcher.garbage_lines
            + matcher.banner_lines
            + matcher.stray_lines
            + passed
            + self._framer.discarded_lines
            - discarded_before
        )
        self.stats.resets_seen += resets
        self.stats.refusals += matcher.refusals
        return matcher, resets

    def _retries_for(self, sent: list[p.Command]) -> int:
        """:func:`retries_for` of ``sent`` at this link's rate and timeout,
        remembered per batch (a loop sends the same few batches)."""
        key = (tuple(sent), self.baudrate, self.timeout)
        retries = self._retries.get(key)
        if retries is None:
            if len(self._retries) > 256:
                self._retries.clear()
            retries = self._retries[key] = retries_for(sent, self.baudrate, self.timeout)
        return retries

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

    def _failure(
        self,
        command: p.Command,
        failure: ProtocolError | None,
        attempts: int,
        seen: bytes,
        others: int = 0,
    ) -> KheperaError:
        tries = f"{attempts} attempt{'s' if attempts != 1 else ''}"
        if others:
            tries += f" (and {others} more command{'s' if others != 1 else ''} of the batch failed)"
        if isinstance(failure, CommandRefused):
            text = (failure.line or b"").strip().decode("ascii", "replace")
            return CommandRefused(
                f"{self.name} refused {command} ({text!r}) after {tries}.",
                command=command.encode(),
                line=failure.line,
                port=self.name,
            )
        if failure is not None:
            # A strict-mode disagreement has no line of its own: the replies
            # were well formed, so the baud rate is not the suspect.
            hint = (
                " (wrong baud rate, or not a Khepera?)"
                if failure.line is not None
                else " (a noisy line: check the cable and its length)"
            )
            return ProtocolError(
                f"no valid reply to {command} from {self.name} after {tries}: {failure}{hint}.",
                command=command.encode(),
                line=failure.line,
                port=self.name,
            )
        if not seen:
            what = "nothing came back (is the robot on, and the cable in?)"
        elif b"\n" not in seen:
            what = (
                f"{len(seen)} bytes came back but no complete line, starting "
                f"{p._show(seen, 24)} (wrong baud rate, or not a Khepera?)"
            )
        else:
            what = f"bytes seen: {p._show(seen, 48)}"
        return KheperaTimeout(
            f"no reply to {command} from {self.name} within {self.timeout:g} s, {tries}; {what}.",
            command=command.encode(),
            seen=seen,
            port=self.name,
        )
