"""Simple bodies for the firmware: sensors without a world.

A body is what :class:`fakes.firmware.Firmware` drives (the ``Body`` protocol
of docs/interfaces.md): it takes wheel speed commands, advances in time, and
reports cumulative encoder pulses and sensor readings. :class:`ConstantBody`
has kinematics-free encoders (the wheels turn exactly as commanded, nothing
is in the way) and sensor values that are constant or follow a script of
time; it serves the firmware's tests and runs the simulator when no world is
wanted.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from khepera.protocol import SENSOR_COUNT, SENSOR_MAX

#: Duration of one motor-control period, seconds: 1 speed unit is 1 pulse
#: per 10 ms.
CONTROL_PERIOD = 0.01

#: What an IR proximity sensor reads with nothing in range (a low floor, as on
#: a real Khepera II).
DEFAULT_PROXIMITY = (40, 35, 50, 45, 30, 40, 25, 35)
#: Ambient light in a dim room (about 500 is dark).
DEFAULT_AMBIENT = (480, 485, 490, 495, 490, 485, 480, 475)

SensorScript = Callable[[float], Sequence[int]]


def _check_reading(name: str, values: Sequence[int]) -> tuple[int, ...]:
    values = tuple(values)
    if len(values) != SENSOR_COUNT:
        raise ValueError(f"{name} needs {SENSOR_COUNT} values, got {len(values)}: {values!r}.")
    for value in values:
        if not isinstance(value, int) or not 0 <= value <= SENSOR_MAX:
            raise ValueError(f"{name} values must be integers 0..{SENSOR_MAX}, got {value!r}.")
    return values


class ConstantBody:
    """A body whose wheels turn exactly as commanded and whose sensors read
    constant or scripted values.

    ``proximity`` and ``ambient`` are either eight integers 0..1023 or a
    function of the body's time (seconds) returning eight such integers.
    Wheel speeds are in pulses per 10 ms; encoder pulses accumulate without
    slip, as floats, except on a wheel held fast (``blocked[i] = True``).
    """

    def __init__(
        self,
        proximity: Sequence[int] | SensorScript = DEFAULT_PROXIMITY,
        ambient: Sequence[int] | SensorScript = DEFAULT_AMBIENT,
    ):
        self._proximity = (
            proximity if callable(proximity) else _check_reading("proximity", proximity)
        )
        self._ambient = ambient if callable(ambient) else _check_reading("ambient", ambient)
        self.time = 0.0
        self.speeds = (0.0, 0.0)
        self._pulses = [0.0, 0.0]
        #: Wheels held fast (by a hand, a jammed gear): they do not turn,
        #: so their encoders do not count, whatever the motor is told.
        self.blocked = [False, False]

    def set_wheel_speeds(self, left: float, right: float) -> None:
        """Motor command, pulses per 10 ms."""
        self.speeds = (float(left), float(right))

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass at the current wheel speeds."""
        if dt <= 0:
            return
        periods = dt / CONTROL_PERIOD
        if not self.blocked[0]:
            self._pulses[0] += self.speeds[0] * periods
        if not self.blocked[1]:
            self._pulses[1] += self.speeds[1] * periods
        self.time += dt

    def wheel_pulses(self) -> tuple[float, float]:
        """Cumulative encoder pulses since creation (left, right)."""
        return (self._pulses[0], self._pulses[1])

    def proximity(self) -> tuple[int, ...]:
        """Eight IR proximity values, 0..1023, higher = closer."""
        if callable(self._proximity):
            return _check_reading("scripted proximity", self._proximity(self.time))
        return self._proximity

    def ambient(self) -> tuple[int, ...]:
        """Eight ambient light values, 0..1023, lower = brighter."""
        if callable(self._ambient):
            return _check_reading("scripted ambient", self._ambient(self.time))
        return self._ambient
