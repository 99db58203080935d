"""The line format of a recording: its header, a stage as a JSON object, and
the checks of every value read back (docs/recordings.md; the files are
written and read by :mod:`khepera.recording`). No I/O."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, NoReturn
from collections.abc import Iterable

from khepera.errors import ConfigError
from khepera.events import Discretizer, is_int, short_repr
from khepera.protocol import (
    COUNTER_MAX,
    COUNTER_MIN,
    MEASURED_SPEED_MAX,
    SENSOR_COUNT,
    SENSOR_MAX,
    SPEED_MAX,
)
from khepera.stage import Stage

FORMAT = "khepera-recording"
VERSION = 1
#: File name suffix of recordings (what :func:`load_demonstrations` looks for).
SUFFIX = ".jsonl"
#: No line of a recording is longer: a longer "line" is not a recording
#: (binary junk, another file), and reading stops before holding it in memory.
MAX_LINE_BYTES = 1 << 20

_HEADER_REQUIRED = {
    "format",
    "version",
    "port",
    "baud",
    "rate_hz",
    "robot",
    "discretizer",
    "skill",
    "start",
    "metadata",
}
_STAGE_REQUIRED = {"k", "t", "action", "proximity", "marks"}
#: ``autonomous`` (true) marks a stage the robot drove itself (``teleop --learn``
#: after a hand-over to PSL): recorded, never learned as a demonstration.
_STAGE_OPTIONAL = {"ambient", "position", "speed", "autonomous"}


class _Invalid(Exception):
    """A problem found by a field check, before the file and line are known."""


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _int_list(value: Any, name: str, count: int, lo: int, hi: int, unit: str) -> tuple[int, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise _Invalid(f"{name} is {short_repr(value)}, not a list of {count} integers")
    for item in value:  # the common case first: plain ints in range, kept as they are
        if type(item) is not int or not lo <= item <= hi:
            break
    else:
        return tuple(value)
    for item in value:
        if not is_int(item):
            raise _Invalid(f"{name} holds {short_repr(item)}, which is not an integer")
        if not lo <= item <= hi:
            raise _Invalid(f"{name} value {item} is outside {lo}..{hi} {unit}".rstrip())
    return tuple(int(item) for item in value)


# -- header -----------------------------------------------------------------------


@dataclass(frozen=True)
class RecordingHeader:
    """The first line of a recording.

    Attributes:
        port: the pyserial URL of the robot (e.g. ``"sim://"``), or None.
        rate_hz: the stage rate of the stream, stages per second.
        discretizer: :meth:`Discretizer.settings` the recording is meant for.
        baud: the serial line's baud rate, or None if not known (sim://).
        robot: software versions reported by ``B``, e.g.
            ``{"bios": "5.02", "protocol": "5.01"}``, or None if not known.
        skill: the skill the whole file shows, or None (e.g. a full-task run).
        start: when recording started, ISO 8601 with time zone, or None.
        metadata: free JSON-able data (teacher, arena, notes, ...).
    """

    port: str | None
    rate_hz: float
    discretizer: dict[str, Any]
    baud: int | None = None
    robot: dict[str, Any] | None = None
    skill: str | None = None
    start: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "port": self.port,
            "baud": self.baud,
            "rate_hz": self.rate_hz,
            "robot": self.robot,
            "discretizer": self.discretizer,
            "skill": self.skill,
            "start": self.start,
            "metadata": self.metadata,
        }

    @classmethod
    def from_dict(cls, data: Any) -> RecordingHeader:
        """Validate a decoded header; raises ``_Invalid`` (wrapped by callers)."""
        if not isinstance(data, dict):
            raise _Invalid(f"the header is {short_repr(data)}, not a JSON object")
        if data.get("format") != FORMAT:
            raise _Invalid(
                f"this is not a khepera recording (the header's format is "
                f"{short_repr(data.get('format'))}, expected {FORMAT!r})"
            )
        if not is_int(data.get("version")) or data["version"] != VERSION:
            raise _Invalid(
                f"format version {short_repr(data.get('version'))} is not supported "
                f"(this program reads version {VERSION})"
            )
        keys = set(data)
        if keys != _HEADER_REQUIRED:
            missing, extra = sorted(_HEADER_REQUIRED - keys), sorted(keys - _HEADER_REQUIRED)
            raise _Invalid(
                "the header "
                + " and ".join(
                    part
                    for part in (
                        missing and f"lacks {', '.join(missing)}",
                        extra and f"has unknown fields {', '.join(extra)}",
                    )
                    if part
                )
            )
        port, baud, rate = data["port"], data["baud"], data["rate_hz"]
        if port is not None and not isinstance(port, str):
            raise _Invalid(f"port is {short_repr(port)}, not a URL string or null")
        if baud is not None and not (is_int(baud) and baud > 0):
            raise _Invalid(f"baud is {short_repr(baud)}, not a positive integer or null")
        if not (_is_number(rate) and rate > 0):
            raise _Invalid(
                f"rate_hz is {short_repr(rate)}, not a positive number of stages per second"
            )
        robot = data["robot"]
        if robot is not None and not (
            isinstance(robot, dict) and all(isinstance(v, str) for v in robot.values())
        ):
            raise _Invalid(
                f"robot is {short_repr(robot)}, not an object of version strings or null"
            )
        try:
            Discretizer.from_settings(data["discretizer"])
        except ConfigError as error:
            raise _Invalid(str(error).rstrip(".")) from None
        skill = data["skill"]
        if skill is not None and not (isinstance(skill, str) and skill):
            raise _Invalid(f"skill is {short_repr(skill)}, not a non-empty string or null")
        start = data["start"]
        if start is not None:
            if not isinstance(start, str):
                raise _Invalid(f"start is {short_repr(start)}, not an ISO 8601 time or null")
            try:
                datetime.fromisoformat(start)
            except ValueError:
                raise _Invalid(f"start {short_repr(start)} is not an ISO 8601 time") from None
        if not isinstance(data["metadata"], dict):
            raise _Invalid(f"metadata is {short_repr(data['metadata'])}, not a JSON object")
        return cls(
            port=port,
            rate_hz=float(rate),
            discretizer=data["discretizer"],
            baud=baud,
            robot=robot,
            skill=skill,
            start=start,
            metadata=data["metadata"],
        )


# -- stage lines ----------------------------------------------------------------


def stage_to_dict(stage: Stage, autonomous: bool = False) -> dict[str, Any]:
    """The JSON object of one stage line (absent optional values are left out;
    ``"autonomous": true`` only on a stage the robot drove itself)."""
    line: dict[str, Any] = {
        "k": stage.k,
        "t": stage.t,
        "action": list(stage.action),
        "proximity": list(stage.proximity),
    }
    for name in ("ambient", "position", "speed"):
        value = getattr(stage, name)
        if value is not None:
            line[name] = list(value)
    line["marks"] = sorted(stage.marks) if _all_str(stage.marks) else list(stage.marks)
    if autonomous:
        line["autonomous"] = True
    return line


def _all_str(items: Iterable[object]) -> bool:
    return all(isinstance(item, str) for item in items)


def stage_from_dict(data: Any) -> Stage:
    """Validate a decoded stage line; raises ``_Invalid`` (wrapped by callers)."""
    if not isinstance(data, dict):
        raise _Invalid(f"the line is {short_repr(data)}, not a JSON object")
    keys = set(data)
    if not _STAGE_REQUIRED <= keys or not keys <= _STAGE_REQUIRED | _STAGE_OPTIONAL:
        missing = sorted(_STAGE_REQUIRED - keys)
        extra = sorted(keys - _STAGE_REQUIRED - _STAGE_OPTIONAL)
        raise _Invalid(
            "the stage "
            + " and ".join(
                part
                for part in (
                    missing and f"lacks {', '.join(missing)}",
                    extra and f"has unknown fields {', '.join(extra)}",
                )
                if part
            )
        )
    k, t = data["k"], data["t"]
    if not (is_int(k) and k >= 0):
        raise _Invalid(f"k is {short_repr(k)}, not a stage number >= 0")
    if not (_is_number(t) and t >= 0):
        raise _Invalid(f"t is {short_repr(t)}, not a finite number of seconds >= 0")
    action = _int_list(data["action"], "action", 2, -SPEED_MAX, SPEED_MAX, "pulses/10 ms")
    proximity = _int_list(data["proximity"], "proximity", SENSOR_COUNT, 0, SENSOR_MAX, "")
    optional = {}
    for name, count, lo, hi, unit in (
        ("ambient", SENSOR_COUNT, 0, SENSOR_MAX, ""),
        ("position", 2, COUNTER_MIN, COUNTER_MAX, "pulses"),
        ("speed", 2, -MEASURED_SPEED_MAX, MEASURED_SPEED_MAX, "pulses/10 ms"),
    ):
        value = data.get(name)
        optional[name] = None if value is None else _int_list(value, name, count, lo, hi, unit)
    marks = data["marks"]
    if not isinstance(marks, list):
        raise _Invalid(f"marks is {short_repr(marks)}, not a list of skill names")
    for mark in marks:
        if not (isinstance(mark, str) and mark):
            raise _Invalid(f"marks holds {short_repr(mark)}, which is not a skill name")
    if len(set(marks)) != len(marks):
        raise _Invalid(f"marks {short_repr(marks)} names a skill twice")
    if data.get("autonomous") is not None and not isinstance(data["autonomous"], bool):
        raise _Invalid(f"autonomous is {short_repr(data['autonomous'])}, not true or false")
    # (action, position and speed were read as lists of 2.)
    return Stage(
        k=k,
        t=float(t),
        action=action,  # type: ignore[arg-type]
        proximity=proximity,
        ambient=optional["ambient"],
        position=optional["position"],  # type: ignore[arg-type]
        speed=optional["speed"],  # type: ignore[arg-type]
        marks=frozenset(marks),
    )


class _Sequence:
    """Stage numbers strictly increase and times never go back."""

    def __init__(self, discretizer: Discretizer):
        self.discretizer = discretizer
        self.last: Stage | None = None

    def check(self, stage: Stage) -> None:
        if stage.action not in self.discretizer.actions:
            raise _Invalid(f"action {list(stage.action)} is not in the header's action set")
        last = self.last
        if last is not None:
            if stage.k <= last.k:
                raise _Invalid(f"stage k={stage.k} follows k={last.k}: stage numbers must increase")
            if stage.t < last.t:
                raise _Invalid(
                    f"stage k={stage.k} at t={stage.t!r} s is earlier than "
                    f"k={last.k} at t={last.t!r} s"
                )
        self.last = stage


def _json_line(obj: dict[str, Any]) -> bytes:
    # ASCII only (ensure_ascii), no NaN: every line reads back exactly.
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n").encode("ascii")


def _reject_constant(name: str) -> NoReturn:
    raise ValueError(f"{name} is not a number in this format")


_DECODER = json.JSONDecoder(parse_constant=_reject_constant)


def _decode(raw: bytes) -> Any:
    """bytes of one line -> JSON value; raises _Invalid."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise _Invalid(f"byte {error.start} is not UTF-8 text") from None
    try:
        # json.loads(text, parse_constant=_reject_constant), without making
        # a decoder per line: its BOM check, then one decoder's decode.
        if text.startswith("\ufeff"):
            raise json.JSONDecodeError("Unexpected UTF-8 BOM (decode using utf-8-sig)", text, 0)
        return _DECODER.decode(text)
    except RecursionError:
        raise _Invalid("the JSON is nested too deeply") from None
    except ValueError as error:  # json.JSONDecodeError, over-long integers, NaN
        raise _Invalid(f"it is not valid JSON ({str(error).split(':')[0]})") from None
