"""The simulated Khepera II BIOS, sans I/O: bytes in, bytes out, state.

:class:`Firmware` interprets the RS232 ASCII protocol exactly as the command
table in :mod:`khepera.protocol` describes it, against a pluggable body (the
``Body`` protocol of docs/interfaces.md: :class:`fakes.world.World`, or a
:class:`fakes.bodies.ConstantBody` in tests). It does no I/O and keeps no
clock of its own: the caller feeds it host bytes with :meth:`Firmware.receive`
and lets time pass with :meth:`Firmware.advance`. Line timing, latency and
faults belong to :mod:`fakes.simulator`, not here.

Motor control runs in 10 ms ticks, as on the robot: speed mode (``D``, and
``P`` as open-loop speed) and position mode (``C``, a trapezoidal profile
from the ``J`` settings). Speed units are pulses per 10 ms; positions are
encoder pulses (about 12 per mm).
"""

from __future__ import annotations

import math
import re
from typing import Protocol
from collections.abc import Iterable, Sequence

from khepera.protocol import (
    ADC_CHANNELS,
    BUS_ADDRESS_MAX,
    COMMANDS,
    COUNTER_MAX,
    COUNTER_MIN,
    LED_TOGGLE,
    MAX_LINE_LENGTH,
    MEASURED_SPEED_MAX,
    MODE_POSITION,
    MODE_SPEED,
    PROTOCOL_ERROR_TEXT,
    PWM_MAX,
    REFUSAL_PREFIX,
    REPLY_TERMINATOR,
    SENSOR_COUNT,
    SENSOR_MAX,
    SPEED_MAX,
    UNKNOWN_COMMAND_TEXT,
    CommandSpec,
)

#: One motor-control period, seconds.
CONTROL_PERIOD = 0.01

DEFAULT_BANNER = (
    "ROM of minirobot KHEPERA II, K-Team S.A. (simulated), BIOS Rev. 5.02, Protocol Rev. 5.01"
)
DEFAULT_VERSIONS = ("5.02", "5.01")
DEFAULT_SPEED_PID = (3800, 800, 100)
DEFAULT_POSITION_PID = (3000, 20, 4000)
#: J defaults: max speed left (pulses/10 ms), acceleration left
#: (pulses/256 per 10 ms per 10 ms), the same for the right wheel.
DEFAULT_PROFILE = (20, 64, 20, 64)
#: I: the A/D channels (khepera.protocol.ADC_CHANNELS), raw 10-bit counts of
#: 0..ADC_FULL_SCALE_VOLTS. What each channel is wired to on a Khepera II is
#: not in our sources (docs/simulator.md): constant here.
DEFAULT_ADC = (512, 512, 0, 0, 0, 0)
assert len(DEFAULT_ADC) == ADC_CHANNELS
#: The acceleration field of J counts 1/256 pulse per 10 ms per 10 ms.
ACCELERATION_SCALE = 256
#: P is open loop: full PWM drives the wheel at about its top speed.
PWM_TO_SPEED = SPEED_MAX / PWM_MAX
#: Position mode is on target within half a pulse.
ON_TARGET_TOLERANCE = 0.5

# The K reply's mode flags (khepera.protocol, which documents the sources'
# disagreement): 0 speed, 1 position.
SPEED_MODE, POSITION_MODE = MODE_SPEED, MODE_POSITION

UNKNOWN_COMMAND_REPLY = REFUSAL_PREFIX + UNKNOWN_COMMAND_TEXT.encode("ascii") + REPLY_TERMINATOR
PROTOCOL_ERROR_REPLY = REFUSAL_PREFIX + PROTOCOL_ERROR_TEXT.encode("ascii") + REPLY_TERMINATOR

_LINE_END = re.compile(rb"[\r\n]")
# At most 10 digits: anything longer is out of every field's range anyway.
_INTEGER = re.compile(rb"-?[0-9]{1,10}")
_TURRET_LETTER = re.compile(rb"[A-Z]")
_REPLY_LETTERS = {letter: spec.reply_letter.encode("ascii") for letter, spec in COMMANDS.items()}
#: At most this many parsed command lines are remembered (Firmware.execute).
_PARSED_LINES = 256


