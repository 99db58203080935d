"""The Khepera II driver: typed commands over any pyserial port, made robust.

:class:`Khepera` is the thin pump around a port for the sans-I/O
:class:`khepera.connection.Connection`, which holds every rule of the link:
it says what to write and how long to read, is given the bytes that came
and the time on the driver's clock, and answers with the typed replies or
a typed error. Every exchange is bounded: on garbage, a partial line, a
banner or a timeout the connection drains the input and resends (every
command of the protocol is idempotent), up to ``retries`` times (by
default sized from the line's timing to ride out 2 s of silence), then
gives up with an error naming the port, the command and the bytes seen.
Deadlines use the port's clock when it has one (``port.clock``: the
simulated robot in virtual time), so a timeout on a simulated port costs no
wall time; the port's own timeout is set only when the wait changes.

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

The simulated robot without a world (``arena=none``: constant readings), in
virtual time; leaving the block sends ``D,0,0``:

>>> with Khepera("sim://?realtime=0&arena=none") as robot:
...     robot.set_speed(5, 5)
...     robot.read_proximity().values
(40, 35, 50, 45, 30, 40, 25, 35)
"""

from __future__ import annotations

import logging
import signal
from types import FrameType, TracebackType
from typing import Any, TypeVar
from collections.abc import Callable, Iterable, Sequence

import serial

from khepera import protocol as p
from khepera.clock import Clock, WallClock
from khepera.connection import (
    DEFAULT_TIMEOUT,
    READ_ONLY,
    STRICT_COPIES,
    Connection,
    Drain,
    Failed,
    Read,
    Replies,
    Statistics,
    Write,
    is_reset_banner,
    strict_fits,
    strict_stage_seconds,
)
from khepera.errors import ConfigError, KheperaError, KheperaTimeout, PortError, ProtocolError
from khepera.ports import SerialPort, open_port

log = logging.getLogger(__name__)

#: None: retries are sized per batch from the line's timing so that a
#: silence of :data:`khepera.connection.RIDE_OUT_S` is ridden out
#: (:func:`khepera.connection.retries_for`; 5 for a stage at 38400 baud).
DEFAULT_RETRIES: int | None = None
STOP = p.build("D", 0, 0)
_R = TypeVar(
    "_R",
    p.Ack,
    p.Versions,
    p.Speed,
    p.Position,
    p.Proximity,
    p.Ambient,
    p.MotionStatus,
    p.AdcValue,
    p.BusByte,
    p.TurretReply,
)

__all__ = [
    "Khepera",
    "Statistics",
    "probe",
    "stop_motors_on_signals",
    "write_stop",
    "SignalStop",
    "is_reset_banner",
    "DEFAULT_TIMEOUT",
    "DEFAULT_RETRIES",
    "READ_ONLY",
    "STRICT_COPIES",
    "STOP",
]


