"""The stage record: one tick of the sensor-motor loop.

A stage (u_k, y_k) is one action and the observation that directly follows it
(the paper, section II). Every producer (live stream, recording replay, CAN
source) yields these, and every consumer (recorder, recognizers, HUD, CAN
publisher) takes them through :class:`StageSubscriber`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol
from collections.abc import Mapping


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
        lambdas: an annotation, not an observation: the responsibility lambda
            of every skill (0..1, summing to 1) that a recognizer computed
            from this stage and those before, or None. A recognition
            annotator of the loop sets it (:meth:`StageAnnotator.annotate`), so
            every sink of the same stage sees the same lambdas, whatever the
            order the sinks were subscribed in. Not part of a stage's equality
            and not recorded: a stage is (u_k, y_k) and its marks.
    """

    k: int
    t: float
    action: tuple[int, int]
    proximity: tuple[int, ...]
    ambient: tuple[int, ...] | None = None
    position: tuple[int, int] | None = None
    speed: tuple[int, int] | None = None
    marks: frozenset[str] = field(default_factory=frozenset)
    lambdas: Mapping[str, float] | None = field(default=None, compare=False, hash=False)


class StageSubscriber(Protocol):
    """Anything that consumes stages (a *sink*: recorder, display, CAN
    publisher): ``on_stage`` per stage, ``close`` once. A sink may have a
    ``name`` (a few words, e.g. ``"the recording run.jsonl"``) for messages."""

    def on_stage(self, stage: Stage) -> None: ...

    def close(self) -> None: ...


class StageAnnotator(Protocol):
    """Computes something from each stage before any sink sees it (the live
    recognizers: :attr:`Stage.lambdas`): ``annotate(stage)`` returns the
    stage the sinks get, ``close`` once. Annotators run in the order they
    were added, all before the first sink."""

    def annotate(self, stage: Stage) -> Stage: ...

    def close(self) -> None: ...
