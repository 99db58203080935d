"""Export a recording to MCAP, so demonstrations open in robotics log viewers
(Foxglove, the mcap CLI, ...). Needs the ``mcap`` extra, imported lazily.

The MCAP file holds, all JSON-encoded with JSON-schema schemas:

- channel ``/khepera/stage``: one message per stage, the same fields as a
  stage line of the recording (k, t, action, proximity, and ambient,
  position, speed when present, marks);
- channel ``/khepera/marks``: one message at the first stage and one at each
  stage where the set of marks changes: k, t, marks (the set from here on),
  started and ended (the marks that begin and end at this stage);
- metadata record ``khepera-recording``: every header field, each value as a
  JSON text (MCAP metadata values are strings).

Timestamps (log and publish time) come from the stage time t: nanoseconds
since the Unix epoch of the header's ``start`` plus t; when the header has no
start, nanoseconds since the start of the stream (t alone).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from khepera.errors import ConfigError, RecordingError
from khepera.recording import Recording, open_recording, stage_to_dict

if TYPE_CHECKING:
    from mcap.writer import Writer

STAGE_TOPIC = "/khepera/stage"
MARKS_TOPIC = "/khepera/marks"
METADATA_NAME = "khepera-recording"
PROFILE = ""  # no ROS profile: plain JSON messages
INSTALL_HINT = "pip install 'khepera-psl[mcap]'"

_INT = {"type": "integer"}
_PAIR = {"type": "array", "items": _INT, "minItems": 2, "maxItems": 2}
_EIGHT = {
    "type": "array",
    "items": {"type": "integer", "minimum": 0, "maximum": 1023},
    "minItems": 8,
    "maxItems": 8,
}
_NAMES = {"type": "array", "items": {"type": "string"}, "uniqueItems": True}

STAGE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "khepera.Stage",
    "description": "One stage of the sensor-motor loop: the action u_k and the observation "
    "after it.",
    "type": "object",
    "properties": {
        "k": {"type": "integer", "minimum": 0, "description": "stage index"},
        "t": {"type": "number", "description": "seconds since the stream started"},
        "action": {**_PAIR, "description": "(left, right) speed commanded, pulses per 10 ms"},
        "proximity": {**_EIGHT, "description": "IR proximity, 0..1023, higher = closer"},
        "ambient": {**_EIGHT, "description": "ambient light, 0..1023, lower = brighter"},
        "position": {**_PAIR, "description": "wheel position counters, pulses"},
        "speed": {**_PAIR, "description": "measured wheel speeds, pulses per 10 ms"},
        "marks": {**_NAMES, "description": "skills the teacher marked at this stage"},
    },
    "required": ["k", "t", "action", "proximity", "marks"],
    "additionalProperties": False,
}

MARKS_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "khepera.Marks",
    "description": "The set of skill marks from this stage on (published when it changes).",
    "type": "object",
    "properties": {
        "k": {"type": "integer", "minimum": 0},
        "t": {"type": "number", "description": "seconds since the stream started"},
        "marks": {**_NAMES, "description": "active marks from this stage on"},
        "started": {**_NAMES, "description": "marks that begin at this stage"},
        "ended": {**_NAMES, "description": "marks that end at this stage"},
    },
    "required": ["k", "t", "marks", "started", "ended"],
    "additionalProperties": False,
}

_UINT64_MAX = 2**64 - 1


class MissingExtra(ConfigError):
    """An optional dependency (a package extra) is not installed."""


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_mcap` wrote: counts of stage and mark messages."""

    path: str
    stages: int
    mark_changes: int


def _writer_class() -> type[Writer]:
    try:
        from mcap.writer import Writer
    except ImportError:
        raise MissingExtra(
            f"MCAP export needs the mcap package, which is not installed: {INSTALL_HINT}."
        ) from None
    return Writer


_EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)


