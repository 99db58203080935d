"""A scripted serial port in virtual time, for the driver's tests.

:class:`ScriptedPort` has the pyserial surface the driver uses (write, read,
in_waiting, timeout, reset_input_buffer, close) and a ``clock`` that only
moves when a read waits, so a test of timeouts and retries costs no wall
time. Replies come from a responder (any ``bytes -> bytes`` function; the
simulated firmware's ``receive`` is one), and a fault schedule can drop,
garble, delay or precede any reply line.
"""

from __future__ import annotations

from khepera.protocol import format_reply, Ack


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.t += seconds


BANNER = b"ROM of minirobot KHEPERA II, K-Team S.A. Rev. 5.02\r\n"


class BufferedPort:
    """The pyserial surface over a byte buffer in virtual time: what a
    subclass's ``write`` puts in ``buffer`` is readable at once; a read with
    nothing to give advances the clock by the port's timeout."""

    def __init__(self) -> None:
        self.clock = FakeClock()
        self.timeout = 0.5
        self.buffer = bytearray()

    @property
    def in_waiting(self) -> int:
        return len(self.buffer)

    def read(self, size: int = 1) -> bytes:
        if not self.buffer:
            self.clock.sleep(self.timeout or 0)
        data = bytes(self.buffer[:size])
        del self.buffer[:size]
        return data

    def reset_input_buffer(self) -> None:
        self.buffer.clear()

    def close(self) -> None:
        pass


class ScriptedPort:
    """``faults`` maps the index of a reply line (0 = the first the robot
    sends) to "drop", "garbage" (the line garbled), "late" (it arrives
    ``late_by`` seconds late), "noise" (a garbage line before it), "banner"
    (a reset banner before it) or "stray" (a reply to another command before
    it); ``always`` applies one fault to every line."""

    def __init__(self, respond, faults=None, always=None, latency=0.002, late_by=5.0):
        self.respond = respond
        self.faults = dict(faults or {})
        self.always = always
        self.latency = latency
        self.late_by = late_by
        self.clock = FakeClock()
        self.timeout = None
        self.written = bytearray()
        self.writes: list[bytes] = []
        self.timeouts_set: list[float] = []
        self.is_open = True
        self.replies_sent = 0
        self._arrivals: list[tuple[float, bytes]] = []  # (time, bytes), time-ordered

    # the pyserial surface ------------------------------------------------

    def write(self, data: bytes) -> int:
        assert self.is_open, "write to a closed port"
        self.written += data
        self.writes.append(bytes(data))
        out = self.respond(bytes(data))
        for line in out.splitlines(keepends=True):
            self._schedule(line)
        return len(data)

    @property
    def in_waiting(self) -> int:
        return sum(len(b) for t, b in self._arrivals if t <= self.clock.now())

    def read(self, size: int = 1) -> bytes:
        self.timeouts_set.append(self.timeout)
        if not self.in_waiting:
            future = [t for t, _ in self._arrivals]
            wake = self.clock.now() + (self.timeout if self.timeout is not None else 1e9)
            if future and min(future) < wake:
                wake = min(future)
            self.clock.t = max(self.clock.t, wake)
        out = bytearray()
        while self._arrivals and self._arrivals[0][0] <= self.clock.now() and len(out) < size:
            t, chunk = self._arrivals.pop(0)
            take = chunk[: size - len(out)]
            out += take
            if len(take) < len(chunk):
                self._arrivals.insert(0, (t, chunk[len(take) :]))
        return bytes(out)

    def reset_input_buffer(self) -> None:
        self._arrivals = [(t, b) for t, b in self._arrivals if t > self.clock.now()]

    def close(self) -> None:
        self.is_open = False

    # faults ----------------------------------------------------------------

    def _schedule(self, line: bytes) -> None:
        index = self.replies_sent
        self.replies_sent += 1
        fault = self.faults.get(index, self.always)
        at = self.clock.now() + self.latency * (1 + len(self._arrivals))
        if fault == "drop":
            return
        if fault == "garbage":
            line = b"\xfe\x13" + line[2:]
        elif fault == "late":
            at += self.late_by
        elif fault == "noise":
            self._add(at, b"#\x07\xff!!\r\n")
        elif fault == "banner":
            self._add(at, BANNER)
        elif fault == "stray":
            self._add(at, b"b,9.99,9.99\r\n")  # a reply to B, never asked for here
        elif fault == "trickle":
            for i, byte in enumerate(line):
                self._add(at + i * 0.01, bytes([byte]))
            return
        self._add(at, line)

    def _add(self, at: float, data: bytes) -> None:
        self._arrivals.append((at, data))
        self._arrivals.sort(key=lambda item: item[0])

    def commands_written(self) -> list[bytes]:
        return [c for c in bytes(self.written).split(b"\r") if c]


class TinyRobot:
    """A responder with fixed readings, independent of the simulated
    firmware: every command of the table answered with a known value."""

    PROXIMITY = (1, 2, 3, 4, 5, 6, 7, 1023)

    def __init__(self) -> None:
        self._buffer = b""

    def __call__(self, data: bytes) -> bytes:
        from khepera import protocol as p

        self._buffer += data
        *lines, self._buffer = self._buffer.split(b"\r")
        out = b""
        for line in lines:
            fields = line.split(b",")
            letter = fields[0].decode()
            replies = {
                "B": p.Versions("5.02", "5.01"),
                "E": p.Speed(3, -3),
                "H": p.Position(100, -100),
                "K": p.MotionStatus(True, 0, 0, True, 0, 0),
                "N": p.Proximity(self.PROXIMITY),
                "O": p.Ambient((500,) * 8),
            }
            if letter in replies:
                out += format_reply(replies[letter])
            elif letter == "I":
                out += format_reply(p.AdcValue(int(fields[1]) * 100))
            elif letter == "R":
                out += format_reply(p.BusByte(int(fields[1])))
            elif letter == "T":
                out += format_reply(
                    p.TurretReply(
                        int(fields[1]),
                        fields[2].decode().lower(),
                        tuple(int(v) for v in fields[3:]),
                    )
                )
            elif letter in p.COMMANDS:
                out += format_reply(Ack(letter))
            else:
                out += b"z,Command not found\r\n"
        return out


# The fake port is a test instrument: check it behaves like a serial port.


def test_the_fake_port_honours_the_read_timeout_in_virtual_time():
    port = ScriptedPort(lambda data: b"")
    port.timeout = 0.25
    assert port.read(10) == b""
    assert port.clock.now() == 0.25


def test_the_fake_port_delivers_replies_after_their_latency_in_order():
    port = ScriptedPort(TinyRobot(), latency=0.01)
    port.write(b"E\rB\r")
    assert port.in_waiting == 0
    port.timeout = 1.0
    assert port.read(100) == b"e,3,-3\r\n"
    assert port.read(100) == b"b,5.02,5.01\r\n"
    assert port.clock.now() == 0.02
