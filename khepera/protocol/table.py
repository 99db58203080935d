"""The command table of the Khepera II protocol: every letter, its
fields and their ranges, and the wire's constants (sans-I/O)."""

from __future__ import annotations

from dataclasses import dataclass


#: Terminator the driver sends after every command.
COMMAND_TERMINATOR = b"\r"
#: Terminator of every reply line from the robot.
REPLY_TERMINATOR = b"\r\n"
#: Replies from the robot are at most ~42 characters; a "line" longer than
#: this is garbage (wrong baud rate, noise) and is discarded by the framer.
MAX_LINE_LENGTH = 200
#: Prefix of a refusal line.
REFUSAL_PREFIX = b"z,"
#: Refusal texts of the simulated firmware (the real BIOS's exact texts are
#: unconfirmed; any ``z,`` line is a refusal).
UNKNOWN_COMMAND_TEXT = "Command not found"
PROTOCOL_ERROR_TEXT = "Protocol error"

#: Bits on the wire per byte at 8N2: start + 8 data + 2 stop.
BITS_PER_BYTE = 11
#: Baud rates selectable by the robot's start mode.
BAUD_RATES = (9600, 19200, 38400, 57600, 115200)
DEFAULT_BAUD = 38400

SPEED_MAX = 127  # D: pulses per 10 ms (about 8 mm/s each)
MEASURED_SPEED_MAX = 255  # E: plausibility bound for measured speed
POSITION_TARGET_MAX = 2**23 - 2  # C: encoder pulses
COUNTER_MIN, COUNTER_MAX = -(2**31), 2**31 - 1  # G/H: 32-bit counters
PWM_MAX = 255  # P
SENSOR_MAX = 1023  # N/O/I: 10-bit A/D
PID_MAX = 32767  # A/F gains
ADC_CHANNELS = 6  # I: channels 0..5
BUS_ADDRESS_MAX = 63  # R/W extension bus
SENSOR_COUNT = 8


@dataclass(frozen=True)
class Field:
    """One integer field of a command or reply, with its inclusive range."""

    name: str
    lo: int
    hi: int
    unit: str = ""

    def accepts(self, value: int) -> bool:
        return self.lo <= value <= self.hi


@dataclass(frozen=True)
class CommandSpec:
    """One command of the protocol table.

    ``args`` are the integer arguments the host sends, ``reply`` the integer
    fields of the reply (empty for setters, which answer the bare letter).
    ``B`` (version strings) and ``T`` (turret pass-through, variable fields)
    have special reply shapes, flagged by ``reply_kind``.
    """

    letter: str
    name: str
    args: tuple[Field, ...]
    reply: tuple[Field, ...]
    doc: str
    reply_kind: str = "ints"  # "ints" | "versions" | "turret"

    @property
    def reply_letter(self) -> str:
        return self.letter.lower()

    @property
    def is_setter(self) -> bool:
        return self.reply_kind == "ints" and not self.reply


def _pid(prefix: str) -> tuple[Field, ...]:
    return tuple(Field(f"{prefix}{g}", 0, PID_MAX) for g in ("kp", "ki", "kd"))


def _eight(prefix: str) -> tuple[Field, ...]:
    return tuple(Field(f"{prefix}{i}", 0, SENSOR_MAX) for i in range(SENSOR_COUNT))


_LR_SPEED = (
    Field("left", -SPEED_MAX, SPEED_MAX, "pulses/10ms"),
    Field("right", -SPEED_MAX, SPEED_MAX, "pulses/10ms"),
)

