"""When a raw IR reading "moved": changed by more than the sensors' noise can.

The noise is the model's, estimated from its demonstrations
(:class:`khepera.app.calibration.Calibration`, stored in
``training["control"]["calibration"]``), never a constant of the robot
written here. :class:`ReadingNoise` is what the driver is given: that
estimate (None for a model trained before estimates existed) and whether
the robot's own still readings at drive time may widen it (rule
``robot-noise``). The robot's own estimate is state that grows while it
drives (:class:`khepera.app.calibration.StillCalibration`); the driver
keeps it in its :class:`~khepera.app.control.state.DriverState` and asks
:meth:`ReadingNoise.moved` with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from khepera.app.calibration import MOVED_SIGMAS, Calibration, NoiseModel, StillCalibration


@dataclass(frozen=True)
class ReadingNoise:
    """What counts as a moved reading at drive time.

    ``calibration``: the model's estimates (None: a model without them; the
    robot's own still readings are then the only estimate).
    ``robot_noise``: rule ``robot-noise``; the robot's own estimate, once
    it has one, replaces the model's (it is the model's noise scaled by
    how much noisier the robot is now, at least 1:
    :class:`StillCalibration`). Off, a calibrated model judges by its own
    estimate only."""

    calibration: Calibration | None = None
    robot_noise: bool = True

    def still(self) -> StillCalibration:
        """A fresh estimate of the robot's own noise (one per driver reset),
        relative to the model's when it has one."""
        return StillCalibration(
            reference=self.calibration.noise if self.calibration is not None else None
        )

    def current(self, own: NoiseModel | None) -> tuple[NoiseModel, float] | None:
        """The noise line and the margin in sigmas that apply with the
        robot's own estimate ``own`` (None: none yet); None when there is no
        estimate at all (a model without calibration, before the robot has
        stood still long enough)."""
        if own is not None and (self.calibration is None or self.robot_noise):
            sigmas = self.calibration.moved_sigmas if self.calibration is not None else MOVED_SIGMAS
            return own, sigmas
        if self.calibration is not None:
            return self.calibration.noise, self.calibration.moved_sigmas
        return None

    def moved(
        self, a: Sequence[float], b: Sequence[float], own: NoiseModel | None = None
    ) -> bool | None:
        """Some raw reading of ``a`` differs from ``b``'s by more than the
        noise can (raw counts); None when there is no estimate yet (the
        caller then judges by the levels)."""
        found = self.current(own)
        if found is None:
            return None
        noise, sigmas = found
        return noise.moved(a, b, sigmas)

    def margin(self, reading: float) -> float:
        """How far two readings about ``reading`` may differ by the model's
        noise alone (raw counts); ValueError without a calibration."""
        if self.calibration is None:
            raise ValueError("no noise estimate: the model has no calibration.")
        return self.calibration.margin(reading)


#: No estimate: a driver built without a model (the robot's own still
#: readings, or the levels until it has them).
UNCALIBRATED = ReadingNoise()
