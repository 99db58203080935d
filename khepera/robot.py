"""The Khepera II driver: typed commands over any pyserial port, made robust.

:class:`Khepera` is a thin loop around the sans-I/O codec in
:mod:`khepera.protocol`: write the command bytes, read lines by a deadline
with its own framing, feed them to the codec. Every exchange is bounded: on
garbage, a partial line, a banner or a timeout it drains the input and
resends (every command of the protocol is idempotent), up to ``retries``
times, then raises a typed error naming the port, the command and the bytes
seen. Deadlines use the port's clock when it has one (``port.clock``: the
simulated robot in virtual time), so a timeout on a simulated port costs no
wall time.

Two guarantees beyond the codec's field-count and range checks
(docs/reliability.md):

* **Resets.** A banner line (the robot restarted) makes the driver re-apply
  the settings it has set (PID gains, profile, LEDs, the last speed or PWM
  command) and resend the whole batch it was in, so no reply of the reset
  robot is mistaken for one of the robot that was asked.
* **Strict mode** (``strict=True``). The protocol has no checksum: a
  corrupted or dropped digit can still parse (512 read as 517 or 52). In
  strict mode every read-only command is sent three times
  (``strict_copies``), back to back in the same batch, and its value is
  taken only when every copy arrived intact and all are identical;
  otherwise all copies are read again. A fault would have to strike every
  copy the same way to pass.

>>> with Khepera("sim://?realtime=0") as robot:      # doctest: +SKIP
...     robot.set_speed(5, 5)
...     robot.read_proximity().values
(0, 0, 0, 0, 0, 0, 0, 0)
"""

from __future__ import annotations

import logging
import math
import re
import signal
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import serial

from khepera import protocol as p
from khepera.clock import Clock, WallClock
from khepera.errors import (CommandRefused, ConfigError, KheperaError, KheperaTimeout,
                            PortError, ProtocolError, UnexpectedLine)
from khepera.ports import open_port

log = logging.getLogger(__name__)

DEFAULT_TIMEOUT = 0.5
DEFAULT_RETRIES = 3
#: Bytes of received data kept for an error message, per attempt.
SEEN_LIMIT = 256
#: A port that keeps sending stray lines must not hold an attempt open
#: forever (a virtual clock does not move while data flows): at most this
#: many lines per command in flight, plus a few, end an attempt.
LINES_PER_COMMAND = 4
STOP = p.build("D", 0, 0)
#: Commands whose reply is a reading and which change nothing on the robot:
#: strict mode reads these twice. T (turret pass-through) is left out: a
#: turret command may act.
READ_ONLY = frozenset("BEHIKNOR")
#: Copies of each reading strict mode sends back to back; the reading is
#: taken only when every copy arrived intact and all are identical. Two are
#: not enough: a byte lost at the same place in both copies makes two
#: identical wrong replies (at 1 % lost bytes, 2 readings of ``n`` in 1000).
STRICT_COPIES = 3
#: Seconds beyond two byte times that a CR waits for its LF (a USB serial
#: adapter may deliver the LF in a later packet).
LF_GRACE_S = 0.002
#: Seconds beyond their time on the wire that a read waits for the bytes
#: certainly due before it looks at what came.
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
    after a reset; ``disagreements``: strict-mode double reads whose two
    replies differed (both read again).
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