COMMANDS: dict[str, CommandSpec] = {
    spec.letter: spec
    for spec in (
        CommandSpec(
            "A", "set_speed_pid", _pid(""), (), "speed controller PID gains; default 3800,800,100"
        ),
        CommandSpec(
            "B",
            "version",
            (),
            (),
            "BIOS and protocol versions, e.g. b,5.02,5.01",
            reply_kind="versions",
        ),
        CommandSpec(
            "C",
            "move_to",
            (
                Field("left", -POSITION_TARGET_MAX, POSITION_TARGET_MAX, "pulses"),
                Field("right", -POSITION_TARGET_MAX, POSITION_TARGET_MAX, "pulses"),
            ),
            (),
            "position to reach (position mode), encoder pulses",
        ),
        CommandSpec(
            "D", "set_speed", _LR_SPEED, (), "wheel speeds, pulses per 10 ms (1 unit ~ 8 mm/s)"
        ),
        CommandSpec(
            "E",
            "read_speed",
            (),
            (
                Field("left", -MEASURED_SPEED_MAX, MEASURED_SPEED_MAX, "pulses/10ms"),
                Field("right", -MEASURED_SPEED_MAX, MEASURED_SPEED_MAX, "pulses/10ms"),
            ),
            "instantaneous wheel speeds",
        ),
        CommandSpec(
            "F",
            "set_position_pid",
            _pid(""),
            (),
            "position controller PID gains; default 3000,20,4000",
        ),
        CommandSpec(
            "G",
            "set_position",
            (
                Field("left", COUNTER_MIN, COUNTER_MAX, "pulses"),
                Field("right", COUNTER_MIN, COUNTER_MAX, "pulses"),
            ),
            (),
            "set the 32-bit position counters",
        ),
        CommandSpec(
            "H",
            "read_position",
            (),
            (
                Field("left", COUNTER_MIN, COUNTER_MAX, "pulses"),
                Field("right", COUNTER_MIN, COUNTER_MAX, "pulses"),
            ),
            "read the position counters, ~12 pulses per mm",
        ),
        CommandSpec(
            "I",
            "read_adc",
            (Field("channel", 0, ADC_CHANNELS - 1),),
            (Field("value", 0, SENSOR_MAX),),
            "10-bit A/D converter, 0..4.096 V",
        ),
        CommandSpec(
            "J",
            "set_profile",
            (
                Field("max_speed_left", 0, SPEED_MAX, "pulses/10ms"),
                Field("acceleration_left", 0, 255, "pulses/256/10ms^2"),
                Field("max_speed_right", 0, SPEED_MAX, "pulses/10ms"),
                Field("acceleration_right", 0, 255, "pulses/256/10ms^2"),
            ),
            (),
            "speed profile of position mode; default 20,64,20,64",
        ),
        CommandSpec(
            "K",
            "motion_status",
            (),
            (
                Field("on_target_left", 0, 1),
                Field("mode_left", 0, 1),
                Field("error_left", COUNTER_MIN, COUNTER_MAX, "pulses"),
                Field("on_target_right", 0, 1),
                Field("mode_right", 0, 1),
                Field("error_right", COUNTER_MIN, COUNTER_MAX, "pulses"),
            ),
            "motion controller status; mode 0 = speed, 1 = position",
        ),
        CommandSpec(
            "L",
            "set_led",
            (Field("led", 0, 1), Field("action", 0, 2)),
            (),
            "LED 0 or 1; action 0 off, 1 on, 2 toggle",
        ),
        CommandSpec(
            "N",
            "read_proximity",
            (),
            _eight("ir"),
            "eight IR proximity values, 0..1023, higher = closer",
        ),
        CommandSpec(
            "O",
            "read_ambient",
            (),
            _eight("ambient"),
            "eight ambient light values, 0..1023, lower = brighter, ~500 dark",
        ),
        CommandSpec(
            "P",
            "set_pwm",
            (Field("left", -PWM_MAX, PWM_MAX), Field("right", -PWM_MAX, PWM_MAX)),
            (),
            "direct motor PWM",
        ),
        CommandSpec(
            "R",
            "read_bus",
            (Field("address", 0, BUS_ADDRESS_MAX),),
            (Field("byte", 0, 255),),
            "read the extension bus",
        ),
        CommandSpec(
            "T",
            "turret",
            (Field("turret", 0, 255),),
            (),
            "pass a command to a turret: T,id,LETTER[,args]; reply t,id,letter[,values]",
            reply_kind="turret",
        ),
        CommandSpec(
            "W",
            "write_bus",
            (Field("data", 0, 255), Field("address", 0, BUS_ADDRESS_MAX)),
            (),
            "write the extension bus (data first, then address)",
        ),
    )
}


#: Range of the integer arguments and reply values of turret pass-through
#: (``T``): the turrets' own tables are not in our sources, so only "fits a
#: 32-bit signed integer" is checked.
TURRET_VALUE_MIN, TURRET_VALUE_MAX = COUNTER_MIN, COUNTER_MAX
TURRET_ID_MAX = 255
#: Full-scale voltage of the A/D converter (``I``), volts, for 1024 counts.
ADC_FULL_SCALE_VOLTS = 4.096

LED_OFF, LED_ON, LED_TOGGLE = 0, 1, 2
MODE_SPEED, MODE_POSITION = 0, 1
