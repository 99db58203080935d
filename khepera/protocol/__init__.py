"""Khepera II RS232 ASCII protocol: the command table and its codec (sans-I/O).

This module is shared by the driver (which builds commands and parses
replies) and the simulated firmware in :mod:`fakes` (which parses commands
and builds replies), so both sides agree on every letter, field count and
range. It does no I/O.

Framing: a command is one upper-case letter, then optional decimal integers
each preceded by a comma, no spaces, terminated by CR (the driver sends CR;
the firmware accepts CR, LF or CR LF). A reply is the letter in lower case,
then ``,v1,v2...``, then CR LF. A line starting with ``z,`` is a refusal.
Facts and sources: docs/protocol.md.
"""

from __future__ import annotations

from khepera.protocol.table import (
    COMMAND_TERMINATOR as COMMAND_TERMINATOR,
    REPLY_TERMINATOR as REPLY_TERMINATOR,
    MAX_LINE_LENGTH as MAX_LINE_LENGTH,
    REFUSAL_PREFIX as REFUSAL_PREFIX,
    UNKNOWN_COMMAND_TEXT as UNKNOWN_COMMAND_TEXT,
    PROTOCOL_ERROR_TEXT as PROTOCOL_ERROR_TEXT,
    BITS_PER_BYTE as BITS_PER_BYTE,
    BAUD_RATES as BAUD_RATES,
    DEFAULT_BAUD as DEFAULT_BAUD,
    SPEED_MAX as SPEED_MAX,
    MEASURED_SPEED_MAX as MEASURED_SPEED_MAX,
    POSITION_TARGET_MAX as POSITION_TARGET_MAX,
    COUNTER_MIN as COUNTER_MIN,
    COUNTER_MAX as COUNTER_MAX,
    PWM_MAX as PWM_MAX,
    SENSOR_MAX as SENSOR_MAX,
    PID_MAX as PID_MAX,
    ADC_CHANNELS as ADC_CHANNELS,
    BUS_ADDRESS_MAX as BUS_ADDRESS_MAX,
    SENSOR_COUNT as SENSOR_COUNT,
    Field as Field,
    CommandSpec as CommandSpec,
    _pid as _pid,
    _eight as _eight,
    _LR_SPEED as _LR_SPEED,
    COMMANDS as COMMANDS,
    TURRET_VALUE_MIN as TURRET_VALUE_MIN,
    TURRET_VALUE_MAX as TURRET_VALUE_MAX,
    TURRET_ID_MAX as TURRET_ID_MAX,
    ADC_FULL_SCALE_VOLTS as ADC_FULL_SCALE_VOLTS,
    LED_OFF as LED_OFF,
    LED_ON as LED_ON,
    LED_TOGGLE as LED_TOGGLE,
    MODE_SPEED as MODE_SPEED,
    MODE_POSITION as MODE_POSITION,
)
from khepera.protocol.replies import (
    Ack as Ack,
    Versions as Versions,
    Speed as Speed,
    Position as Position,
    Proximity as Proximity,
    Ambient as Ambient,
    MotionStatus as MotionStatus,
    AdcValue as AdcValue,
    BusByte as BusByte,
    TurretReply as TurretReply,
    Reply as Reply,
    _READING_TYPES as _READING_TYPES,
    _reading_fields as _reading_fields,
)
from khepera.protocol.clean import (
    _FAST_REPLY as _FAST_REPLY,
    _SHARED_BOUNDS as _SHARED_BOUNDS,
    TOKEN_TABLE_SPAN as TOKEN_TABLE_SPAN,
    _token_readings as _token_readings,
    _TOKEN_READINGS as _TOKEN_READINGS,
    _ACKS as _ACKS,
    parse_clean_reply as parse_clean_reply,
)
from khepera.protocol.codec import (
    _INTEGER as _INTEGER,
    _VERSION as _VERSION,
    _PRINTABLE as _PRINTABLE,
    _REPLY_SHAPE as _REPLY_SHAPE,
    _show as _show,
    _check_int as _check_int,
    _TURRET_ARG as _TURRET_ARG,
    Command as Command,
    build as build,
    build_turret as build_turret,
    _strip_terminator as _strip_terminator,
    _parse_int as _parse_int,
    _parse_own as _parse_own,
    _as_spec as _as_spec,
    is_banner as is_banner,
    _well_formed_reply_to as _well_formed_reply_to,
    parse_reply as parse_reply,
    format_reply as format_reply,
)
from khepera.protocol.lengths import (
    _INT_REPLY_SHAPE as _INT_REPLY_SHAPE,
    max_reply_length as max_reply_length,
    _MAX_REPLY_LENGTH as _MAX_REPLY_LENGTH,
    _max_reply_length as _max_reply_length,
    min_reply_length as min_reply_length,
    MIN_REFUSAL_LENGTH as MIN_REFUSAL_LENGTH,
    bytes_due as bytes_due,
)
from khepera.protocol.framing import (
    LineFramer as LineFramer,
    ReplyMatcher as ReplyMatcher,
)