class Khepera:
    """A Khepera II on a serial port.

    ``url``: a device path (``/dev/ttyUSB0``, ``COM3``) or any pyserial URL
    (``socket://host:port``, ``rfc2217://``, ``loop://``, ``sim://``), opened
    at ``baudrate`` with 8 data bits, no parity, 2 stop bits. ``timeout``:
    seconds allowed for each reply (plus its time on the wire at
    ``baudrate``); ``retries``: resends after a failed attempt, or None
    (the default) to size them from the line's timing so that a robot
    silent for 2 s is ridden out. ``port``: an already open pyserial-like
    port to use instead of opening ``url``. ``strict``: send every
    read-only command ``strict_copies`` times back to back and take it only
    when all replies arrived intact and agree (see the module docstring);
    it costs ``strict_copies - 1`` more replies per reading on the wire.
    ``strict=None``: strict unless a stage period is declared
    (:meth:`plan_stage`, which the sensor-motor loop calls) that a strict
    stage does not fit in at this baud rate; the command line's default.

    Use it as a context manager: leaving the block, by error or Ctrl-C too,
    stops the motors (``D,0,0``) before the port closes.

    The protocol logic is :class:`khepera.connection.Connection`; this class
    is the pump that carries its events to and from the port. The port's
    timeout is set only when the wait asked for changes (on a real port each
    setting is a terminal reconfiguration): once, then at the end of an
    attempt that timed out.
    """

    def __init__(
        self,
        url: str,
        baudrate: int = p.DEFAULT_BAUD,
        timeout: float = DEFAULT_TIMEOUT,
        retries: int | None = DEFAULT_RETRIES,
        *,
        port: SerialPort | None = None,
        strict: bool | None = False,
        strict_copies: int = STRICT_COPIES,
    ):
        if strict is not None and not isinstance(strict, bool):
            raise ConfigError(
                f"strict must be True, False or None (by the stage rate), not {strict!r}."
            )
        self.connection = Connection(
            baudrate,
            timeout,
            retries,
            strict=True if strict is None else strict,
            strict_copies=strict_copies,
            name=url,
        )
        self.url = url
        #: The strict mode asked for: True, False, or None (by the stage rate).
        self.strict_requested = strict
        #: Why strict reading is on or off, in one sentence (for a display).
        self.strict_note = (
            "strict reading on (--strict)"
            if strict
            else "strict reading off"
            if strict is False
            else "strict reading on (no stage rate declared)"
        )
        self.port = port if port is not None else open_port(url, baudrate=baudrate, timeout=timeout)
        self.clock: Clock = getattr(self.port, "clock", None) or WallClock()
        self._closed = False
        # The port whose timeout this driver last set, and to what: the
        # timeout is assigned only when it changes (or the port was swapped).
        self._timed_port: object = None
        self._port_timeout: float | None = None

    # --- the connection's settings ---------------------------------------------

    @property
    def stats(self) -> Statistics:
        """Counters of the exchanges since the port was opened."""
        return self.connection.stats

    @property
    def strict(self) -> bool:
        """Whether readings are taken in strict mode now."""
        return self.connection.strict

    @strict.setter
    def strict(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise ConfigError(f"strict must be True or False, not {value!r}.")
        self.connection.strict = value
        self.strict_requested = value

    @property
    def strict_copies(self) -> int:
        return self.connection.strict_copies

    @property
    def baudrate(self) -> int:
        return self.connection.baudrate

    @property
    def timeout(self) -> float:
        return self.connection.timeout

    @property
    def retries(self) -> int | None:
        """Resends per exchange, or None: sized from the line's timing."""
        return self.connection.retries

    @retries.setter
    def retries(self, value: int | None) -> None:
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int) or value < 0
        ):
            raise ConfigError(f"retries must be a whole number >= 0, not {value!r}.")
        self.connection.retries = value

    @property
    def settings(self) -> list[p.Command]:
        """The commands the driver re-applies after a robot reset, in order."""
        return self.connection.settings

    def wire_time(self, nbytes: int) -> float:
        """Seconds ``nbytes`` take on the wire at this baud rate (8N2)."""
        return self.connection.wire_time(nbytes)

    def plan_stage(self, commands: Sequence[p.Command], period_s: float) -> bool:
        """Declare the batch a fixed-rate loop will send every ``period_s``
        seconds. With ``strict=None`` strict reading is turned on when a
        strict exchange of ``commands`` fits in the period at this baud rate
        (:func:`khepera.connection.strict_fits`), off otherwise, with a
        warning that says why. Returns whether strict reading is on."""
        if self.strict_requested is not None:
            return self.connection.strict
        seconds = strict_stage_seconds(commands, self.baudrate, self.strict_copies)
        fits = strict_fits(commands, self.baudrate, period_s, self.strict_copies)
        self.connection.strict = fits
        if fits:
            self.strict_note = (
                f"strict reading on: a strict stage takes at most "
                f"{seconds * 1000:.0f} ms of the {period_s * 1000:.0f} ms "
                f"period at {self.baudrate} baud"
            )
        else:
            self.strict_note = (
                f"strict reading OFF: a strict stage would take up to "
                f"{seconds * 1000:.0f} ms on the wire at {self.baudrate} baud, "
                f"more than the {period_s * 1000:.0f} ms period, so a "
                f"damaged digit can pass (--strict forces it on; "
                f"docs/reliability.md)"
            )
            log.warning("%s: %s.", self.url, self.strict_note)
        return fits

    # --- context management --------------------------------------------

    def __enter__(self) -> Khepera:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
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
            log.log(
                logging.INFO if quiet else logging.WARNING,
                "could not stop the motors on %s before closing: %s",
                self.url,
                error,
            )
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

    def _reading(self, command: p.Command, kind: type[_R]) -> _R:
        """The reply to ``command``, which the codec parsed as ``kind``."""
        reply = self.exchange(command)
        if not isinstance(reply, kind):  # the codec parses by the command's letter
            raise ProtocolError(
                f"{self.url} answered {command} with {reply!r}",
                command=command.encode(),
                port=self.url,
            )
        return reply

    def _run(
        self, commands: Sequence[p.Command], retries: int | None = None, closing: bool = False
    ) -> list[p.Reply]:
        """Pump one exchange of the connection through the port."""
        if self._closed and not closing:
            raise PortError(f"the connection to {self.url} is closed.")
        link = self.connection
        now = self.clock.now
        link.send(commands, now(), retries=retries, closing=closing)
        next_event, receive_data = link.next_event, link.receive_data
        try:
            while True:
                event = next_event(now())
                if isinstance(event, Read):  # the most frequent event first
                    # What _read does, inlined: a stage is read in several
                    # reads (bytes_due's pieces), each through this loop.
                    port = self.port
                    try:
                        if port is not self._timed_port or event.timeout != self._port_timeout:
                            self._set_timeout(event.timeout)
                        data = port.read(max(event.size, port.in_waiting))
                    except (serial.SerialException, OSError) as error:
                        raise self._lost_port(event, error) from error
                    receive_data(data, now())
                elif isinstance(event, Write):
                    self._write(event.data, event.command)
                elif isinstance(event, Drain):
                    link.receive_data(self._drain(), self.clock.now())
                elif isinstance(event, Replies):
                    return event.replies
                elif isinstance(event, Failed):
                    raise event.error
        finally:
            # A port error or a signal left the exchange half done.
            link.abandon()

    def _write(self, data: bytes, command: p.Command) -> None:
        try:
            self.port.write(data)
        except (serial.SerialException, OSError) as error:
            raise PortError(
                f"lost the port {self.url} while sending {command}: {error}."
            ) from error

    def _set_timeout(self, seconds: float) -> None:
        if self.port is not self._timed_port or seconds != self._port_timeout:
            self.port.timeout = seconds
            self._timed_port = self.port
            self._port_timeout = seconds

    def _lost_port(self, event: Read, error: Exception) -> PortError:
        """The error of a :class:`Read` (up to ``event.size`` bytes, or all
        already waiting, waiting at most ``event.timeout`` seconds: see
        :meth:`_run`) that the port failed."""
        what = f" while waiting for the reply to {event.command}" if event.command else ""
        return PortError(f"lost the port {self.url}{what}: {error}.")

    def _drain(self) -> bytes:
        """What is waiting now, without waiting; the input buffer emptied."""
        try:
            waiting = self.port.in_waiting
            stale = self.port.read(waiting) if waiting else b""
            self.port.reset_input_buffer()
        except (serial.SerialException, OSError) as error:
            raise PortError(f"lost the port {self.url}: {error}.") from error
        return stale

    # --- the command set -------------------------------------------------

    def set_speed(self, left: int, right: int) -> None:
        """``D``: wheel speeds, pulses per 10 ms (-127..127, 1 ~ 8 mm/s)."""
        self.exchange(p.build("D", left, right))

    def stop(self) -> None:
        """``D,0,0``."""
        self.exchange(STOP)

    def read_speed(self) -> p.Speed:
        """``E``: measured wheel speeds, pulses per 10 ms."""
        return self._reading(p.build("E"), p.Speed)

    def read_proximity(self) -> p.Proximity:
        """``N``: the eight IR proximity values, 0..1023, higher = closer."""
        return self._reading(p.build("N"), p.Proximity)

    def read_ambient(self) -> p.Ambient:
        """``O``: the eight ambient-light values, 0..1023, lower = brighter."""
        return self._reading(p.build("O"), p.Ambient)

    def read_position(self) -> p.Position:
        """``H``: the wheel position counters, pulses (~12 per mm)."""
        return self._reading(p.build("H"), p.Position)

    def set_position(self, left: int, right: int) -> None:
        """``G``: set the 32-bit position counters, pulses."""
        self.exchange(p.build("G", left, right))

    def move_to(self, left: int, right: int) -> None:
        """``C``: position-mode targets, pulses (+-(2^23-2))."""
        self.exchange(p.build("C", left, right))

    def motion_status(self) -> p.MotionStatus:
        """``K``: on target, mode (0 speed, 1 position), error, per wheel."""
        return self._reading(p.build("K"), p.MotionStatus)

    def set_led(self, led: int, action: int) -> None:
        """``L``: LED 0 or 1; action 0 off, 1 on, 2 toggle."""
        self.exchange(p.build("L", led, action))

    def version(self) -> p.Versions:
        """``B``: the BIOS and protocol versions."""
        return self._reading(p.build("B"), p.Versions)

    def read_adc(self, channel: int) -> p.AdcValue:
        """``I``: A/D channel 0..5, counts 0..1023 (0..4.096 V)."""
        return self._reading(p.build("I", channel), p.AdcValue)

    def set_pwm(self, left: int, right: int) -> None:
        """``P``: direct motor PWM, -255..255."""
        self.exchange(p.build("P", left, right))

    def set_speed_pid(self, kp: int, ki: int, kd: int) -> None:
        """``A``: speed controller gains (default 3800, 800, 100)."""
        self.exchange(p.build("A", kp, ki, kd))

    def set_position_pid(self, kp: int, ki: int, kd: int) -> None:
        """``F``: position controller gains (default 3000, 20, 4000)."""
        self.exchange(p.build("F", kp, ki, kd))

    def set_profile(
        self,
        max_speed_left: int,
        acceleration_left: int,
        max_speed_right: int,
        acceleration_right: int,
    ) -> None:
        """``J``: position-mode speed profile (default 20, 64, 20, 64):
        maximum speed, pulses per 10 ms; acceleration, 1/256 pulse per
        10 ms per 10 ms."""
        self.exchange(
            p.build("J", max_speed_left, acceleration_left, max_speed_right, acceleration_right)
        )

    def read_bus(self, address: int) -> p.BusByte:
        """``R``: read the extension bus at ``address`` (0..63)."""
        return self._reading(p.build("R", address), p.BusByte)

    def write_bus(self, data: int, address: int) -> None:
        """``W``: write byte ``data`` to the extension bus at ``address``."""
        self.exchange(p.build("W", data, address))

    def turret(self, turret: int, letter: str, *args: int) -> p.TurretReply:
        """``T``: pass command ``letter`` with ``args`` to turret ``turret``
        (1 gripper, 2 K213 camera, 4 radio)."""
        return self._reading(p.build_turret(turret, letter, *args), p.TurretReply)