def _epoch_ns(start: str | None) -> int:
    """Nanoseconds from the Unix epoch to ``start`` (ISO 8601), exactly: integer
    arithmetic, because a float of ~1.8e18 ns is off by hundreds of ns."""
    if start is None:
        return 0
    moment = datetime.fromisoformat(start)
    if moment.tzinfo is None:
        # a time without zone is taken as UTC rather than the exporting machine's zone.
        moment = moment.replace(tzinfo=timezone.utc)
    delta = moment - _EPOCH
    nanoseconds = ((delta.days * 86400 + delta.seconds) * 10**6 + delta.microseconds) * 1000
    if nanoseconds < 0:
        raise RecordingError(
            f"the recording starts at {start}, before 1970, which MCAP's "
            "unsigned timestamps cannot hold."
        )
    return nanoseconds


def export_mcap(
    recording: Recording | str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    overwrite: bool = False,
) -> ExportSummary:
    """Write ``recording`` (a :class:`Recording` or a path) as MCAP to ``out``.

    The file appears complete or not at all (written beside, then renamed).
    Raises :class:`MissingExtra` without mcap, :class:`RecordingError` for an
    unreadable recording, an existing ``out`` (unless ``overwrite``) or times
    that do not fit MCAP's 64-bit nanoseconds.
    """
    Writer = _writer_class()
    if not isinstance(recording, Recording):
        recording = open_recording(recording)
    out = Path(out)
    if out.exists() and not overwrite:
        raise RecordingError(f"{out} exists; choose another name or allow overwriting.")
    base_ns = _epoch_ns(recording.header.start)
    times = []
    for stage in recording.stages:
        log_time = base_ns + int(round(stage.t * 1e9))
        if log_time > _UINT64_MAX:
            raise RecordingError(
                f"stage k={stage.k} at t={stage.t} s is too late for MCAP's "
                "64-bit nanosecond timestamps."
            )
        times.append(log_time)

    partial = out.with_name(out.name + ".partial")
    mark_changes = 0
    try:
        with open(partial, "wb") as stream:
            writer = Writer(stream)
            writer.start(profile=PROFILE, library="khepera-psl")
            stage_schema = writer.register_schema(
                name="khepera.Stage", encoding="jsonschema", data=json.dumps(STAGE_SCHEMA).encode()
            )
            marks_schema = writer.register_schema(
                name="khepera.Marks", encoding="jsonschema", data=json.dumps(MARKS_SCHEMA).encode()
            )
            stage_channel = writer.register_channel(
                topic=STAGE_TOPIC, message_encoding="json", schema_id=stage_schema
            )
            marks_channel = writer.register_channel(
                topic=MARKS_TOPIC, message_encoding="json", schema_id=marks_schema
            )
            writer.add_metadata(
                METADATA_NAME,
                {key: json.dumps(value) for key, value in recording.header.to_dict().items()},
            )
            previous: frozenset[str] | None = None
            for sequence, (stage, log_time) in enumerate(zip(recording.stages, times)):
                writer.add_message(
                    channel_id=stage_channel,
                    log_time=log_time,
                    publish_time=log_time,
                    sequence=sequence,
                    data=json.dumps(stage_to_dict(stage)).encode(),
                )
                if previous is None or stage.marks != previous:
                    before = previous or frozenset()
                    change = {
                        "k": stage.k,
                        "t": stage.t,
                        "marks": sorted(stage.marks),
                        "started": sorted(stage.marks - before),
                        "ended": sorted(before - stage.marks),
                    }
                    writer.add_message(
                        channel_id=marks_channel,
                        log_time=log_time,
                        publish_time=log_time,
                        sequence=mark_changes,
                        data=json.dumps(change).encode(),
                    )
                    mark_changes += 1
                    previous = stage.marks
            writer.finish()
        os.replace(partial, out)
    except OSError as error:
        raise RecordingError(f"cannot write {out}: {error.strerror or error}.") from None
    finally:
        if partial.exists():
            partial.unlink()
    return ExportSummary(path=str(out), stages=len(recording.stages), mark_changes=mark_changes)


__all__ = [
    "STAGE_TOPIC",
    "MARKS_TOPIC",
    "METADATA_NAME",
    "STAGE_SCHEMA",
    "MARKS_SCHEMA",
    "MissingExtra",
    "ExportSummary",
    "export_mcap",
]
