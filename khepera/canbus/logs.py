"""CAN log files: python-can's ``.blf`` and ``.asc`` formats, written with
``can.Logger`` and read back as rebuilt stages (:func:`read_log`,
:class:`LogStageSource`; the log's timestamps drive the timeouts)."""

from __future__ import annotations

import os
from collections.abc import Generator, Iterable, Iterator
from typing import TYPE_CHECKING

from khepera.canbus.assembler import BusStats, ReceivedStage, StageAssembler, received_stages
from khepera.canbus.bus import available_interfaces
from khepera.canbus.codec import Frame, FrameLayout, _import_can
from khepera.errors import ConfigError
from khepera.stage import Stage

if TYPE_CHECKING:
    import can

LOG_SUFFIXES = (".blf", ".asc")


def _check_log_path(path: str | os.PathLike[str]) -> str:
    text = os.fspath(path)
    if not text.lower().endswith(LOG_SUFFIXES):
        raise ConfigError(
            f"{text}: a CAN log is a python-can .blf or .asc file (the name says which)."
        )
    return text


#: BLF numbers channels in an unsigned 16-bit field, from 1.
_BLF_CHANNEL_LIMIT = 0xFFFF


def loggable(message: can.Message, path: str) -> can.Message:
    """``message`` fit for the log at ``path``: python-can's BLF writer takes
    a channel name's trailing digits as its number ("virtual:run20240611"
    -> 20240611), which overflows the format's 16 bits; such a channel is
    logged as the writer's default channel instead of failing."""
    if path.lower().endswith(".blf"):
        number = _import_can().util.channel2int(message.channel)
        if number is not None and not 0 <= number < _BLF_CHANNEL_LIMIT - 1:
            message.channel = None
    return message


def write_log(path: str | os.PathLike[str], messages: Iterable[can.Message]) -> int:
    """Write ``can.Message`` objects to a .blf or .asc log with
    ``can.Logger``; returns how many."""
    can_ = _import_can()
    text = _check_log_path(path)
    writer = can_.Logger(text)
    count = 0
    try:
        for message in messages:
            writer.on_message_received(loggable(message, text))
            count += 1
    finally:
        writer.stop()
    return count


def read_log(
    path: str | os.PathLike[str],
    layout: FrameLayout,
    *,
    stage_timeout: float = 0.5,
    assembler: StageAssembler | None = None,
) -> Generator[ReceivedStage, None, None]:
    """Stages rebuilt from a .blf or .asc log read with ``can.LogReader``
    (the log's timestamps drive the timeouts)."""
    can_ = _import_can()
    text = _check_log_path(path)
    if not os.path.exists(text):
        raise FileNotFoundError(2, "No such file or directory", text)
    reader = can_.LogReader(text)
    try:
        frames = ((Frame.from_message(m), float(m.timestamp)) for m in reader)
        yield from received_stages(frames, layout, stage_timeout=stage_timeout, assembler=assembler)
    finally:
        stop = getattr(reader, "stop", None)
        if callable(stop):
            stop()


def is_log_path(spec: str) -> bool:
    """True when ``spec`` names a .blf or .asc log rather than
    INTERFACE:CHANNEL: it ends so, and what stands before its first colon
    is not an interface of python-can's."""
    text = str(spec)
    interface, colon, _ = text.partition(":")
    return text.lower().endswith(LOG_SUFFIXES) and not (
        colon and interface.strip() in available_interfaces()
    )


class LogStageSource:
    """Stages rebuilt from a .blf or .asc log, read like
    :class:`CanStageSource`: iterate for :class:`ReceivedStage` records, or
    :meth:`stages`; ``stats`` is filled as the log is read."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        layout: FrameLayout,
        *,
        stage_timeout: float = 0.5,
        max_stages: int | None = None,
        name: str | None = None,
    ):
        self.path = _check_log_path(path)
        self.layout = layout
        self.assembler = StageAssembler(layout, stage_timeout=stage_timeout)
        self.max_stages = max_stages
        self.name = name or self.path

    @property
    def stats(self) -> BusStats:
        return self.assembler.stats

    def __iter__(self) -> Iterator[ReceivedStage]:
        stages = read_log(self.path, self.layout, assembler=self.assembler)
        try:
            for received in stages:
                yield received
                if self.max_stages is not None and self.stats.stages >= self.max_stages:
                    return
        finally:
            stages.close()

    def stages(self) -> Iterator[Stage]:
        for received in self:
            yield received.stage
