"""When a raw IR reading "moved": changed by more than the sensors' noise can.

One unit, :class:`ReadingNoise`, so that where the margins come from (a
constant today, an estimate from the demonstrations tomorrow) is one
parameter object handed to the driver and to training, never a module
constant read inside the rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: One IR reading's noise at rest, sigma = counts + fraction of the value
#: (the default; docs/control.md, "Settle").
READING_NOISE = (2.0, 0.02)
#: A reading "moved" (something came or went next to the still robot) when
#: it differs from the stop's first by more than this many sigma of the
#: difference of two noisy readings (sqrt 2 sigma of one): the noise alone
#: does that about once in 10^9 readings; a hand or a block coming into the
#: sensors' plane moves a reading by hundreds of counts (docs/control.md).
MOVED_SIGMAS = 6.0


@dataclass(frozen=True)
class ReadingNoise:
    """The noise of one raw IR reading at rest, sigma = ``counts`` +
    ``fraction`` x the reading (raw counts), and how many sigma of the
    difference of two readings count as a move (``sigmas``)."""

    counts: float = READING_NOISE[0]
    fraction: float = READING_NOISE[1]
    sigmas: float = MOVED_SIGMAS

    def margin(self, reading: float) -> float:
        """How far two noisy readings about ``reading`` (raw counts) may
        differ by noise alone (raw counts)."""
        return self.sigmas * math.sqrt(2.0) * (self.counts + self.fraction * reading)

    def moved(self, a, b) -> bool:
        """Some raw IR reading differs between ``a`` and ``b`` by more than noise."""
        return any(abs(p - q) > self.margin(max(p, q)) for p, q in zip(a, b))


#: The margins the controller uses unless it is given others.
DEFAULT_NOISE = ReadingNoise()


def _noise_margin(reading: float, noise: ReadingNoise = DEFAULT_NOISE) -> float:
    """:meth:`ReadingNoise.margin` of ``noise``."""
    return noise.margin(reading)


def _readings_moved(a, b, noise: ReadingNoise = DEFAULT_NOISE) -> bool:
    """:meth:`ReadingNoise.moved` of ``noise``."""
    return noise.moved(a, b)