class Khepera:
    """A Khepera II on a serial port.

    ``url``: a device path (``/dev/ttyUSB0``, ``COM3``) or any pyserial URL
    (``socket://host:port``, ``rfc2217://``, ``loop://``, ``sim://``), opened
    at ``baudrate`` with 8 data bits, no parity, 2 stop bits. ``timeout``:
    seconds allowed for each reply (plus its time on the wire at
    ``baudrate``); ``retries``: resends after a failed attempt. ``port``: an
    already open pyserial-like port to use instead of opening ``url``.
    ``strict``: send every read-only command ``strict_copies`` times back to
    back and take it only when all replies arrived intact and agree (see
    the module docstring); it costs ``strict_copies - 1`` more replies per
    reading on the wire.

    Use it as a context manager: leaving the block, by error or Ctrl-C too,
    stops the motors (``D,0,0``) before the port closes.
    """

    def __init__(self, url: str, baudrate: int = p.DEFAULT_BAUD,
                 timeout: float = DEFAULT_TIMEOUT, retries: int = DEFAULT_RETRIES, *,
                 port: serial.SerialBase | None = None, strict: bool = False,
                 strict_copies: int = STRICT_COPIES):
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise ConfigError(f"the reply timeout must be a positive number of seconds, "
                              f"not {timeout!r}.")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ConfigError(f"retries must be a whole number >= 0, not {retries!r}.")
        if isinstance(baudrate, bool) or not isinstance(baudrate, int) or baudrate <= 0:
            raise ConfigError(f"the baud rate must be a positive whole number, not {baudrate!r}.")
        if not isinstance(strict, bool):
            raise ConfigError(f"strict must be True or False, not {strict!r}.")
        if isinstance(strict_copies, bool) or not isinstance(strict_copies, int) \
                or strict_copies < 2:
            raise ConfigError(f"strict_copies must be a whole number >= 2, not "
                              f"{strict_copies!r}.")
        self.strict = strict
        self.strict_copies = strict_copies
        self.url = url
        self.baudrate = baudrate
        self.timeout = float(timeout)
        self.retries = retries
        self.port = port if port is not None else open_port(url, baudrate=baudrate,
                                                            timeout=timeout)
        self.clock: Clock = getattr(self.port, "clock", None) or WallClock()
        self.stats = Statistics()
        self._framer = p.LineFramer()
        self._lines: list[bytes] = []
        self._closed = False
        # The settings this driver has set and would lose to a robot reset,
        # by what they set (a later command of the same kind replaces an
        # earlier one), in the order they were first set.
        self._settings: dict[object, p.Command] = {}
        self._leds = [p.LED_OFF, p.LED_OFF]   # the power-on state
        self._reset_pending = False
        self._reapplying = False
        # Strict mode: (clock time, Position) of the counters last taken, for
        # the plausibility of the next reading; None when unknown.
        self._last_counters: tuple[float, p.Position] | None = None
        # Replies possibly still on their way: commands sent in attempts
        # that ended with fewer lines than commands.
        self._owed = 0

    # --- context management --------------------------------------------

    def __enter__(self) -> Khepera:
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        # When the block failed, that error is the news; a robot that does
        # not acknowledge the stop as well is only worth a quieter note.
        self._close(quiet=exc_type is not None)

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"Khepera({self.url!r}, baudrate={self.baudrate}, {state})"

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Stop the motors (``D,0,0``, one attempt, bounded by the timeout),
        then close the port. Safe to call twice."""
        self._close(quiet=False)

    def _close(self, quiet: bool) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._run([STOP], retries=0, closing=True)
        except (KheperaError, serial.SerialException, OSError) as error:
            # Best effort by design: the port may be gone, and the caller's
            # own exception (if any) is the one that matters. Say it, though.
            log.log(logging.INFO if quiet else logging.WARNING,
                    "could not stop the motors on %s before closing: %s", self.url, error)
        finally:
            try:
                self.port.close()
            except (serial.SerialException, OSError) as error:
                raise PortError(f"could not close {self.url}: {error}.") from error

    # --- exchanges -----------------------------------------------------

    def exchange(self, command: p.Command) -> p.Reply:
        """Send one command and return its typed reply (retrying as needed)."""
        return self._run([command])[0]

    def pipeline(self, commands: Iterable[p.Command]) -> list[p.Reply]:
        """Send several commands back to back and return their replies, in
        command order. Replies are matched in order; the commands whose
        replies are missing, garbled or ambiguous are resent together, in
        order, with every setter after them, up to ``retries`` times (see
        :meth:`khepera.protocol.ReplyMatcher.to_resend`)."""
        return self._run(list(commands))

    exchange_many = pipeline

    def _run(self, commands: Sequence[p.Command], retries: int | None = None,
             closing: bool = False) -> list[p.Reply]:
        if self._closed and not closing:
            raise PortError(f"the connection to {self.url} is closed.")
        for command in commands:
            if not isinstance(command, p.Command):
                raise TypeError(f"the driver sends khepera.protocol.Command objects (made by "
                                f"khepera.protocol.build), not {command!r}")
        retries = self.retries if retries is None else retries
        self.stats.commands += len(commands)
        # Strict: each read-only command is followed by its copies; ``first[i]``
        # is where command i of the caller's list went.
        sent: list[p.Command] = []
        first: list[int] = []
        for command in commands:
            first.append(len(sent))
            sent.append(command)
            if self.strict and not closing and command.letter in READ_ONLY:
                sent += [command] * (self.strict_copies - 1)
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
                self._reapply_settings()
            timeouts_before = self.stats.timeouts
            matcher, resets = self._attempt(batch, seen, settle=attempts == 1)
            if resets and not closing:
                # The robot restarted during this batch: what it had done of
                # the batch is undone, and replies after the banner describe
                # the reset robot. Re-apply the settings (unless this batch
                # is that re-application), then send the whole batch again.
                self._reset_pending = not self._reapplying
                restarted = UnexpectedLine(f"{self.url} restarted (a reset banner) during "
                                           f"the batch", port=self.url)
                replies = [None] * count
                failures = [failure or restarted for failure in failures]
                todo = list(range(count))
                continue
            resend = matcher.to_resend()
            for k, index in enumerate(todo):
                replies[index] = matcher.replies[k]
                failures[index] = matcher.failures[k]
            if self.strict:
                todo = self._agree(sent, first, todo, [todo[k] for k in resend], replies,
                                   failures)
                if (todo and self.stats.timeouts == timeouts_before
                        and budget < retries + STRICT_EXTRA_ROUNDS):
                    # Every line came, some damaged or disagreeing: a noisy
                    # line, not a silent robot. Strict mode needs every copy
                    # intact, so it gets more rounds; each costs wire time
                    # only, never a deadline.
                    budget += 1
            else:
                todo = [todo[k] for k in resend]
        if todo:
            index = todo[0]
            raise self._failure(sent[index], failures[index], attempts, bytes(seen),
                                others=len({sent[i] for i in todo}) - 1)
        if not closing and not self._reapplying:
            self._remember_settings(commands)
        return [replies[i] for i in first]  # type: ignore[misc]

    def _agree(self, sent: list[p.Command], first: list[int], sent_now: list[int],
               resend: list[int], replies: list[p.Reply | None],
               failures: list[ProtocolError | None]) -> list[int]:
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
            if not (index + copies <= len(sent)
                    and all(sent[i] is sent[index] for i in group)):
                continue  # not a doubled reading
            if index not in sent_now_set:
                continue  # taken in an earlier attempt
            values = [replies[i] for i in group if replies[i] is not None]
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
                    f"{', '.join(map(str, values))})", command=sent[index].encode(),
                    port=self.url)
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
        gap = self.wire_time(len(command.encode()) + p.max_reply_length(command)) \
            + COUNTER_GAP_SLACK_S
        spread = math.ceil(COUNTER_PULSES_PER_S * gap) * (len(values) - 1)
        for wheel in ("left", "right"):
            counts = [getattr(v, wheel) for v in values]
            steps = [b - a for a, b in zip(counts, counts[1:])]
            if not (all(s >= 0 for s in steps) or all(s <= 0 for s in steps)):
                return None
            if abs(counts[-1] - counts[0]) > spread:
                return None
        pair = next((a for a, b in zip(values, values[1:]) if a == b), None)
        if pair is None:
            return None
        # Plausibility against the last counters strict mode took: a wheel
        # cannot count faster than the top speed. This is what catches the
        # same digit lost in every copy (299918 read as 29918 three times:
        # a run of equal digits gives the same damage from each of them).
        now = self.clock.now()
        if self._last_counters is not None:
            then, last = self._last_counters
            bound = COUNTER_PULSES_PER_S * max(0.0, now - then) + spread
            for wheel in ("left", "right"):
                step = (getattr(pair, wheel) - getattr(last, wheel)) % 2**32
                if min(step, 2**32 - step) > bound:
                    return None
        self._last_counters = (now, pair)
        return pair

    # --- settings kept across robot resets ------------------------------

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
                self._last_counters = (self.clock.now(), p.Position(*command.args))
            elif letter == "L":
                led, action = command.args
                state = 1 - self._leds[led] if action == p.LED_TOGGLE else action
                self._leds[led] = state
                self._settings[("L", led)] = p.build("L", led, state)

    @property
    def settings(self) -> list[p.Command]:
        """The commands the driver re-applies after a robot reset, in order."""
        motion = self._settings.get("motion")
        kept = [c for key, c in self._settings.items() if key != "motion"]
        return kept + ([motion] if motion is not None else [])

    def _reapply_settings(self) -> None:
        """After a reset: the power-on state is the robot's, the settings
        the driver has set are re-applied (then the caller's batch)."""
        self._reset_pending = False
        self._last_counters = None   # the reset zeroed the counters
        commands = self.settings
        log.warning("%s restarted (reset banner); re-applying %s", self.url,
                    ", ".join(str(c) for c in commands) or "nothing (no settings were set)")
        self._leds = [state if ("L", led) in self._settings else p.LED_OFF
                      for led, state in enumerate(self._leds)]
        self.stats.state_reapplied += 1
        if not commands:
            return
        self._reapplying = True
        try:
            self._run(commands)
        finally:
            self._reapplying = False

    def _attempt(self, batch: list[p.Command], seen: bytearray,
                 settle: bool = False) -> tuple[p.ReplyMatcher, int]:
        """Drain (first letting owed replies arrive, if ``settle``), send
        ``batch`` back to back, match lines until every reply is in, nothing
        more is due, or the deadline passes. Returns the matcher and the
        number of reset banners seen. Late replies to an earlier attempt of
        the same batch are replies to the same commands, so only a new batch
        settles."""
        resets = self._drain(settle)
        data = b"".join(command.encode() for command in batch)
        self._write(data, batch[0])
        self.stats.sent += len(batch)
        wire_bytes = len(data) + sum(p.max_reply_length(c) for c in batch)
        deadline = self.clock.now() + self.timeout + self.wire_time(wire_bytes)
        matcher = p.ReplyMatcher(batch)
        discarded_before = self._framer.discarded_lines
        line_budget = LINES_PER_COMMAND * len(batch) + 4
        lines = 0
        quiet = SETTLE_QUIET_S + self.wire_time(MAX_REPLY_BYTES)
        timed_out = False
        # Every command is answered by one line: once as many lines as
        # commands were matched or charged (not counting stray replies to
        # earlier commands), nothing more is due even if the matcher still
        # waits for a reply that came damaged.
        while (not matcher.finished and line_budget > 0
               and lines - matcher.stray_lines < len(batch)):
            line = self._read_line(deadline, seen, batch[0], lambda: self._bytes_due(batch, matcher))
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
            # way. Let them pass before anything is resent, or the resend
            # would be answered by them, one reply behind, ever after.
            while passed < line_budget:
                until = min(deadline, self.clock.now() + quiet)
                line = self._read_line(until, seen, batch[0])
                if line is None:
                    break
                passed += 1
                resets += is_reset_banner(line)
        self._owed += max(0, len(batch) - lines - passed)
        self.stats.discarded_lines += (matcher.garbage_lines + matcher.banner_lines
                                       + matcher.stray_lines + passed
                                       + self._framer.discarded_lines - discarded_before)
        self.stats.resets_seen += resets
        self.stats.refusals += matcher.refusals
        return matcher, resets

    def _bytes_due(self, batch: list[p.Command], matcher: p.ReplyMatcher) -> int:
        """Bytes certainly still to come before the next line is complete
        (:func:`khepera.protocol.bytes_due`): waiting for them in one read
        costs one wake-up instead of one per byte, which is what lets the
        loop approach the line rate at 115200 baud."""
        unanswered = matcher.unanswered()
        if not unanswered:
            return 1
        return p.bytes_due(batch[unanswered[0]], self._framer.pending)

    def wire_time(self, nbytes: int) -> float:
        """Seconds ``nbytes`` take on the wire at this baud rate (8N2)."""
        return nbytes * p.BITS_PER_BYTE / self.baudrate

    def _drain(self, settle: bool = False) -> int:
        """Drop stale input: late replies, a partial line, a banner. A
        banner among them still means the robot restarted (between two
        batches), so the stale lines are looked at before they go. When
        replies went missing before, first wait for the line to go quiet
        (:meth:`_settle`). Returns the number of reset banners dropped."""
        try:
            stale = self._settle() if settle and self._owed else b""
            waiting = self.port.in_waiting
            stale += self.port.read(waiting) if waiting else b""
            self.port.reset_input_buffer()
        except (serial.SerialException, OSError) as error:
            raise PortError(f"lost the port {self.url}: {error}.") from error
        self.stats.drained_bytes += (len(stale) + len(self._framer.pending)
                                     + sum(len(line) + 2 for line in self._lines))
        lines = self._lines + (self._framer.feed(stale) if stale else [])
        self._framer.clear()
        self._lines = []
        self.stats.discarded_lines += len(lines)
        return sum(1 for line in lines if is_reset_banner(line))

    def _settle(self) -> bytes:
        """Read until the line has been quiet for one longest reply's time
        plus :data:`SETTLE_QUIET_S`, at most for the owed replies' time on
        the wire plus the timeout; return what came (to be dropped).

        A robot that stalled holds every copy of a resent command and
        answers them all when it wakes: their replies are identical in
        shape to the next batch's, so only their timing tells them apart.
        A live robot sends queued replies back to back, so a quiet line
        means they are all in (or lost)."""
        self.stats.settles += 1
        quiet = SETTLE_QUIET_S + self.wire_time(MAX_REPLY_BYTES)
        limit = self.clock.now() + self.timeout + self.wire_time(
            self._owed * MAX_REPLY_BYTES)
        received = bytearray()
        while (remaining := limit - self.clock.now()) > 0:
            self.port.timeout = min(quiet, remaining)
            data = self.port.read(max(1, self.port.in_waiting))
            if not data:
                break
            received += data
        self._owed = 0
        return bytes(received)

    def _write(self, data: bytes, command: p.Command) -> None:
        try:
            self.port.write(data)
        except (serial.SerialException, OSError) as error:
            raise PortError(f"lost the port {self.url} while sending {command}: {error}.") \
                from error

    def _read_line(self, deadline: float, seen: bytearray, command: p.Command,
                   due: Callable[[], int] = lambda: 1) -> bytes | None:
        """The next complete line, or None at the deadline. Reads what is
        waiting, or blocks for ``due()`` bytes (those certainly still to
        come) with the port's timeout set to the time left, so the deadline
        holds however the bytes trickle in.

        A reply (a line starting with a lower-case letter) that has its CR
        but whose LF does not follow within two byte
        times (plus :data:`LF_GRACE_S`) is complete: the LF was lost on the
        wire, and waiting for the deadline would only cost a resend. (An LF
        that comes later is an empty line, which the framer skips; a CR
        inside a line is followed by more bytes at once, and the line is
        refused as not text.)"""
        while not self._lines:
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                return None
            try:
                waiting = self.port.in_waiting
                pending = self._framer.pending
                if not waiting and pending.endswith(b"\r") and pending[:1].islower():
                    self.port.timeout = min(remaining, self.wire_time(2) + LF_GRACE_S)
                    data = self.port.read(1)
                    if not data:
                        self.stats.lost_line_feeds += 1
                        data = b"\n"
                elif waiting:
                    data = self.port.read(waiting)
                else:
                    # Bytes due come at the line rate; when they do not (a
                    # lost comma makes the count of fields, so of bytes due,
                    # wrong), look again rather than sleep to the deadline.
                    want = due()
                    self.port.timeout = min(remaining, self.wire_time(want) + READ_SLACK_S)
                    data = self.port.read(want)
            except (serial.SerialException, OSError) as error:
                raise PortError(f"lost the port {self.url} while waiting for the reply to "
                                f"{command}: {error}.") from error
            if data:
                if len(seen) < SEEN_LIMIT:
                    seen += data[:SEEN_LIMIT - len(seen)]
                for line in self._framer.feed(data):
                    self._lines += _LOST_LF.split(line)
        return self._lines.pop(0)

    def _failure(self, command: p.Command, failure: ProtocolError | None, attempts: int,
                 seen: bytes, others: int = 0) -> KheperaError:
        tries = f"{attempts} attempt{'s' if attempts != 1 else ''}"
        if others:
            tries += f" (and {others} more command{'s' if others != 1 else ''} of the batch failed)"
        if isinstance(failure, CommandRefused):
            text = (failure.line or b"").strip().decode("ascii", "replace")
            return CommandRefused(f"{self.url} refused {command} ({text!r}) after {tries}.",
                                  command=command.encode(), line=failure.line, port=self.url)
        if failure is not None:
            # A strict-mode disagreement has no line of its own: the replies
            # were well formed, so the baud rate is not the suspect.
            hint = " (wrong baud rate, or not a Khepera?)" if failure.line is not None \
                else " (a noisy line: check the cable and its length)"
            return ProtocolError(
                f"no valid reply to {command} from {self.url} after {tries}: {failure}{hint}.",
                command=command.encode(), line=failure.line, port=self.url)
        if not seen:
            what = "nothing came back (is the robot on, and the cable in?)"
        elif b"\n" not in seen:
            what = (f"{len(seen)} bytes came back but no complete line, starting "
                    f"{p._show(seen, 24)} (wrong baud rate, or not a Khepera?)")
        else:
            what = f"bytes seen: {p._show(seen, 48)}"
        return KheperaTimeout(
            f"no reply to {command} from {self.url} within {self.timeout:g} s, {tries}; "
            f"{what}.", command=command.encode(), seen=seen, port=self.url)

    # --- the command set -------------------------------------------------

    def set_speed(self, left: int, right: int) -> None:
        """``D``: wheel speeds, pulses per 10 ms (-127..127, 1 ~ 8 mm/s)."""
        self.exchange(p.build("D", left, right))

    def stop(self) -> None:
        """``D,0,0``."""
        self.exchange(STOP)

    def read_speed(self) -> p.Speed:
        """``E``: measured wheel speeds, pulses per 10 ms."""
        return self.exchange(p.build("E"))  # type: ignore[return-value]

    def read_proximity(self) -> p.Proximity:
        """``N``: the eight IR proximity values, 0..1023, higher = closer."""
        return self.exchange(p.build("N"))  # type: ignore[return-value]

    def read_ambient(self) -> p.Ambient:
        """``O``: the eight ambient-light values, 0..1023, lower = brighter."""
        return self.exchange(p.build("O"))  # type: ignore[return-value]

    def read_position(self) -> p.Position:
        """``H``: the wheel position counters, pulses (~12 per mm)."""
        return self.exchange(p.build("H"))  # type: ignore[return-value]

    def set_position(self, left: int, right: int) -> None:
        """``G``: set the 32-bit position counters, pulses."""
        self.exchange(p.build("G", left, right))

    def move_to(self, left: int, right: int) -> None:
        """``C``: position-mode targets, pulses (+-(2^23-2))."""
        self.exchange(p.build("C", left, right))

    def motion_status(self) -> p.MotionStatus:
        """``K``: on target, mode (0 speed, 1 position), error, per wheel."""
        return self.exchange(p.build("K"))  # type: ignore[return-value]

    def set_led(self, led: int, action: int) -> None:
        """``L``: LED 0 or 1; action 0 off, 1 on, 2 toggle."""
        self.exchange(p.build("L", led, action))

    def version(self) -> p.Versions:
        """``B``: the BIOS and protocol versions."""
        return self.exchange(p.build("B"))  # type: ignore[return-value]

    def read_adc(self, channel: int) -> p.AdcValue:
        """``I``: A/D channel 0..5, counts 0..1023 (0..4.096 V)."""
        return self.exchange(p.build("I", channel))  # type: ignore[return-value]

    def set_pwm(self, left: int, right: int) -> None:
        """``P``: direct motor PWM, -255..255."""
        self.exchange(p.build("P", left, right))

    def set_speed_pid(self, kp: int, ki: int, kd: int) -> None:
        """``A``: speed controller gains (default 3800, 800, 100)."""
        self.exchange(p.build("A", kp, ki, kd))

    def set_position_pid(self, kp: int, ki: int, kd: int) -> None:
        """``F``: position controller gains (default 3000, 20, 4000)."""
        self.exchange(p.build("F", kp, ki, kd))

    def set_profile(self, max_speed_left: int, acceleration_left: int,
                    max_speed_right: int, acceleration_right: int) -> None:
        """``J``: position-mode speed profile (default 20, 64, 20, 64):
        maximum speed, pulses per 10 ms; acceleration, 1/256 pulse per
        10 ms per 10 ms."""
        self.exchange(p.build("J", max_speed_left, acceleration_left,
                              max_speed_right, acceleration_right))

    def read_bus(self, address: int) -> p.BusByte:
        """``R``: read the extension bus at ``address`` (0..63)."""
        return self.exchange(p.build("R", address))  # type: ignore[return-value]

    def write_bus(self, data: int, address: int) -> None:
        """``W``: write byte ``data`` to the extension bus at ``address``."""
        self.exchange(p.build("W", data, address))

    def turret(self, turret: int, letter: str, *args: int) -> p.TurretReply:
        """``T``: pass command ``letter`` with ``args`` to turret ``turret``
        (1 gripper, 2 K213 camera, 4 radio)."""
        return self.exchange(p.build_turret(turret, letter, *args))  # type: ignore[return-value]


def stop_motors_on_signals(robot: Khepera,
                           signals: Sequence[int] | None = None) -> Callable[[], None]:
    """Install handlers that stop the motors at once and then unwind.

    On SIGINT the handler writes ``D,0,0`` and raises KeyboardInterrupt; on
    SIGTERM (and SIGHUP where it exists) it writes ``D,0,0`` and raises
    SystemExit(128 + signal number). Either unwinds ``with Khepera(...)``
    blocks, whose exit stops the motors again, properly acknowledged. The
    immediate write is raw (no reply awaited), so it is safe even when the
    signal lands in the middle of an exchange. Call from the main thread.
    Returns a function that restores the previous handlers.
    """
    if signals is None:
        signals = [signal.SIGINT, signal.SIGTERM]
        if hasattr(signal, "SIGHUP"):
            signals.append(signal.SIGHUP)

    def handler(signum: int, frame) -> None:
        try:
            robot.port.write(STOP.encode())
        except (serial.SerialException, OSError) as error:
            log.warning("could not stop the motors on %s at signal %d: %s",
                        robot.url, signum, error)
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    previous = {signum: signal.signal(signum, handler) for signum in signals}

    def restore() -> None:
        for signum, old in previous.items():
            signal.signal(signum, old)

    return restore


def probe(url: str, baud_rates: Sequence[int] | None = None,
          timeout: float = 0.3, retries: int = 1) -> tuple[int, p.Versions]:
    """Find the baud rate of the robot on ``url``: try ``B`` at each rate of
    ``baud_rates`` (default :data:`khepera.protocol.BAUD_RATES`, 38400
    first) and return (baud rate, versions) for the first that answers.

    Raises PortError if the port cannot be opened, or KheperaTimeout /
    ProtocolError (one sentence naming every rate tried) if nothing answered.
    """
    if baud_rates is None:
        baud_rates = (p.DEFAULT_BAUD,) + tuple(b for b in p.BAUD_RATES if b != p.DEFAULT_BAUD)
    outcomes: list[str] = []
    garbled = False
    for baudrate in baud_rates:
        robot = Khepera(url, baudrate=baudrate, timeout=timeout, retries=retries)
        try:
            # No D,0,0 on the way out at a wrong rate: it would be garbage.
            versions = robot.version()
        except KheperaTimeout:
            outcomes.append(f"{baudrate}: silence")
        except ProtocolError as error:
            garbled = True
            outcomes.append(f"{baudrate}: {p._show(error.line or b'', 24)}")
        else:
            robot.close()
            return baudrate, versions
        finally:
            if not robot.closed:
                robot._closed = True
                robot.port.close()
    message = (f"no Khepera answered B on {url} at any baud rate tried "
               f"({'; '.join(outcomes)}); check the cable, the power and the mode switch.")
    if garbled:
        raise ProtocolError(message, command=b"B\r", port=url)
    raise KheperaTimeout(message, command=b"B\r", port=url)
