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

>>> with Khepera("sim://?realtime=0") as robot:      # doctest: +SKIP
...     robot.set_speed(5, 5)
...     robot.read_proximity().values
(0, 0, 0, 0, 0, 0, 0, 0)
"""

from __future__ import annotations

import logging
import math
import signal
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import serial

from khepera import protocol as p
from khepera.clock import Clock, WallClock
from khepera.errors import (CommandRefused, ConfigError, KheperaError, KheperaTimeout,
                            PortError, ProtocolError)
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


@dataclass
class Statistics:
    """Counters of the driver's exchanges since the port was opened.

    ``commands``: commands asked for (each once, however often sent);
    ``sent``: commands written, resends included; ``retries``: resends;
    ``timeouts``: attempts that ended at their deadline with replies missing;
    ``discarded_lines``: lines thrown away (garbage, banners, stray replies,
    over-long lines); ``resets_seen``: banner lines (the robot restarted);
    ``refusals``: ``z,`` lines; ``drained_bytes``: stale input dropped
    before sending.
    """

    commands: int = 0
    sent: int = 0
    retries: int = 0
    timeouts: int = 0
    discarded_lines: int = 0
    resets_seen: int = 0
    refusals: int = 0
    drained_bytes: int = 0


class Khepera:
    """A Khepera II on a serial port.

    ``url``: a device path (``/dev/ttyUSB0``, ``COM3``) or any pyserial URL
    (``socket://host:port``, ``rfc2217://``, ``loop://``, ``sim://``), opened
    at ``baudrate`` with 8 data bits, no parity, 2 stop bits. ``timeout``:
    seconds allowed for each reply (plus its time on the wire at
    ``baudrate``); ``retries``: resends after a failed attempt. ``port``: an
    already open pyserial-like port to use instead of opening ``url``.

    Use it as a context manager: leaving the block, by error or Ctrl-C too,
    stops the motors (``D,0,0``) before the port closes.
    """

    def __init__(self, url: str, baudrate: int = p.DEFAULT_BAUD,
                 timeout: float = DEFAULT_TIMEOUT, retries: int = DEFAULT_RETRIES, *,
                 port: serial.SerialBase | None = None):
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise ConfigError(f"the reply timeout must be a positive number of seconds, "
                              f"not {timeout!r}.")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ConfigError(f"retries must be a whole number >= 0, not {retries!r}.")
        if isinstance(baudrate, bool) or not isinstance(baudrate, int) or baudrate <= 0:
            raise ConfigError(f"the baud rate must be a positive whole number, not {baudrate!r}.")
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
        count = len(commands)
        replies: list[p.Reply | None] = [None] * count
        failures: list[ProtocolError | None] = [None] * count
        todo = list(range(count))
        seen = bytearray()
        self.stats.commands += count
        attempts = 0
        while todo and attempts <= retries:
            if attempts:
                self.stats.retries += len(todo)
            attempts += 1
            batch = [commands[i] for i in todo]
            seen = bytearray()
            matcher = self._attempt(batch, seen)
            resend = matcher.to_resend()
            for k, index in enumerate(todo):
                replies[index] = matcher.replies[k]
                failures[index] = matcher.failures[k]
            todo = [todo[k] for k in resend]
        if todo:
            first = todo[0]
            raise self._failure(commands[first], failures[first], attempts, bytes(seen),
                                others=len(todo) - 1)
        return replies  # type: ignore[return-value]

    def _attempt(self, batch: list[p.Command], seen: bytearray) -> p.ReplyMatcher:
        """Drain, send ``batch`` back to back, match lines until every reply
        is in, nothing more is due, or the deadline passes."""
        self._drain()
        data = b"".join(command.encode() for command in batch)
        self._write(data, batch[0])
        self.stats.sent += len(batch)
        wire_bytes = len(data) + sum(p.max_reply_length(c) for c in batch)
        deadline = self.clock.now() + self.timeout + self.wire_time(wire_bytes)
        matcher = p.ReplyMatcher(batch)
        discarded_before = self._framer.discarded_lines
        line_budget = LINES_PER_COMMAND * len(batch) + 4
        while not matcher.finished and line_budget > 0:
            line = self._read_line(deadline, seen, batch[0], lambda: self._bytes_due(batch, matcher))
            if line is None:
                self.stats.timeouts += 1
                break
            line_budget -= 1
            matcher.feed(line)
        self.stats.discarded_lines += (matcher.garbage_lines + matcher.banner_lines
                                       + matcher.stray_lines
                                       + self._framer.discarded_lines - discarded_before)
        self.stats.resets_seen += matcher.banner_lines
        self.stats.refusals += matcher.refusals
        return matcher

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

    def _drain(self) -> None:
        """Drop stale input: late replies, a partial line, a banner."""
        try:
            waiting = self.port.in_waiting
            self.port.reset_input_buffer()
        except (serial.SerialException, OSError) as error:
            raise PortError(f"lost the port {self.url}: {error}.") from error
        self.stats.drained_bytes += (waiting + len(self._framer.clear())
                                     + sum(len(line) + 2 for line in self._lines))
        self.stats.discarded_lines += len(self._lines)
        self._lines.clear()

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
        holds however the bytes trickle in."""
        while not self._lines:
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                return None
            try:
                waiting = self.port.in_waiting
                if not waiting:
                    self.port.timeout = remaining
                data = self.port.read(waiting or due())
            except (serial.SerialException, OSError) as error:
                raise PortError(f"lost the port {self.url} while waiting for the reply to "
                                f"{command}: {error}.") from error
            if data:
                if len(seen) < SEEN_LIMIT:
                    seen += data[:SEEN_LIMIT - len(seen)]
                self._lines.extend(self._framer.feed(data))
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
            return ProtocolError(
                f"no valid reply to {command} from {self.url} after {tries}: {failure} "
                f"(wrong baud rate, or not a Khepera?).",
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