class Body(Protocol):
    """What the firmware drives (docs/interfaces.md)."""

    def set_wheel_speeds(self, left: float, right: float) -> None: ...
    def advance(self, dt: float) -> None: ...
    def wheel_pulses(self) -> tuple[float, float]: ...
    def proximity(self) -> tuple[int, ...]: ...
    def ambient(self) -> tuple[int, ...]: ...


class Refused(Exception):
    """Internal: the command is refused with the given reply line."""

    def __init__(self, reply: bytes):
        super().__init__(reply)
        self.reply = reply


class RegisterTurret:
    """A stand-in for an extension turret (``T,id,LETTER[,args]``).

    The real turrets' command sets and reply formats are not in our sources,
    so this one is deliberately simple: a letter with arguments stores them
    and answers ``t,id,letter``; a letter without arguments answers the
    values last stored under it (``t,id,letter,v...``). A query of a letter
    never stored (a gripper's ``T,1,B`` version query, say) has no reply
    format we could know: it is answered as the BIOS answers a command for
    an absent turret, ``z,Protocol error``, rather than with a reply of an
    invented shape.
    """

    def __init__(self, name: str = "gripper"):
        self.name = name
        self.registers: dict[str, tuple[int, ...]] = {}

    def handle(self, letter: str, args: tuple[int, ...]) -> tuple[int, ...] | None:
        """The reply's values, or None: answer as an absent turret."""
        if args:
            self.registers[letter] = args
            return ()
        return self.registers.get(letter)


def _wrap32(value: int) -> int:
    """The robot's position counters are 32-bit two's complement."""
    return (value - COUNTER_MIN) % (COUNTER_MAX - COUNTER_MIN + 1) + COUNTER_MIN


def _ints(values: Iterable[int]) -> bytes:
    """``,v1,v2...`` (empty for no values)."""
    text = ",".join(map(str, map(int, values)))
    return b"," + text.encode("ascii") if text else b""


#: One ``int`` per sensor, for the isinstance check of a reading: ``map``
#: over two sequences runs the check in C, where a generator expression
#: would take one Python step per value (the firmware checks every N and O).
_INT_PER_SENSOR = (int,) * SENSOR_COUNT
#: ``,v1,...,v8`` of a checked reading: for ints, ``%d`` gives what
#: ``str(int(v))`` gives (:func:`_ints`), in one C call.
_SENSOR_FIELDS = b",%d" * SENSOR_COUNT


def _check_sensor_values(what: str, values: Sequence[int]) -> tuple[int, ...]:
    values = tuple(values)
    if (
        len(values) != SENSOR_COUNT
        or not all(map(isinstance, values, _INT_PER_SENSOR))
        or min(values) < 0
        or max(values) > SENSOR_MAX
    ):
        # A body that returns impossible readings is a bug: never put a wrong
        # number on the wire.
        raise ValueError(
            f"the body returned {what} {values!r}, not {SENSOR_COUNT} integers 0..{SENSOR_MAX}."
        )
    return values


def _sensor_fields(what: str, values: Sequence[int]) -> bytes:
    """The reply fields of a reading of the eight sensors, checked
    (:func:`_check_sensor_values`): ``_ints`` of it, formatted faster."""
    return _SENSOR_FIELDS % _check_sensor_values(what, values)


