"""The timed wire between a host and the simulated robot, sans real I/O.

:class:`Simulator` joins a :class:`fakes.firmware.Firmware` (and its body,
usually a :class:`fakes.world.World`), a clock, the timing of an RS232 line
and the faults of :mod:`fakes.faults`. The ``sim://`` port and the pty both
sit on it.

Timing, as on the real line (8N2, so 11 bit times per byte):

* bytes the host writes at time t go out one after another, byte i of the
  write arriving at the robot at ``max(t, line free) + (i + 1) * 11 / baud``;
* a command executes when its terminator has arrived and the robot has
  finished the previous command, plus ``latency`` seconds (the BIOS's
  reaction time);
* the reply's bytes become readable by the host one by one at the line rate;
* the firmware and the world are advanced lazily, to the clock's time on
  every write, to a command's time when it executes, and on
  :meth:`Simulator.sync` (which :attr:`Simulator.world` does): idle time
  costs nothing, and reading a reply's bytes does not step the world (its
  state cannot be observed through those bytes).

All times here are on the clock's scale (seconds); the firmware's ``time``
and the fault spec's times count from the moment the simulator was made.
"""

from __future__ import annotations

import functools
import itertools
import operator
import re
import threading
from bisect import bisect_right
from collections import deque
from typing import NamedTuple

from serial import SerialException

from khepera.clock import WallClock
from khepera.protocol import BITS_PER_BYTE, DEFAULT_BAUD, MAX_LINE_LENGTH

from fakes.clock import VirtualClock
from fakes.faults import FaultInjector, FaultSpec, parse_faults
from fakes.firmware import Firmware

DEFAULT_LATENCY = 0.0005  # seconds per command

_TERMINATOR = re.compile(rb"[\r\n]")
# What a UART set to another baud rate makes of a byte: a framing-error
# byte, never a printable character, a CR or an LF.
_GARBLE = bytes(((b * 37 + 11) & 0x7F) | 0x80 for b in range(256))
# What the robot's UART makes of the host's bytes at a wrong rate: garbage,
# except that line ends still end lines (so the robot refuses the junk with
# ``z,...`` and its refusal comes back garbled too).
_GARBLE_KEEP_LINE_ENDS = bytes(b if b in (10, 13) else _GARBLE[b] for b in range(256))


#: The robot's frame: 8 data bits, no parity, 2 stop bits (docs/protocol.md).
ROBOT_BYTESIZE, ROBOT_PARITY, ROBOT_STOPBITS = 8, "N", 2


class LineSettings(NamedTuple):
    """A serial line's settings: ``baud`` (None when unknown), data bits,
    parity (``"N"``, ``"E"``, ``"O"``, ``"M"``, ``"S"``) and stop bits."""

    baud: int | None
    bytesize: int = ROBOT_BYTESIZE
    parity: str = ROBOT_PARITY
    stopbits: float = ROBOT_STOPBITS

    def __str__(self) -> str:
        stop = f"{self.stopbits:g}"
        return f"{self.baud if self.baud is not None else '?'} {self.bytesize}{self.parity}{stop}"

    def frames_match(self, robot_baud: int) -> bool:
        """True when bytes cross between this host and a robot at
        ``robot_baud`` 8N2 intact. The stop bits do not matter: a UART's
        receiver samples only the first stop bit, and more stop bits are
        only idle line (docs/simulator.md); the rate, the data bits and the
        parity bit move where the receiver samples every bit after the
        start bit."""
        return (
            self.baud == robot_baud
            and self.bytesize == ROBOT_BYTESIZE
            and self.parity == ROBOT_PARITY
        )


def _locked(method):
    """Host-side calls may come from a reader and a writer thread, as on a
    real port: one at a time through the simulator."""

    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        # acquire/try/release rather than ``with``: the same, and cheaper
        # on the lock (see Simulator.read).
        lock = self._lock
        lock.acquire()
        try:
            return method(self, *args, **kwargs)
        finally:
            lock.release()

    return locked