def write_stop(port: SerialPort, why: str = "") -> None:
    """``D,0,0`` straight onto the wire, no reply awaited: safe inside a
    signal handler that may have interrupted an exchange (the driver drops
    the stray reply and resends). A port that fails is logged, not raised."""
    try:
        port.write(STOP.encode())
    except (serial.SerialException, OSError) as error:
        log.warning("could not stop the motors%s: %s", f" ({why})" if why else "", error)


class SignalStop:
    """SIGINT, SIGTERM and SIGHUP unwind the program once, cleanly.

    The first such signal calls every function in :attr:`on_signal` (the
    immediate ``D,0,0``: :func:`write_stop`) and raises KeyboardInterrupt
    for SIGINT, SystemExit(128 + signal number) otherwise, which runs every
    ``finally`` and ``__exit__`` on the way out (``with Khepera(...)`` stops
    the motors again, properly acknowledged). Later signals are logged and
    ignored, so they cannot cut that clean-up short. Main thread only; the
    previous handlers come back on exit.
    """

    def __init__(
        self, signals: Sequence[int] | None = None, on_signal: Iterable[Callable[[], None]] = ()
    ):
        if signals is None:
            signals = [signal.SIGTERM, signal.SIGINT]
            if hasattr(signal, "SIGHUP"):
                signals.append(signal.SIGHUP)
        self.signals = list(signals)
        self.on_signal: list[Callable[[], None]] = list(on_signal)
        #: The signal that started the shutdown, or None.
        self.received: int | None = None
        self._previous: dict[int, Any] = {}  # what signal.signal gave back

    def __enter__(self) -> SignalStop:
        for signum in self.signals:
            self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc_info: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.received is not None:
            log.warning("signal %d during shutdown ignored (already stopping)", signum)
            return
        self.received = signum
        for action in self.on_signal:
            action()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)


def stop_motors_on_signals(
    robot: Khepera, signals: Sequence[int] | None = None
) -> Callable[[], None]:
    """Install a :class:`SignalStop` whose signal writes ``D,0,0`` to
    ``robot``'s port at once (raw, no reply awaited, so it is safe in the
    middle of an exchange) and then unwinds. Call from the main thread.
    Returns a function that restores the previous handlers."""
    guard = SignalStop(signals, [lambda: write_stop(robot.port, f"signal on {robot.url}")])
    guard.__enter__()
    return lambda: guard.__exit__(None, None, None)


def probe(
    url: str, baud_rates: Sequence[int] | None = None, timeout: float = 0.3, retries: int = 1
) -> tuple[int, p.Versions]:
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
    message = (
        f"no Khepera answered B on {url} at any baud rate tried "
        f"({'; '.join(outcomes)}); check the cable, the power and the mode switch."
    )
    if garbled:
        raise ProtocolError(message, command=b"B\r", port=url)
    raise KheperaTimeout(message, command=b"B\r", port=url)
