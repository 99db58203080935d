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
    DEFAULT_TIMEOUT,
    LINES_PER_COMMAND,
    MAX_REPLY_BYTES,
    READ_ONLY,
    SETTLE_QUIET_S,
    STRICT_COPIES,
    STRICT_EXTRA_ROUNDS,
    Statistics,
    is_reset_banner,
    retries_for,
)
from khepera.connection.strict import _StrictAgreement
from khepera.errors import (
    CommandRefused,
    ConfigError,
    KheperaError,
    KheperaTimeout,
    ProtocolError,
    UnexpectedLine,
)

log = logging.getLogger("khepera.robot")


class Connection(_StrictAgreement):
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
        strict = self.strict and not closing
        sent, first = self._with_copies(commands, strict)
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
        return self._taken(sent, first, replies)

    def _with_copies(
        self, commands: list[p.Command], strict: bool
    ) -> tuple[list[p.Command], list[int]]:
        """The commands to send and, ``first[i]``, where command i of the
        caller's list went: under ``strict``, each read-only command is
        followed by its copies."""
        sent: list[p.Command] = []
        first: list[int] = []
        for command in commands:
            first.append(len(sent))
            sent.append(command)
            if strict and command.letter in READ_ONLY:
                sent += [command] * (self.strict_copies - 1)
        return sent, first

    def _taken(
        self, sent: list[p.Command], first: list[int], replies: list[p.Reply | None]
    ) -> list[p.Reply]:
        """The reply to each command of the caller's list (its first copy's)."""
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