class Disconnected(SerialException):
    """The simulated robot was disconnected (the ``disconnect@T`` fault):
    what a pulled USB adapter gives, a :class:`serial.SerialException`."""


class Simulator:
    """Firmware + body + clock + line timing + faults.

    ``target`` is a :class:`Firmware` or a body (wrapped in a Firmware).
    ``baud`` is the robot's rate; :attr:`host_line` is the host's line
    settings (a port or the pty sets them when the client's change; bytes
    cross a mismatched line as garbage), :attr:`host_baud` its rate. ``realtime`` picks a :class:`khepera.clock.WallClock`, else a
    :class:`fakes.clock.VirtualClock`, unless ``clock`` is given. ``faults``
    is a :class:`FaultSpec` or spec text; ``seed`` seeds the faults.
    ``start_banner`` puts the power-on banner on the line at time 0 (default:
    the robot was switched on before the port opened, so nobody saw it).
    """

    def __init__(
        self,
        target,
        *,
        baud: int = DEFAULT_BAUD,
        realtime: bool = False,
        latency: float = DEFAULT_LATENCY,
        faults: FaultSpec | str | None = None,
        clock=None,
        seed: int = 0,
        start_banner: bool = False,
    ):
        if latency < 0:
            raise ValueError(f"latency must be >= 0 seconds, got {latency!r}.")
        if baud <= 0:
            raise ValueError(f"baud must be a positive rate, got {baud!r}.")
        self._lock = threading.RLock()
        self.firmware = target if isinstance(target, Firmware) else Firmware(target)
        self.body = self.firmware.body
        self._world = self.body if hasattr(self.body, "pose") else None
        self.realtime = realtime
        self.clock = clock if clock is not None else (WallClock() if realtime else VirtualClock())
        self.baud = baud
        self._host_line = LineSettings(baud)
        self._host_matches = True
        self.latency = latency
        self.faults = faults if isinstance(faults, FaultSpec) else parse_faults(faults)
        self._injector = FaultInjector(self.faults, seed)
        spec = self.faults
        self._clean_wire = not (spec.drop or spec.corrupt or spec.noise or spec.burst[0])
        self._late_replies = bool(spec.late[0])  # else reply_delay() is always 0.0
        self.origin = self.clock.now()
        self._advance_to = getattr(self.clock, "advance_to", None)  # virtual time only
        self.firmware.advance_to(0.0)
        # host -> robot
        self._host_line_free = self.origin
        self._partial = bytearray()
        self._commands: deque[tuple[float, bytes]] = deque()  # (arrival, line)
        self._robot_free = self.origin
        # robot -> host: readable time and value of each byte slot, oldest first
        self._out_times: list[float] = []
        self._out_bytes = bytearray()
        self._out_head = 0
        self._line_free = self.origin
        # (_send) the arrival of byte i of a reply after its start, i = 1, 2, ...
        self._slot_step = 0.0
        self._slot_offsets: list[float] = []
        # fault events, in time order
        events: list[tuple[float, int, str, float | None]] = [
            (self.origin + at, 0, "stall", seconds) for at, seconds in self.faults.stalls
        ]
        events += [(self.origin + at, 1, "reset", None) for at in self.faults.resets]
        if self.faults.disconnect is not None:
            events.append((self.origin + self.faults.disconnect, 2, "disconnect", None))
        self._events = sorted(events)
        self._event_count = len(self._events)
        self._event_index = 0
        self.disconnected_at: float | None = None
        #: Wire statistics: commands executed, bytes each way, resets.
        self.stats = {"commands": 0, "bytes_in": 0, "bytes_out": 0, "resets": 0}
        #: Ground truth, off unless set to a list: one
        #: ``(seconds since the simulator was made, command line, reply)``
        #: per command executed, the reply as the firmware gave it, before
        #: the wire's faults touch it (what a fault benchmark compares the
        #: host's accepted values with).
        self.reply_log: list[tuple[float, bytes, bytes]] | None = None
        if start_banner:
            self._send(self.firmware.start(), self.origin, late=False)

    # -- the host's line settings ---------------------------------------------

    @property
    def host_line(self) -> LineSettings:
        """The host's line settings; bytes cross a mismatched line (see
        :meth:`LineSettings.frames_match`) as garbage, both ways."""
        return self._host_line

    @host_line.setter
    def host_line(self, settings: LineSettings) -> None:
        self._host_line = settings
        self._host_matches = settings.frames_match(self.baud)

    @property
    def host_baud(self) -> int | None:
        """The host's baud rate (None: a rate the host's driver could not
        name, never the robot's)."""
        return self._host_line.baud

    @host_baud.setter
    def host_baud(self, baud: int | None) -> None:
        self.host_line = self._host_line._replace(baud=baud)

    # -- time ----------------------------------------------------------------

    @property
    def byte_time(self) -> float:
        """Seconds one byte takes on the line at the robot's rate (8N2)."""
        return BITS_PER_BYTE / self.baud

    @property
    def time(self) -> float:
        """Simulated seconds since the simulator was made."""
        return self.clock.now() - self.origin

    def _next_command_time(self) -> float | None:
        if not self._commands:
            return None
        return max(self._commands[0][0], self._robot_free) + self.latency

    def _next_event_time(self) -> float | None:
        if self._event_index < len(self._events):
            return self._events[self._event_index][0]
        return None

    @property
    def world(self):
        """The world's control API (pose, teacher's hands), brought up to the
        clock's now; None for a world-less body."""
        if self._world is not None:
            self.sync()
        return self._world

    @_locked
    def sync(self) -> None:
        """Bring the robot and its world up to the clock's now."""
        self._run(advance_world=True)

    def _run(self, advance_world: bool = False) -> None:
        """Execute the commands and fault events due by the clock's now
        (advancing the firmware and world to each); with ``advance_world``,
        advance them to now as well."""
        if not advance_world and not self._commands and self._event_index >= self._event_count:
            return  # nothing queued: the common case while a reply is read
        now = self.clock.now()
        commands, events = self._commands, self._events
        while (commands or self._event_index < self._event_count) and self.disconnected_at is None:
            # (_next_command_time and _next_event_time, inlined: the hot path)
            command_time = (
                max(commands[0][0], self._robot_free) + self.latency if commands else None
            )
            event_time = (
                events[self._event_index][0] if self._event_index < self._event_count else None
            )
            if (
                event_time is not None
                and event_time <= now
                and (command_time is None or event_time <= command_time)
            ):
                self._event(*events[self._event_index])
                self._event_index += 1
            elif command_time is not None and command_time <= now:
                self._execute(command_time)
            else:
                break
        if advance_world:
            self.firmware.advance_to(now - self.origin)

    def _execute(self, at: float) -> None:
        _, line = self._commands.popleft()
        self.firmware.advance_to(at - self.origin)
        reply = self.firmware.receive(line)
        self._robot_free = at
        self.stats["commands"] += 1
        if self.reply_log is not None:
            self.reply_log.append((at - self.origin, line, reply))
        if reply:
            self._send(reply, at, late=True)

    def _send(self, data: bytes, at: float, *, late: bool) -> None:
        """Put the robot's bytes on the line from time ``at`` on."""
        if not self._host_matches:
            data = data.translate(_GARBLE)
        delay = self._injector.reply_delay() if late and self._late_replies else 0.0
        start = max(at + delay, self._line_free)
        step = BITS_PER_BYTE / self.baud  # (byte_time)
        times = self._out_times
        if self._clean_wire:  # no byte faults: every byte arrives, in its own slot
            count = len(data)
            # Byte i arrives at start + i * step: the products i * step are
            # kept (they depend on the rate alone) and added to start in C,
            # the same floats as the Python loop in the else branch makes.
            offsets = self._slot_offsets
            if len(offsets) < count or self._slot_step != step:
                self._slot_step = step
                offsets[:] = [index * step for index in range(1, max(count, 64) + 1)]
            times.extend(map(operator.add, itertools.repeat(start, count), offsets))
            self._out_bytes += data
        else:
            slots = self._injector.on_the_wire(data)
            count = len(slots)
            out = self._out_bytes
            for index, value in enumerate(slots, 1):
                if value >= 0:
                    times.append(start + index * step)
                    out.append(value)
        self._line_free = start + count * step
        self.stats["bytes_out"] += count

    def _event(self, at: float, _order: int, kind: str, argument) -> None:
        if kind == "stall":
            seconds = argument
            # The robot freezes: its UART holds what it had not sent yet.
            self._robot_free = max(self._robot_free, at) + seconds
            first = bisect_right(self._out_times, at, self._out_head)
            for i in range(first, len(self._out_times)):
                self._out_times[i] += seconds
            if self._line_free > at:
                self._line_free += seconds
        elif kind == "reset":
            self.firmware.advance_to(at - self.origin)
            banner = self.firmware.reset()
            self.stats["resets"] += 1
            while self._commands and self._commands[0][0] <= at:
                self._commands.popleft()
            self._partial.clear()
            keep = bisect_right(self._out_times, at, self._out_head)
            del self._out_times[keep:]
            del self._out_bytes[keep:]
            self._line_free = at
            self._robot_free = max(self._robot_free, at)
            self._send(banner, at, late=False)
        elif kind == "disconnect":
            self.firmware.advance_to(at - self.origin)
            self.disconnected_at = at

    # -- host side -------------------------------------------------------------

    def check_connected(self) -> None:
        """Raise :class:`Disconnected` once the ``disconnect`` fault struck."""
        if self.disconnected_at is not None:
            raise Disconnected(
                f"the simulated robot was disconnected at "
                f"{self.disconnected_at - self.origin:g} s (fault)."
            )

    @_locked
    def write(self, data: bytes) -> int:
        """The host writes ``data`` now; returns the byte count."""
        self._run(advance_world=True)
        self.check_connected()
        if not data:
            return 0
        now = self.clock.now()
        if not self._host_matches:
            data = bytes(data).translate(_GARBLE_KEEP_LINE_ENDS)
        step = BITS_PER_BYTE / (self._host_line.baud or self.baud)  # (host_baud)
        start = max(now, self._host_line_free)
        partial, commands = self._partial, self._commands
        if type(data) is not bytes:
            data = bytes(data)
        if b"\n" not in data:
            # CR-terminated commands only (what drivers send): the same lines
            # at the same times as the general path below, without a regex.
            *lines, rest = data.split(b"\r")
            end = 0
            for piece in lines:
                end += len(piece) + 1
                if partial:
                    partial += piece
                    partial += b"\r"
                    line = bytes(partial)
                    partial.clear()
                else:
                    line = piece + b"\r"
                if len(line) > 1:  # a bare terminator is an empty line: ignored
                    commands.append((start + end * step, line))
            partial += rest
        else:
            begin = 0
            for match in _TERMINATOR.finditer(data):
                end = match.end()
                partial += data[begin:end]
                begin = end
                line = bytes(partial)
                partial.clear()
                if len(line) > 1:  # a bare terminator is an empty line: ignored
                    commands.append((start + end * step, line))
            partial += data[begin:]
        if len(self._partial) > MAX_LINE_LENGTH + 1:
            # The firmware refuses an over-long line whatever its tail is.
            del self._partial[MAX_LINE_LENGTH + 1 :]
        self._host_line_free = start + len(data) * step
        self.stats["bytes_in"] += len(data)
        return len(data)

    def _readable_end(self) -> int:
        return bisect_right(self._out_times, self.clock.now(), self._out_head)

    @_locked
    def poll(self) -> None:
        """Run what is due and raise :class:`Disconnected` if the robot is
        gone: what every host-side call does first."""
        return self._poll()

    def _poll(self) -> None:
        # The unlocked body, for calls already holding the lock.
        if self._commands or self._event_index < self._event_count:
            self._run()
        if self.disconnected_at is not None:
            self.check_connected()

    def in_waiting(self) -> int:
        """Bytes readable now."""
        lock = self._lock  # (acquire/try/release: see read)
        lock.acquire()
        try:  # _poll and _readable_end inlined: the driver asks often
            if self._commands or self._event_index < self._event_count:
                self._run()
            if self.disconnected_at is not None:
                self.check_connected()
            head, times = self._out_head, self._out_times
            if head == len(times):
                return 0  # every byte sent was taken (the driver's usual case)
            return bisect_right(times, self.clock.now(), head) - head
        finally:
            lock.release()

    @_locked
    def take(self, size: int) -> bytes:
        """Up to ``size`` of the bytes readable now (call :meth:`poll` first)."""
        return self._take(size)

    def _take(self, size: int, now: float | None = None) -> bytes:
        # The unlocked body, for calls already holding the lock; ``now``:
        # the clock's now when the caller has just read it.
        head = self._out_head
        end = bisect_right(self._out_times, self.clock.now() if now is None else now, head)
        if end > head + size:
            end = head + size
        if end == head:
            return b""
        return self._take_to(end)

    def _take_to(self, end: int) -> bytes:
        """Take the bytes from the reader's head up to slot ``end`` (the
        caller knows they are readable)."""
        head = self._out_head
        data = bytes(self._out_bytes[head:end])
        self._out_head = end
        if end > 4096 and end * 2 > len(self._out_times):
            del self._out_times[:end]
            del self._out_bytes[:end]
            self._out_head = 0
        return data

    @_locked
    def wake_time(self, wanted: int) -> float | None:
        """The clock time at which something changes for a reader waiting for
        ``wanted`` more bytes than it has taken: the arrival of the last of
        them if it is already on its way (a time in the past when they are
        readable now), or the next command or fault event if sooner; None if
        nothing will ever come."""
        return self._wake_time(wanted)

    def _wake_time(self, wanted: int) -> float | None:
        # The unlocked body, for calls already holding the lock. Counted from
        # the reader's head, not from the readable end: on a real clock
        # bytes become readable between a take and this call, and counting
        # them as taken would skip past the last byte of a reply (no wake
        # time: the reader slept its idle wait or its timeout).
        index = self._out_head + wanted - 1
        wake = self._out_times[index] if index < len(self._out_times) else None
        if self._commands:
            t = max(self._commands[0][0], self._robot_free) + self.latency
            wake = t if wake is None or t < wake else wake
        if self._event_index < len(self._events):
            t = self._events[self._event_index][0]
            wake = t if wake is None or t < wake else wake
        return wake

    def read(self, size: int, timeout: float | None, *, name: str = "sim://") -> bytes:
        """pyserial's ``read(size)`` on the host side: up to ``size`` bytes,
        waiting at most ``timeout`` seconds of the clock (None: until
        ``size`` bytes came; 0: what is there). A virtual clock is advanced
        instead of slept on, straight to the byte that completes the read or
        to the timeout. Raises :class:`Disconnected` once the robot is gone,
        and SerialException for a blocking read that could never return in
        virtual time."""
        # The lock taken by acquire/try/release rather than ``with``: the
        # same, and half the cost of the with statement's __enter__ and
        # __exit__ calls, on a call the driver makes ~8 times per stage.
        lock = self._lock
        lock.acquire()
        try:
            if self._commands or self._event_index < self._event_count:
                self._run()  # (_poll inlined, as below: the wire's hot path)
            if self.disconnected_at is not None:
                self.check_connected()
            if size <= 0:
                return b""  # as pyserial's read(0); byte size - 1 is the one awaited
            advance_to = self._advance_to
            if advance_to is None or timeout == 0:
                return self._read_waiting(size, timeout, name)
            # Virtual time: advance the clock from stop to stop: the next
            # command or fault event due, or the arrival of the byte that
            # completes the read, or the deadline; then take the bytes.
            # _read_waiting takes what is readable at every stop instead:
            # the same bytes, because here nothing can take or discard
            # bytes between two stops (the lock is held throughout, no
            # sleep), and a byte once readable stays readable where it is
            # (a stall delays, a reset drops, only bytes not yet arrived).
            clock = self.clock
            times, commands, events = self._out_times, self._commands, self._events
            now = clock.now()
            deadline = None if timeout is None else now + timeout
            index = self._out_head + size - 1  # the byte that completes the read
            while True:
                wake = times[index] if index < len(times) else None
                if wake is not None and wake <= now:
                    return self._take_to(index + 1)  # all readable: no bisect needed
                if deadline is not None and now >= deadline:
                    return self._take(size, now)
                if commands:
                    t = max(commands[0][0], self._robot_free) + self.latency
                    if wake is None or t < wake:
                        wake = t
                if self._event_index < self._event_count:
                    t = events[self._event_index][0]
                    if wake is None or t < wake:
                        wake = t
                if wake is None:
                    if deadline is None:
                        raise SerialException(
                            f"{name}: read() with timeout=None would wait forever: "
                            f"nothing is coming on the line in virtual time."
                        )
                    wake = deadline
                elif deadline is not None and wake > deadline:
                    wake = deadline
                advance_to(wake)
                if commands or self._event_index < self._event_count:
                    self._run()
                    if self.disconnected_at is not None:
                        self.check_connected()
                now = clock.now()
        finally:
            lock.release()

    def _read_waiting(self, size: int, timeout: float | None, name: str) -> bytes:
        """read() on a real clock, or with timeout 0 (the lock held, what is
        due run): take what is readable, then sleep (the lock released, so
        that a writer thread can come in) until the next byte wanted, the
        next command or fault event, or the deadline, and take again."""
        clock = self.clock
        now = clock.now()
        deadline = None if timeout is None else now + timeout
        data = self._take(size, now)
        while len(data) < size and timeout != 0:
            if deadline is not None and now >= deadline:
                break
            wake = self._wake_time(size - len(data))
            if wake is None:
                wake = now + 0.05 if deadline is None else deadline  # None: block, as a port would
            if deadline is not None and wake > deadline:
                wake = deadline
            self._lock.release()  # let a writer thread in while we sleep
            try:
                clock.sleep(wake - now)
            finally:
                self._lock.acquire()
            if self._commands or self._event_index < self._event_count:
                self._run()
            if self.disconnected_at is not None:
                self.check_connected()
            now = clock.now()
            data += self._take(size - len(data), now)
        return data

    def next_byte_time(self) -> float | None:
        """Clock time of the next byte not yet taken (in the past if it is
        readable now), or of the next command or fault event if sooner; None
        when nothing is due."""
        return self.wake_time(1)

    def reset_input(self) -> None:
        """Discard the bytes readable now (those still on the line arrive
        later, as with a real UART)."""
        with self._lock:
            self._poll()
            self._out_head = self._readable_end()

    @_locked
    def reset_output(self) -> None:
        """Abort the host bytes not yet on the line."""
        self.poll()
        now = self.clock.now()
        while self._commands and self._commands[-1][0] > now:
            self._commands.pop()
        if self._host_line_free > now:
            self._partial.clear()
            self._host_line_free = now

    def out_waiting(self) -> int:
        """Host bytes not yet on the line."""
        remaining = self._host_line_free - self.clock.now()
        return max(0, round(remaining * (self.host_baud or self.baud) / BITS_PER_BYTE))

    def transmit_done_time(self) -> float:
        """Clock time when the host's last written byte has left."""
        return self._host_line_free
