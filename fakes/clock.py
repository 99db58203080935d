"""Virtual time for the simulated robot.

In virtual-time mode the simulated port carries a :class:`VirtualClock` as
``port.clock``: the driver's deadlines and the stage loop's sleeps advance it
instantly, so minutes of simulated demonstrations run in seconds of wall time
and come out the same for the same seed.
"""

from __future__ import annotations


class VirtualClock:
    """A clock that only moves when told to.

    ``now()`` is in seconds, starting at ``start`` (default 0). ``sleep(dt)``
    returns at once, having advanced the time by ``dt`` seconds; it never goes
    backwards.
    """

    def __init__(self, start: float = 0.0):
        self._now = float(start)

    def now(self) -> float:
        """Current virtual time, seconds."""
        return self._now

    def sleep(self, seconds: float) -> None:
        """Advance the time by ``seconds`` (no-op for seconds <= 0)."""
        if seconds > 0:
            self._now += seconds

    def advance_to(self, t: float) -> None:
        """Advance the time to ``t`` seconds (no-op if ``t`` is in the past)."""
        if t > self._now:
            self._now = float(t)

    def __repr__(self) -> str:
        return f"VirtualClock(now={self._now!r})"