class _Wheel:
    """Motion-controller state of one wheel."""

    __slots__ = (
        "mode",
        "speed_command",
        "motor",
        "measured",
        "target",
        "profile_speed",
        "on_target",
        "offset",
        "last_pulses",
    )

    def __init__(self, pulses: float):
        self.mode = SPEED_MODE
        self.speed_command = 0.0  # pulses/10 ms, speed mode (D, or P scaled)
        self.motor = 0.0  # pulses/10 ms, what the body is told
        self.measured = 0  # pulses in the last 10 ms tick
        self.target = 0  # pulses, position mode
        self.profile_speed = 0.0  # pulses/10 ms, signed, position mode
        self.on_target = True
        self.offset = -round(pulses)  # counter = round(pulses) + offset
        self.last_pulses = pulses

    def counter(self, pulses: float) -> int:
        """Unwrapped position counter, pulses."""
        # Rounded, not floored: the body's float pulses drift by ulps and a
        # counter must not flicker between n - 1 and n.
        return round(pulses) + self.offset


class Firmware:
    """The Khepera II BIOS, sans I/O.

    ``body`` supplies the sensors and turns the wheels. ``banner`` is the
    line printed at power-on and on reset (without CR LF). ``turrets`` maps
    turret ids to turret objects (default: a :class:`RegisterTurret` as id 1).
    ``time`` is the simulated time in seconds since creation.
    """

    def __init__(
        self,
        body: Body,
        *,
        banner: str = DEFAULT_BANNER,
        versions: tuple[str, str] = DEFAULT_VERSIONS,
        adc: Sequence[int] = DEFAULT_ADC,
        turrets: dict | None = None,
    ):
        if "\r" in banner or "\n" in banner:
            raise ValueError("the banner is one line: it must not contain CR or LF.")
        adc = tuple(adc)
        if len(adc) != ADC_CHANNELS or not all(0 <= v <= SENSOR_MAX for v in adc):
            raise ValueError(f"adc needs {ADC_CHANNELS} values 0..{SENSOR_MAX}, got {adc!r}.")
        self.body = body
        self.banner = banner.encode("ascii")
        self.versions = versions
        self.adc = adc
        self.turrets = {1: RegisterTurret()} if turrets is None else dict(turrets)
        self.time = 0.0
        self._ticks = 0  # control ticks run; tick k is at k * 10 ms
        self._measured_tick = -1  # the tick of the last speed measurement
        self._buffer = bytearray()
        self._overflowed = False
        # Valid command lines seen, with their handler and arguments (execute).
        self._parsed: dict[bytes, tuple] = {}
        self._power_on()

    # -- state -------------------------------------------------------------

    def _power_on(self) -> None:
        pulses = self.body.wheel_pulses()
        self._wheels = (_Wheel(pulses[0]), _Wheel(pulses[1]))
        self.speed_pid = DEFAULT_SPEED_PID
        self.position_pid = DEFAULT_POSITION_PID
        self.profile = DEFAULT_PROFILE
        self.leds = [0, 0]
        self._measured_tick = self._ticks - 1
        self.bus = bytearray(BUS_ADDRESS_MAX + 1)
        self._buffer.clear()
        self._overflowed = False
        self.body.set_wheel_speeds(0.0, 0.0)

    def start(self) -> bytes:
        """The power-on banner line (CR LF terminated)."""
        return self.banner + REPLY_TERMINATOR

    def reset(self) -> bytes:
        """Power-on reset: motors stop, counters, settings, LEDs and the bus
        memory return to their defaults, a half-received line is forgotten.
        Returns the banner line."""
        self._power_on()
        return self.start()

    @property
    def counters(self) -> tuple[int, int]:
        """The position counters as ``H`` reports them, pulses (32-bit)."""
        pulses = self.body.wheel_pulses()
        return (
            _wrap32(self._wheels[0].counter(pulses[0])),
            _wrap32(self._wheels[1].counter(pulses[1])),
        )

    @property
    def speeds(self) -> tuple[float, float]:
        """The speed-mode command of each wheel, pulses per 10 ms."""
        return (self._wheels[0].speed_command, self._wheels[1].speed_command)

    @property
    def modes(self) -> tuple[int, int]:
        """Motion-controller mode of each wheel: 0 speed, 1 position."""
        return (self._wheels[0].mode, self._wheels[1].mode)

    # -- time --------------------------------------------------------------

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass: run the 10 ms control ticks due in that
        time and advance the body between them.

        In steady speed mode (both wheels in speed mode, the motors already
        at their commands) a tick changes nothing but the speed measurement,
        so the ticks up to the one before the last due are merged into one
        body step, and the last tick is run on its own so that ``E`` is the
        pulses counted in the last 10 ms: the same motion for a fraction of
        the cost (the body's own integration is exact per step).
        """
        end = self.time + dt
        body = self.body
        while True:
            tick_time = self._ticks * CONTROL_PERIOD
            if tick_time >= end:
                break
            if self._steady():
                last_due = math.ceil(end / CONTROL_PERIOD) - 1
                if last_due * CONTROL_PERIOD >= end:  # float edge: end on a tick
                    last_due -= 1
                # Merge up to the tick before the last one due: the last
                # tick is then run on its own, so E is the pulses counted in
                # that 10 ms, as on the robot (a wheel that was held and let
                # go reads its new speed, not an average since the merge).
                if last_due - 1 > self._ticks:
                    self._ticks = last_due - 1
                    tick_time = self._ticks * CONTROL_PERIOD
            if tick_time > self.time:
                body.advance(tick_time - self.time)
                self.time = tick_time
            self._control_tick()
            self._ticks += 1
        if end > self.time:
            body.advance(end - self.time)
            self.time = end

    def _steady(self) -> bool:
        left, right = self._wheels
        return (
            left.mode == SPEED_MODE
            and right.mode == SPEED_MODE
            and left.motor == left.speed_command
            and right.motor == right.speed_command
        )

    def advance_to(self, t: float) -> None:
        """Advance to simulated time ``t`` seconds (no-op if in the past)."""
        if t > self.time:
            self.advance(t - self.time)

    def _control_tick(self) -> None:
        left_pulses, right_pulses = self.body.wheel_pulses()
        left, right = self._wheels
        # Ticks merged by advance() are measured as their average speed.
        periods = max(self._ticks - self._measured_tick, 1)
        self._measured_tick = self._ticks
        # One pass per wheel: a wheel's motor step reads its own state only
        # (never the other wheel's measurement), so measuring and stepping
        # each wheel in turn gives what measuring both, then stepping both
        # gave.
        for wheel, p, index in ((left, left_pulses, 0), (right, right_pulses, 1)):
            wheel.measured = round((p - wheel.last_pulses) / periods)
            wheel.last_pulses = p
            if wheel.mode == SPEED_MODE:
                wheel.motor = wheel.speed_command
            else:
                wheel.motor = self._position_step(wheel, p, index)
        self.body.set_wheel_speeds(left.motor, right.motor)

    def _position_step(self, wheel: _Wheel, pulses: float, index: int) -> float:
        """One tick of the trapezoidal profile; returns the wheel speed for
        the next 10 ms, pulses per 10 ms."""
        max_speed = self.profile[2 * index]
        acceleration = self.profile[2 * index + 1] / ACCELERATION_SCALE
        error = wheel.target - (pulses + wheel.offset)  # unrounded position
        if abs(error) < ON_TARGET_TOLERANCE:
            wheel.on_target = True
            wheel.profile_speed = 0.0
            return 0.0
        wheel.on_target = False
        direction = 1.0 if error > 0 else -1.0
        toward = wheel.profile_speed * direction  # speed toward the target
        stopping_distance = toward * toward / (2 * acceleration) if acceleration else math.inf
        if toward < 0 or stopping_distance >= abs(error) or toward > max_speed:
            toward = (
                max(toward - acceleration, 0.0) if toward > 0 else min(toward + acceleration, 0.0)
            )
        else:
            toward = min(toward + acceleration, max_speed)
        # Creep at least one acceleration step so discrete braking cannot
        # stall short of the target, and never overshoot it in one tick.
        if toward >= 0:
            toward = min(max(toward, min(acceleration, max_speed)), abs(error))
        wheel.profile_speed = toward * direction
        return wheel.profile_speed

    # -- bytes -------------------------------------------------------------

    def receive(self, data: bytes) -> bytes:
        """Take host bytes (any chunking; CR, LF or CR LF ends a line; empty
        lines are ignored) and return the replies of the commands completed,
        executed one at a time in order."""
        if not self._buffer and not self._overflowed and data[-1:] in (b"\r", b"\n"):
            # One whole line, as the simulator hands them over: the same as
            # the general path below, without its buffer and split.
            line = data[:-1]
            if b"\r" not in line and b"\n" not in line:  # (_LINE_END, without a regex call)
                if len(line) > MAX_LINE_LENGTH:
                    return PROTOCOL_ERROR_REPLY
                return self.execute(line) if line else b""
        self._buffer += data
        if b"\r" not in data and b"\n" not in data:
            self._check_overflow()
            return b""
        *lines, rest = _LINE_END.split(bytes(self._buffer))
        self._buffer[:] = rest
        replies = []
        for line in lines:
            if self._overflowed:
                self._overflowed = False
                replies.append(PROTOCOL_ERROR_REPLY)
            elif len(line) > MAX_LINE_LENGTH:
                replies.append(PROTOCOL_ERROR_REPLY)
            elif line:
                replies.append(self.execute(line))
        self._check_overflow()
        return b"".join(replies)

    def _check_overflow(self) -> None:
        # A line longer than any command is garbage: forget it now (bounded
        # memory) and refuse it when its end arrives.
        if len(self._buffer) > MAX_LINE_LENGTH:
            self._buffer.clear()
            self._overflowed = True

    def execute(self, line: bytes) -> bytes:
        """Execute one command line (without terminator); returns the reply
        line, CR LF terminated."""
        known = self._parsed.get(line)
        if known is not None:
            # A line parsed before (a loop sends the same few commands): its
            # handler and arguments, without the parse.
            handler, args, reply = known
            values = handler(*args)
            return reply + REPLY_TERMINATOR if values is None else reply + values + REPLY_TERMINATOR
        fields = line.split(b",")
        letter = fields[0][:1].decode("latin-1")
        spec = COMMANDS.get(letter)
        if spec is None:
            return UNKNOWN_COMMAND_REPLY
        try:
            if len(fields[0]) != 1:
                raise Refused(PROTOCOL_ERROR_REPLY)
            if letter == "T":
                return self._turret(fields[1:])
            args = self._arguments(spec, fields[1:])
            handler = getattr(self, "_cmd_" + letter)
            values = handler(*args)
        except Refused as refusal:
            return refusal.reply
        reply = _REPLY_LETTERS[letter]
        # The parse of a valid line is a function of its bytes alone (T, whose
        # answer depends on the turrets, returned above): remembered, bounded.
        if len(self._parsed) >= _PARSED_LINES:
            self._parsed.clear()
        self._parsed[bytes(line)] = (handler, tuple(args), reply)
        if values is None:
            return reply + REPLY_TERMINATOR
        return reply + values + REPLY_TERMINATOR

    @staticmethod
    def _arguments(spec: CommandSpec, raw: list[bytes]) -> list[int]:
        if len(raw) != len(spec.args):
            raise Refused(PROTOCOL_ERROR_REPLY)
        values = []
        for field, text in zip(spec.args, raw):
            if not _INTEGER.fullmatch(text):
                raise Refused(PROTOCOL_ERROR_REPLY)
            value = int(text)
            if not field.accepts(value):
                raise Refused(PROTOCOL_ERROR_REPLY)
            values.append(value)
        return values

    def _turret(self, raw: list[bytes]) -> bytes:
        id_field = COMMANDS["T"].args[0]
        if len(raw) < 2 or not _INTEGER.fullmatch(raw[0]) or not _TURRET_LETTER.fullmatch(raw[1]):
            raise Refused(PROTOCOL_ERROR_REPLY)
        turret_id = int(raw[0])
        if not id_field.accepts(turret_id) or turret_id not in self.turrets:
            raise Refused(PROTOCOL_ERROR_REPLY)
        if not all(_INTEGER.fullmatch(text) for text in raw[2:]):
            raise Refused(PROTOCOL_ERROR_REPLY)
        letter = raw[1].decode("ascii")
        values = self.turrets[turret_id].handle(letter, tuple(int(t) for t in raw[2:]))
        if values is None:
            raise Refused(PROTOCOL_ERROR_REPLY)  # as for an absent turret
        return (
            b"t,"
            + raw[0]
            + b","
            + letter.lower().encode("ascii")
            + _ints(values)
            + REPLY_TERMINATOR
        )

    # -- commands (return None for a bare acknowledgement, else the fields) --

    def _cmd_A(self, kp: int, ki: int, kd: int) -> None:
        self.speed_pid = (kp, ki, kd)

    def _cmd_B(self) -> bytes:
        return b"".join(b"," + v.encode("ascii") for v in self.versions)

    def _cmd_C(self, left: int, right: int) -> None:
        for wheel, target in zip(self._wheels, (left, right)):
            if wheel.mode == SPEED_MODE:
                wheel.profile_speed = float(wheel.measured)
            wheel.mode = POSITION_MODE
            wheel.target = target
            wheel.on_target = False

    def _cmd_D(self, left: int, right: int) -> None:
        self._speed_mode(float(left), float(right))

    def _speed_mode(self, left: float, right: float) -> None:
        for wheel, speed in zip(self._wheels, (left, right)):
            wheel.mode = SPEED_MODE
            wheel.speed_command = speed
            wheel.profile_speed = 0.0

    def _cmd_E(self) -> bytes:
        return _ints(
            max(-MEASURED_SPEED_MAX, min(MEASURED_SPEED_MAX, w.measured)) for w in self._wheels
        )

    def _cmd_F(self, kp: int, ki: int, kd: int) -> None:
        self.position_pid = (kp, ki, kd)

    def _cmd_G(self, left: int, right: int) -> None:
        pulses = self.body.wheel_pulses()
        for wheel, p, value in zip(self._wheels, pulses, (left, right)):
            target_offset = wheel.target - wheel.counter(p)  # keep C targets relative
            wheel.offset = value - round(p)
            if wheel.mode == POSITION_MODE:
                wheel.target = wheel.counter(p) + target_offset

    def _cmd_H(self) -> bytes:
        return _ints(self.counters)

    def _cmd_I(self, channel: int) -> bytes:
        return _ints((self.adc[channel],))

    def _cmd_J(self, vmax_left: int, acc_left: int, vmax_right: int, acc_right: int) -> None:
        self.profile = (vmax_left, acc_left, vmax_right, acc_right)

    def _cmd_K(self) -> bytes:
        pulses = self.body.wheel_pulses()
        fields = []
        for wheel, p in zip(self._wheels, pulses):
            if wheel.mode == POSITION_MODE:
                error = wheel.target - wheel.counter(p)
                fields += [int(wheel.on_target), POSITION_MODE, error]
            else:
                error = round(wheel.speed_command) - wheel.measured
                fields += [int(error == 0), SPEED_MODE, error]
        return _ints(fields)

    def _cmd_L(self, led: int, action: int) -> None:
        self.leds[led] = 1 - self.leds[led] if action == LED_TOGGLE else action

    def _cmd_N(self) -> bytes:
        return _sensor_fields("proximity", self.body.proximity())

    def _cmd_O(self) -> bytes:
        return _sensor_fields("ambient light", self.body.ambient())

    def _cmd_P(self, left: int, right: int) -> None:
        self._speed_mode(left * PWM_TO_SPEED, right * PWM_TO_SPEED)

    def _cmd_R(self, address: int) -> bytes:
        return _ints((self.bus[address],))

    def _cmd_W(self, data: int, address: int) -> None:
        self.bus[address] = data
