"""The teleop app's safety layers that do not depend on the app: the
immediate ``D,0,0`` (:func:`write_stop`), the signal guard
(:class:`SignalGuard`) and the stall watchdog (:class:`StallWatchdog`,
raising :class:`LoopStalled`). :mod:`teleop.app` has the whole list."""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any, Protocol

import serial

from khepera import protocol as p
from khepera.robot import SignalStop
from khepera.stream import StreamError

log = logging.getLogger("teleop.app")

STOP_BYTES = p.build("D", 0, 0).encode()


class SupportsWrite(Protocol):
    """A serial port, as far as a stop needs it."""

    def write(self, data: bytes, /) -> int | None: ...


class LoopStalled(StreamError):
    """No stage completed within the watchdog's limit; the motors were stopped."""


def write_stop(port: SupportsWrite, why: str) -> None:
    """``D,0,0`` straight onto the wire, no reply awaited: safe inside a
    signal handler that may have interrupted an exchange (the driver drops
    the stray reply and resends)."""
    try:
        port.write(STOP_BYTES)
    except (serial.SerialException, OSError) as error:
        log.warning("could not stop the motors (%s): %s", why, error)


class SignalGuard(SignalStop):
    """SIGTERM, SIGHUP and SIGINT unwind the program once, cleanly: the
    core's :class:`khepera.robot.SignalStop` (one implementation for every
    program that moves the motors). The app puts the immediate ``D,0,0`` in
    :attr:`on_signal`."""


class StallWatchdog:
    """A SIGALRM timer re-armed by every completed stage.

    ``limit``: seconds of wall time a stage may take; when one takes longer,
    ``on_stall()`` runs (the immediate ``D,0,0``) and :class:`LoopStalled` is
    raised in the main thread, interrupting whatever blocked. None disables
    it; so does running outside the main thread (signals need it).
    """

    def __init__(self, limit: float | None, on_stall: Callable[[], None]):
        self.limit = limit
        self.on_stall = on_stall
        self.enabled = limit is not None and threading.current_thread() is threading.main_thread()
        # The SIGALRM handler before this one, restored on exit.
        self._previous: Callable[[int, FrameType | None], Any] | int | None = None
        self.fired = False

    def __enter__(self) -> StallWatchdog:
        if self.enabled:
            self._previous = signal.signal(signal.SIGALRM, self._handle)
            self.feed()
        return self

    def feed(self) -> None:
        """A stage completed: the limit starts again."""
        if self.enabled:
            assert self.limit is not None  # enabled only with a limit
            signal.setitimer(signal.ITIMER_REAL, self.limit)

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """Disarmed for a known long step with the motors stopped (writing
        a model); armed again, with the full limit, afterwards."""
        if self.enabled:
            signal.setitimer(signal.ITIMER_REAL, 0)
        try:
            yield
        finally:
            self.feed()

    def __exit__(self, *exc_info: object) -> None:
        if self.enabled:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._previous)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.fired = True
        self.on_stall()
        raise LoopStalled(
            f"the sensor-motor loop stalled: no stage completed within "
            f"{self.limit:g} s, so the motors were stopped."
        )
