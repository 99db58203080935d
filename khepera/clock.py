"""Clocks. The sensor-motor loop takes one, so the same loop runs in wall time
on a robot and in virtual time on the simulator.

A clock has ``now() -> float`` (seconds, monotonic) and ``sleep(seconds)``.
A simulated port in virtual-time mode carries its own clock as ``port.clock``;
the driver exposes it as ``Khepera.clock``.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic scale."""

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass (no-op for seconds <= 0)."""


class WallClock:
    """The machine's monotonic clock."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)
