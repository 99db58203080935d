"""Demonstration files: JSON lines that survive a crash.

A recording is a text file (``.jsonl``, pure ASCII) of one JSON object per
line. Line 1 is the header; every further line is one stage. The format is
specified in ``docs/recordings.md``; in short::

    {"format": "khepera-recording", "version": 1, "port": "sim://", "baud": 38400,
     "rate_hz": 10.0, "robot": {"bios": "5.02", "protocol": "5.01"},
     "discretizer": {...}, "skill": "load", "start": "2026-12-13T01:00:00.000+00:00",
     "metadata": {}}
    {"k": 0, "t": 0.0, "action": [5, 5], "proximity": [12, ...], "marks": ["load"]}

Writing (:class:`Recorder`, a :class:`~khepera.stage.StageSubscriber`): the
header is written and fsynced when the file is created; each stage is written
and flushed to the operating system as it arrives, so a killed process loses
nothing it has recorded; the file is fsynced at least once a second of wall
time (checked at each stage) and on close, so a power cut loses at most about
the last second.

Reading (:func:`open_recording`) never invents a stage: a file cut off in the
middle of its last line (a crash) gives every complete stage and
``truncated=True``; anything else that is not exactly the format (a corrupt
line in the middle, another version, wrong types, out-of-range values, stage
numbers or times that go backwards, a missing header, binary junk) is a
:class:`~khepera.errors.RecordingError` naming the file, the line and the
problem.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any
from collections.abc import Callable, Iterable, Mapping

from khepera.errors import ConfigError, RecordingError
from khepera.events import Discretizer, short_repr
from khepera.stage import Stage
from khepera.recording_format import (
    FORMAT as FORMAT,
    VERSION as VERSION,
    SUFFIX as SUFFIX,
    MAX_LINE_BYTES as MAX_LINE_BYTES,
    _HEADER_REQUIRED as _HEADER_REQUIRED,
    _STAGE_REQUIRED as _STAGE_REQUIRED,
    _STAGE_OPTIONAL as _STAGE_OPTIONAL,
    _Invalid as _Invalid,
    _is_number as _is_number,
    _int_list as _int_list,
    RecordingHeader as RecordingHeader,
    stage_to_dict as stage_to_dict,
    _all_str as _all_str,
    stage_from_dict as stage_from_dict,
    _Sequence as _Sequence,
    _json_line as _json_line,
    _reject_constant as _reject_constant,
    _decode as _decode,
)

#: Wall-time seconds between fsyncs while recording.
FSYNC_INTERVAL_S = 1.0


# -- writing ---------------------------------------------------------------------


class Recorder:
    """Write a recording as stages arrive: a :class:`StageSubscriber` and a
    context manager.

    Args:
        path: the file to create (``.jsonl`` by convention).
        port, rate_hz, baud, robot, skill, metadata: header fields, see
            :class:`RecordingHeader`.
        discretizer: a :class:`Discretizer` or its settings (default
            ``Discretizer()``); stages whose action is not in its action set
            are refused, so the file always discretizes.
        start: when recording started (default: now, UTC).
        overwrite: replace an existing file (default: refuse).
        fsync_interval: wall-time seconds between fsyncs (default 1).
        monotonic: the wall clock for the fsync interval, seconds.

    Every ``on_stage`` writes one line and flushes it to the operating system
    before returning. The fsync interval is checked when a stage arrives, so
    it holds while stages keep coming (as they do from a running stream); a
    stream that stops closes its subscribers, and ``close`` fsyncs.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        port: str | None,
        rate_hz: float,
        discretizer: Discretizer | Mapping[str, Any] | None = None,
        baud: int | None = None,
        robot: Mapping[str, str] | None = None,
        skill: str | None = None,
        metadata: Mapping[str, Any] | None = None,
        start: datetime | str | None = None,
        overwrite: bool = False,
        fsync_interval: float = FSYNC_INTERVAL_S,
        monotonic: Callable[[], float] = time.monotonic,
    ):
        self.path = Path(path)
        if discretizer is None:
            discretizer = Discretizer()
        settings = (
            discretizer.settings() if isinstance(discretizer, Discretizer) else dict(discretizer)
        )
        if start is None:
            start = datetime.now(timezone.utc)
        if isinstance(start, datetime):
            start = start.isoformat(timespec="milliseconds")
        header = {
            "format": FORMAT,
            "version": VERSION,
            "port": port,
            "baud": baud,
            "rate_hz": rate_hz,
            "robot": None if robot is None else dict(robot),
            "discretizer": settings,
            "skill": skill,
            "start": start,
            "metadata": {} if metadata is None else dict(metadata),
        }
        try:
            self.header = RecordingHeader.from_dict(header)
            header_line = _json_line(self.header.to_dict())
        except _Invalid as error:
            raise RecordingError(f"cannot record to {self.path}: {error}.") from None
        except (TypeError, ValueError) as error:
            raise RecordingError(
                f"cannot record to {self.path}: the metadata is not JSON-able ({error})."
            ) from None
        if len(header_line) > MAX_LINE_BYTES:
            raise RecordingError(
                f"cannot record to {self.path}: the header is longer than {MAX_LINE_BYTES} bytes."
            )
        self._sequence = _Sequence(Discretizer.from_settings(settings))
        self._fsync_interval = fsync_interval
        self._monotonic = monotonic
        try:
            self._file = open(self.path, "wb" if overwrite else "xb")
        except FileExistsError:
            raise RecordingError(
                f"cannot record to {self.path}: the file exists (a recording "
                "is never overwritten unless asked)."
            ) from None
        except OSError as error:
            raise RecordingError(
                f"cannot record to {self.path}: {error.strerror or error}."
            ) from None
        self.stages_written = 0
        try:
            self._file.write(header_line)
            self._sync()
            _fsync_directory(self.path)
        except OSError as error:
            self._file.close()
            raise RecordingError(
                f"cannot write the header of {self.path}: {error.strerror or error}."
            ) from None

    @property
    def closed(self) -> bool:
        return self._file.closed

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())
        self._last_sync = self._monotonic()

    def on_stage(self, stage: Stage, autonomous: bool = False) -> None:
        """Write one stage, flushed; fsync when the interval has passed.
        ``autonomous``: the robot drove this stage itself (not a demonstration)."""
        if self._file.closed:
            raise RecordingError(
                f"the recorder of {self.path} is closed; stage k={stage.k} was not recorded."
            )
        try:
            record = stage_to_dict(stage, autonomous)
            # the reader's own checks, so nothing is written that reads back wrong.
            self._sequence.check(stage_from_dict(record))
            line = _json_line(record)
        except _Invalid as error:
            raise RecordingError(
                f"stage k={getattr(stage, 'k', '?')} cannot be recorded in {self.path}: {error}."
            ) from None
        except (TypeError, ValueError, AttributeError) as error:
            raise RecordingError(
                f"stage {short_repr(stage)} cannot be recorded in {self.path}: {error}."
            ) from None
        try:
            self._file.write(line)
            self._file.flush()
            if self._monotonic() - self._last_sync >= self._fsync_interval:
                self._sync()
        except OSError as error:
            raise RecordingError(
                f"could not write stage k={stage.k} to {self.path}: {error.strerror or error}."
            ) from None
        self.stages_written += 1

    def close(self) -> None:
        """fsync and close; calling it again does nothing."""
        if self._file.closed:
            return
        try:
            self._sync()
        except OSError as error:
            raise RecordingError(
                f"could not finish {self.path}: {error.strerror or error}."
            ) from None
        finally:
            self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _fsync_directory(path: Path) -> None:
    """Make the new file's directory entry durable too (POSIX only)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(path.parent if str(path.parent) else ".", os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# -- reading ---------------------------------------------------------------------


@dataclass(frozen=True)
class Recording:
    """A recording read back: its header, its complete stages, and whether
    the file was cut off (``truncated``) with what was left out (``warnings``).
    ``autonomous``: the positions in ``stages`` (0-based) of the stages the
    robot drove itself (lines with ``"autonomous": true``); empty for a file
    without any."""

    path: str | None
    header: RecordingHeader
    stages: tuple[Stage, ...]
    truncated: bool = False
    warnings: tuple[str, ...] = ()
    autonomous: frozenset[int] = frozenset()

    @property
    def skill(self) -> str | None:
        return self.header.skill

    @property
    def discretizer(self) -> Discretizer:
        return Discretizer.from_settings(self.header.discretizer)

    @property
    def duration(self) -> float:
        """Seconds from the first stage to the last (0 with fewer than two)."""
        return self.stages[-1].t - self.stages[0].t if len(self.stages) > 1 else 0.0

    def events(self) -> list[str]:
        """The event sequence (u_1, y_1, ...) with the header's discretizer."""
        return self.discretizer.events(self.stages)

    def __len__(self) -> int:
        return len(self.stages)


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording; :class:`RecordingError` for anything but a clean
    file or one cut off in its last line."""
    path = Path(path)
    try:
        handle = open(path, "rb")
    except IsADirectoryError:
        raise RecordingError(f"{path} is a directory, not a recording.") from None
    except OSError as error:
        raise RecordingError(f"cannot read {path}: {error.strerror or error}.") from None
    with handle:
        return _read(handle, str(path))


def _read(handle: IO[bytes], name: str) -> Recording:
    header: RecordingHeader | None = None
    sequence: _Sequence | None = None
    stages: list[Stage] = []
    autonomous: set[int] = set()
    warnings: list[str] = []
    truncated = False
    number = 0
    while True:
        try:
            raw = handle.readline(MAX_LINE_BYTES + 1)
        except OSError as error:
            raise RecordingError(
                f"{name}: reading failed after line {number}: {error.strerror or error}."
            ) from None
        if not raw:
            break
        number += 1
        if len(raw) > MAX_LINE_BYTES:
            raise RecordingError(
                f"{name}, line {number}: the line is longer than "
                f"{MAX_LINE_BYTES} bytes, so this is not a recording."
            )
        cut = not raw.endswith(b"\n")
        try:
            value = _decode(raw[:-1] if not cut else raw)
        except _Invalid as error:
            if not cut:
                raise RecordingError(f"{name}, line {number}: {error}.") from None
            # A line without its newline at the end of the file is a write that
            # a crash interrupted: keep what came before, say that it was cut.
            if header is None:
                raise RecordingError(
                    f"{name}, line 1: the header is incomplete (the file "
                    "was cut off before the header was written)."
                ) from None
            truncated = True
            warnings.append(
                f"{name}, line {number}: the file was cut off in the middle of "
                f"this line ({len(raw)} bytes); the {len(stages)} complete stages "
                "before it were read."
            )
            break
        try:
            if header is None:
                header = RecordingHeader.from_dict(value)
                sequence = _Sequence(Discretizer.from_settings(header.discretizer))
            else:
                stage = stage_from_dict(value)
                sequence.check(stage)  # type: ignore[union-attr]  # made with the header
                if value.get("autonomous") is True:
                    autonomous.add(len(stages))
                stages.append(stage)
        except _Invalid as error:
            raise RecordingError(f"{name}, line {number}: {error}.") from None
        if cut:
            # A whole JSON object that only lacks its newline: the crash came
            # between the line and its newline, the line itself is complete.
            truncated = True
            warnings.append(
                f"{name}, line {number}: the last line has no newline; it was "
                "complete and was read."
            )
    if header is None:
        raise RecordingError(f"{name}, line 1: the file is empty, there is no header.")
    return Recording(
        path=name,
        header=header,
        stages=tuple(stages),
        truncated=truncated,
        warnings=tuple(warnings),
        autonomous=frozenset(autonomous),
    )


def _recording_paths(
    source: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
) -> list[Path]:
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if path.is_dir():
            paths = sorted(p for p in path.iterdir() if p.suffix == SUFFIX and p.is_file())
            if not paths:
                raise RecordingError(f"{path} holds no recordings (*{SUFFIX} files).")
            return paths
        return [path]
    return [Path(p) for p in source]


def load_demonstrations(
    source: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    discretizer: Discretizer | None = None,
) -> dict[str | None, list[Recording]]:
    """Read demonstrations grouped by the header's skill.

    Args:
        source: a directory (every ``*.jsonl`` in it, by name), one file, or
            an iterable of files.
        discretizer: the settings every recording must have been made with;
            default: those of the first file. Mixing settings is an error,
            because the files would not discretize alike.

    Returns:
        ``{skill: [Recording, ...]}``, files without a skill (full-task runs)
        under ``None``; keys in order of first appearance, files in order.
    """
    groups: dict[str | None, list[Recording]] = {}
    for path in _recording_paths(source):
        recording = open_recording(path)
        if discretizer is None:
            discretizer = recording.discretizer
        else:
            try:
                discretizer.check_compatible(recording.discretizer, str(path))
            except ConfigError as error:
                raise RecordingError(str(error)) from None
        groups.setdefault(recording.skill, []).append(recording)
    if not groups:
        raise RecordingError("no recordings were given.")
    return groups


def summarize(recording: Recording) -> dict[str, Any]:
    """A JSON-able summary of a recording: what ``khepera inspect`` shows.

    Counts are of stages; ``missing_stages`` counts the stage numbers absent
    between the first and the last (dropped stages); ``measured_rate_hz`` is
    stages per second of stage time.
    """
    stages = recording.stages
    marks: dict[str, int] = {}
    for stage in stages:
        for mark in stage.marks:
            marks[mark] = marks.get(mark, 0) + 1
    discretizer = recording.discretizer
    actions: dict[str, int] = {}
    observations: set[str] = set()
    for stage in stages:
        action, observation = discretizer.stage_events(stage)
        actions[action] = actions.get(action, 0) + 1
        observations.add(observation)
    span = stages[-1].k - stages[0].k + 1 if stages else 0
    return {
        "file": recording.path,
        "truncated": recording.truncated,
        "warnings": list(recording.warnings),
        "header": recording.header.to_dict(),
        "stages": len(stages),
        "first_k": stages[0].k if stages else None,
        "last_k": stages[-1].k if stages else None,
        "missing_stages": span - len(stages),
        "duration_s": recording.duration,
        "measured_rate_hz": (
            (len(stages) - 1) / recording.duration if recording.duration > 0 else None
        ),
        "marks": dict(sorted(marks.items())),
        "unmarked_stages": sum(1 for stage in stages if not stage.marks),
        "overlapping_stages": sum(1 for stage in stages if len(stage.marks) > 1),
        "actions": dict(sorted(actions.items(), key=lambda item: -item[1])),
        "distinct_observations": len(observations),
        "threshold_distances_mm": [round(d, 1) for d in discretizer.threshold_distances_mm()],
    }


__all__ = [
    "FORMAT",
    "VERSION",
    "SUFFIX",
    "MAX_LINE_BYTES",
    "RecordingHeader",
    "Recording",
    "Recorder",
    "open_recording",
    "load_demonstrations",
    "stage_to_dict",
    "stage_from_dict",
    "summarize",
]
