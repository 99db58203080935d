"""Dead reckoning from the wheel position counters (``H``): the pose the
robot's own encoders give, with no ground truth. Pure: no I/O.

Units: counters in encoder pulses, lengths in mm, angles in rad, x forward
and y left of the robot's start (the odometry frame), heading
counter-clockwise from +x.

The Khepera II's geometry is a robot constant, measured and published by the
drivers that ran on it (:mod:`khepera.body`, with the sources that disagree):
0.08 mm of travel per pulse and wheels 53 mm apart. A robot measured
otherwise passes its own :class:`WheelGeometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from khepera.body import MM_PER_PULSE, WHEEL_BASE_MM
from khepera.protocol import SPEED_MAX

#: The counters are 32-bit two's complement (``G`` sets them to any such value).
_COUNTER_RANGE = 2**32


@dataclass(frozen=True)
class WheelGeometry:
    """``mm_per_pulse``: travel of a wheel per encoder pulse, mm;
    ``wheel_base_mm``: distance between the wheels' contact points, mm."""

    mm_per_pulse: float = MM_PER_PULSE
    wheel_base_mm: float = WHEEL_BASE_MM


KHEPERA_II = WheelGeometry()


@dataclass(frozen=True)
class OdometryPose:
    """x, y in mm and heading in rad (in (-pi, pi]) in the odometry frame,
    whose origin is the robot's pose at the first reading."""

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0


def _counter_delta(now: int, before: int) -> int:
    """now - before on 32-bit counters that may have wrapped."""
    delta = (now - before) % _COUNTER_RANGE
    return delta - _COUNTER_RANGE if delta >= _COUNTER_RANGE // 2 else delta


def _wrap(angle: float) -> float:
    """The same angle in (-pi, pi]."""
    wrapped = math.remainder(angle, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


class Odometry:
    """Integrates successive counter readings into a pose.

    Between two readings the wheels are taken to turn at constant speeds,
    so the robot moves on an exact circular arc (a straight line when the
    wheels turned alike). A jump larger than the wheels can turn in the time
    between the readings (the counters reset by ``G`` or a robot reset, or
    a wrong reading) moves nothing and is counted in :attr:`jumps`.
    """

    def __init__(self, geometry: WheelGeometry = KHEPERA_II) -> None:
        self.geometry = geometry
        self.pose = OdometryPose()
        self.jumps = 0
        self._last: tuple[int, int] | None = None
        self._last_t: float | None = None

    def update(self, position: tuple[int, int], t: float) -> OdometryPose:
        """The pose after the counters read ``position`` (pulses) at ``t``
        (seconds on the stream's clock)."""
        if self._last is None or self._last_t is None:
            self._last, self._last_t = (int(position[0]), int(position[1])), t
            return self.pose
        left = _counter_delta(int(position[0]), self._last[0])
        right = _counter_delta(int(position[1]), self._last[1])
        # Top speed is SPEED_MAX pulses per 10 ms; twice that, plus slack for
        # a reading taken a little late, is more than any wheel can turn.
        limit = 2 * SPEED_MAX * (max(t - self._last_t, 0.0) * 100 + 1)
        self._last, self._last_t = (int(position[0]), int(position[1])), t
        if abs(left) > limit or abs(right) > limit:
            self.jumps += 1
            return self.pose
        self.pose = self._moved(
            left * self.geometry.mm_per_pulse, right * self.geometry.mm_per_pulse
        )
        return self.pose

    def _moved(self, left_mm: float, right_mm: float) -> OdometryPose:
        pose = self.pose
        distance = (left_mm + right_mm) / 2
        turn = (right_mm - left_mm) / self.geometry.wheel_base_mm
        # The chord of the arc: its length and the direction halfway round it.
        half = turn / 2
        chord = distance * (math.sin(half) / half if half != 0.0 else 1.0)
        direction = pose.heading + half
        return OdometryPose(
            pose.x + chord * math.cos(direction),
            pose.y + chord * math.sin(direction),
            _wrap(pose.heading + turn),
        )


__all__ = ["KHEPERA_II", "Odometry", "OdometryPose", "WheelGeometry"]
