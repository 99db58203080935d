"""The python-can shell of the bus: open ``INTERFACE:CHANNEL``, publish the
stages of a loop (:class:`CanPublisher`), rebuild them from a live bus
(:class:`CanStageSource`). python-can is imported only when a bus is used."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from khepera.canbus.assembler import BusStats, ReceivedStage, StageAssembler
from khepera.canbus.codec import Frame, FrameLayout, _import_can, encode_stage
from khepera.errors import ConfigError, KheperaError
from khepera.stage import Stage

if TYPE_CHECKING:
    import can


class CanBusError(KheperaError):
    """The CAN bus could not be opened, or failed while sending or receiving."""


def available_interfaces() -> list[str]:
    """The interface names python-can offers, sorted."""
    return sorted(_import_can().interfaces.VALID_INTERFACES)


def parse_bus_spec(spec: str, option: str = "the CAN bus") -> tuple[str, str]:
    """``"INTERFACE:CHANNEL"`` -> (interface, channel), split at the first
    colon (a channel may contain colons). One-sentence ConfigError when it
    does not parse or names an interface python-can does not have."""
    interface, colon, channel = str(spec).partition(":")
    interface, channel = interface.strip(), channel.strip()
    if not colon or not interface or not channel:
        raise ConfigError(
            f"{option} {spec!r}: expected INTERFACE:CHANNEL, e.g. virtual:demo or socketcan:can0."
        )
    offered = available_interfaces()
    if interface not in offered:
        raise ConfigError(
            f"{option} {spec!r}: python-can has no interface {interface!r}; it "
            f"offers {', '.join(offered)}."
        )
    return interface, channel


def open_bus(spec: str, *, fd: bool = False, option: str = "the CAN bus") -> can.BusABC:
    """Open ``"INTERFACE:CHANNEL"`` with python-can, ignoring python-can's
    config files (the spec says everything). Raises ConfigError or
    CanBusError with one sentence that lists the interfaces python-can
    offers."""
    interface, channel = parse_bus_spec(spec, option)
    can_ = _import_can()
    options: dict[str, object] = {"fd": True} if fd else {}
    if interface == "virtual" and fd:
        options = {"protocol": can_.CanProtocol.CAN_FD}
    try:
        bus: can.BusABC = can_.Bus(
            interface=interface, channel=channel, ignore_config=True, **options
        )
        return bus
    except (
        can_.CanError,
        NotImplementedError,
        OSError,
        ImportError,
        ValueError,
        TypeError,
    ) as error:
        reason = str(error).strip().rstrip(".") or type(error).__name__
        raise CanBusError(
            f"{option} {spec!r}: python-can could not open channel {channel!r} "
            f"on interface {interface!r} ({reason}); it offers "
            f"{', '.join(available_interfaces())}."
        ) from None


class CanPublisher:
    """A stage sink that puts every stage on the bus, with the stage's
    lambdas (:attr:`Stage.lambdas`, set by the loop's recognition annotator)
    when it has them: every stage carries its own, so the publisher does not
    depend on the order it was subscribed in.

    Telemetry: subscribe it with ``loop.subscribe(publisher, critical=False)``,
    so a bus that fails mid-session is reported and dropped while the robot
    goes on. ``owns_bus``: shut the bus down on ``close`` (True when the
    publisher opened it)."""

    def __init__(
        self,
        bus: can.BusABC | None,
        layout: FrameLayout,
        *,
        owns_bus: bool = False,
        name: str = "the CAN publisher",
    ):
        self.bus = bus
        self.layout = layout
        self.owns_bus = owns_bus
        self.name = name
        self.frames_sent = 0
        self.stages_sent = 0

    def on_stage(self, stage: Stage) -> None:
        frames = encode_stage(stage, self.layout, stage.lambdas)
        can_ = _import_can()
        assert self.bus is not None, "a closed publisher has no bus"
        for frame in frames:
            try:
                self.bus.send(frame.to_message())
            except can_.CanError as error:
                raise CanBusError(
                    f"{self.name}: sending stage k={stage.k} failed after "
                    f"{self.stages_sent} stages: {error}."
                ) from error
            self.frames_sent += 1
        self.stages_sent += 1

    def close(self) -> None:
        if self.owns_bus and self.bus is not None:
            self.bus.shutdown()
            self.bus = None


class CanStageSource:
    """Stages rebuilt from a live bus: iterate it for :class:`ReceivedStage`
    records, or call :meth:`stages` for plain stages (to feed
    :func:`khepera.stream.replay`).

    Iteration ends after ``max_stages`` stages, after ``idle_timeout``
    seconds without a rebuilt stage (None: never), or when :meth:`stop` is
    called. ``clock``: seconds, for timeouts (the machine's monotonic
    clock). ``stats`` says what was seen, gaps included."""

    def __init__(
        self,
        bus: can.BusABC | None,
        layout: FrameLayout,
        *,
        stage_timeout: float = 0.5,
        idle_timeout: float | None = None,
        max_stages: int | None = None,
        poll: float = 0.05,
        clock: Callable[[], float] = time.monotonic,
        owns_bus: bool = False,
        on_gap: Callable[[int, int, int], None] | None = None,
        name: str = "the CAN bus",
    ):
        self.bus = bus
        self.layout = layout
        self.assembler = StageAssembler(layout, stage_timeout=stage_timeout, on_gap=on_gap)
        self.idle_timeout = idle_timeout
        self.max_stages = max_stages
        self.poll = poll
        self.clock = clock
        self.owns_bus = owns_bus
        self.name = name
        self._stop = False

    @property
    def stats(self) -> BusStats:
        return self.assembler.stats

    def stop(self) -> None:
        """End the iteration at the next poll (signal-safe: sets a flag)."""
        self._stop = True

    def __iter__(self) -> Iterator[ReceivedStage]:
        can_ = _import_can()
        last_stage = self.clock()
        try:
            while not self._stop:
                if self.max_stages is not None and self.stats.stages >= self.max_stages:
                    return
                try:
                    assert self.bus is not None, "a finished source has no bus"
                    message = self.bus.recv(timeout=self.poll)
                except can_.CanError as error:
                    raise CanBusError(
                        f"{self.name}: receiving failed after {self.stats.stages} stages: {error}."
                    ) from error
                now = self.clock()
                if message is None:
                    self.assembler.expire(now)
                else:
                    for received in self.assembler.feed(Frame.from_message(message), now):
                        last_stage = now
                        yield received
                if self.idle_timeout is not None and now - last_stage > self.idle_timeout:
                    return
        finally:
            if self.owns_bus and self.bus is not None:
                self.bus.shutdown()
                self.bus = None

    def stages(self) -> Iterator[Stage]:
        for received in self:
            yield received.stage
