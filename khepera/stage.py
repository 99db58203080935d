"""The stage record: one tick of the sensor-motor loop.

A stage (u_k, y_k) is one action and the observation that directly follows it
(the paper, section II). Every producer (live stream, recording replay, CAN
source) yields these, and every consumer (recorder, recognizers, HUD, CAN
publisher) takes them through :class:`StageSubscriber`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol


@dataclass(frozen=True)
class Stage:
    """One stage.

    Attributes:
        k: stage index, 0 for the first stage of a stream.
        t: seconds since the stream started, on the stream's clock.
        action: (left, right) speed commanded with ``D``, in pulses per 10 ms.
        proximity: the eight IR proximity values, 0..1023, higher = closer.
        ambient: the eight ambient-light values (``O``), or None if not read.
        position: the wheel position counters (``H``), pulses, or None.
        speed: the measured wheel speeds (``E``), pulses per 10 ms, or None.
        marks: the skill marks active at this stage (may be empty, may overlap).
    """

    k: int
    t: float
    action: tuple[int, int]
    proximity: tuple[int, ...]
    ambient: tuple[int, ...] | None = None
    position: tuple[int, int] | None = None
    speed: tuple[int, int] | None = None
    marks: frozenset[str] = field(default_factory=frozenset)


class StageSubscriber(Protocol):
    """Anything that consumes stages: ``on_stage`` per stage, ``close`` once."""

    def on_stage(self, stage: Stage) -> None: ...

    def close(self) -> None: ...
